"""`blind demo`: world, planner and oracle critic as separate processes, one Box solve, stop all.

Everything runs in zenoh peer mode on loopback: the world listens on a free port of
127.0.0.1, the others listen on any free port and connect to it (gossip joins them into a mesh),
multicast scouting is off. No router, no daemon. Each child is ended with SIGTERM (and, should
the demo itself die, by the kernel: PR_SET_PDEATHSIG), then SIGKILL if it does not leave.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from clients.cli_args import given
from clients.processes import ProcessGroup, free_port, last_line
from services.zenoh_config import ANY_LOOPBACK

if TYPE_CHECKING:
    from services.messages import ResultMsg, SolveRequest


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind demo`."""
    parser = subparsers.add_parser("demo", help="world + planner + oracle: solve Box, stop all")
    parser.add_argument("--task", help="task of the world (default box)")
    parser.add_argument("--variation", type=int, help="variation (default 0, nominal)")
    parser.add_argument("--method", help="planning method (default blind)")
    parser.add_argument("--seed", type=int, help="session seed (default 0)")
    parser.add_argument("--out", default="out/demo", help="folder for record, picture, logs")
    parser.add_argument("--port", type=int, default=0, help="world's port (default: a free one)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds for the solve")
    parser.add_argument("--json", action="store_true", help="last stdout line: result as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Start the three services, solve once through them, print the result, stop them."""
    from clients.session_client import error_summary
    from services.messages import SolveRequest
    from services.world import WorldCfg

    out = Path(args.out)
    hub = f"tcp/127.0.0.1:{args.port or free_port()}"
    prefix = f"blind-demo-{os.getpid()}"  # a private prefix: other systems on the host stay apart
    world = WorldCfg(**given(args, task="task", variation="variation"))
    wid = f"{world.task}{world.variation}"
    request = SolveRequest(wid, "oracle", **given(args, method="method", seed="seed"))
    common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
    roles = {
        "world": [
            *("world", "--id", wid, "--task", world.task, "--variation", str(world.variation)),
            *("--prefix", prefix, "--listen", hub),
        ],
        "planner": ["planner", "--id", "planner", "--world-timeout", "600", *common],
        "oracle": ["critic", "oracle", "--id", "oracle", "--world", wid, "--wait", "600", *common],
    }
    services = ProcessGroup(out / "logs")
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    started = time.monotonic()
    try:
        for name, argv in roles.items():
            (out / "logs" / f"{name}.log").unlink(missing_ok=True)
            services.start(name, argv)
        pids = [c.pid for c in services.children.values()]
        print(
            f"started world, planner and oracle (pids {pids}), peers on {hub}, key prefix "
            f"{prefix}, logs in {out / 'logs'}",
            flush=True,
        )
        outcome = _solve(request, args.timeout, hub, prefix, services, out)
    except KeyboardInterrupt:
        print("interrupted; stopping the services", flush=True)
        return 130
    finally:
        codes = list(services.stop_all().values())
        signal.signal(signal.SIGTERM, previous)
        if any(code not in (0, -signal.SIGTERM) for code in codes):
            print(f"services exited with {codes}; see {out / 'logs'}", flush=True)
    if isinstance(outcome, str):
        print(f"demo failed: {outcome}; see the logs in {out / 'logs'}", flush=True)
        if args.json:
            print(json.dumps(error_summary(outcome)), flush=True)
        return 2
    result, paths = outcome
    print(
        f"teaching effort: {result.teaching_effort}\nsuccess: {result.success} "
        f"({result.status})\npath length: {result.path_length:.2f} rad\n"
        f"picture: {paths.get('picture', 'none')}\nrecord: {paths['record']}\n"
        f"logs: {out / 'logs'}\nwall time: {time.monotonic() - started:.1f} s",
        flush=True,
    )
    if args.json:
        print(json.dumps({**result.summary(), **paths}), flush=True)
    return 0 if result.success else 1


def _solve(
    request: SolveRequest,
    timeout: float,
    hub: str,
    prefix: str,
    services: ProcessGroup,
    out: Path,
) -> tuple[ResultMsg, dict[str, Any]] | str:
    """Solve through the services while watching them; the result and paths, or what failed."""
    from clients.session_client import (
        FollowCfg,
        describe,
        describe_execution,
        execute,
        solve_remote,
        write_record,
    )
    from services.zenoh_config import Keys, RemoteError, ZenohCfg, open_session

    keys = Keys(prefix)
    timing = FollowCfg(planner_wait=120.0, session_timeout=timeout)
    done: list[tuple[ResultMsg, dict[str, Any]] | str] = []
    with open_session(ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)) as zs:

        def solve() -> None:
            try:
                record = solve_remote(
                    zs, keys, request, None, timing, lambda e: print(describe(e), flush=True)
                )
                assert record.result is not None
                paths = write_record(zs, keys, record, out)
                if record.result.accepted:
                    run = execute(zs, keys, request.world, record.result.trajectory)
                    print(describe_execution(run), flush=True)
                    paths["executed_contacts"] = list(run.contacts)
                done.append((record.result, paths))
            except RemoteError as err:
                done.append(str(err))
            except Exception as err:  # e.g. the session closed under it: reported, not raised
                done.append(f"{type(err).__name__}: {err}")

        worker = threading.Thread(target=solve, name="demo-solve", daemon=True)
        worker.start()
        while worker.is_alive():
            worker.join(0.5)
            dead = services.dead()
            if dead and worker.is_alive():
                last = {n: last_line(out / "logs" / f"{n}.log") for n in dead}
                return f"services stopped early (exit codes {dead}; last words {last})"
    return done[0]
