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
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from services.zenoh_config import ANY_LOOPBACK, die_with_parent

if TYPE_CHECKING:
    from services.messages import ResultMsg


def free_port() -> int:
    """A TCP port of 127.0.0.1 that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def spawn(args: list[str], log: IO[bytes] | int | None) -> subprocess.Popen:
    """Start `blind ARGS...` as a child that the kernel ends if this process dies first."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "clients.cli", *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
        preexec_fn=die_with_parent,
    )


def stop(children: list[subprocess.Popen], timeout: float = 15.0) -> list[int | None]:
    """SIGTERM every child, wait up to timeout s, SIGKILL the rest; their exit codes."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for child in children:
        try:
            child.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait(5.0)
    return [child.returncode for child in children]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind demo`."""
    parser = subparsers.add_parser("demo", help="world + planner + oracle: solve Box, stop all")
    parser.add_argument("--task", default="box", help="task of the world")
    parser.add_argument("--variation", type=int, default=0, help="variation, 0 nominal")
    parser.add_argument("--method", default="blind", help="planning method")
    parser.add_argument("--seed", type=int, default=0, help="session seed")
    parser.add_argument("--out", default="out/demo", help="folder for record, picture, logs")
    parser.add_argument("--port", type=int, default=0, help="world's port (default: a free one)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds for the solve")
    parser.add_argument("--json", action="store_true", help="last stdout line: result as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Start the three services, solve once through them, print the result, stop them."""
    from clients.solve_cmd import error_summary

    out = Path(args.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    hub = f"tcp/127.0.0.1:{args.port or free_port()}"
    prefix = f"blind-demo-{os.getpid()}"  # a private prefix: other systems on the host stay apart
    world = f"{args.task}{args.variation}"
    common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
    roles = {
        "world": [
            "world",
            "--id",
            world,
            "--task",
            args.task,
            "--variation",
            str(args.variation),
            "--prefix",
            prefix,
            "--listen",
            hub,
        ],
        "planner": ["planner", "--id", "planner", "--world-timeout", "600", *common],
        "oracle": [
            "critic",
            "oracle",
            "--id",
            "oracle",
            "--world",
            world,
            "--wait",
            "600",
            *common,
        ],
    }
    children: dict[str, subprocess.Popen] = {}
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    started = time.monotonic()
    try:
        for name, argv in roles.items():
            with open(out / "logs" / f"{name}.log", "wb") as log:
                children[name] = spawn(argv, log)
        print(
            f"started world, planner and oracle (pids {[c.pid for c in children.values()]}), "
            f"peers on {hub}, key prefix {prefix}, logs in {out / 'logs'}",
            flush=True,
        )
        outcome = _solve(args, hub, prefix, world, children, out)
    except KeyboardInterrupt:
        print("interrupted; stopping the services", flush=True)
        return 130
    finally:
        codes = stop(list(children.values()))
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
    args: argparse.Namespace,
    hub: str,
    prefix: str,
    world: str,
    children: dict[str, subprocess.Popen],
    out: Path,
) -> tuple[ResultMsg, dict[str, Any]] | str:
    """Solve through the services while watching them; the result and paths, or what failed."""
    from clients.solve_cmd import (
        describe,
        describe_execution,
        execute,
        find_planner,
        solve_remote,
        write_record,
    )
    from services.messages import SolveRequest
    from services.zenoh_config import Keys, RemoteError, ZenohCfg, open_session

    keys = Keys(prefix)
    done: list[tuple[ResultMsg, dict[str, Any]] | str] = []
    with open_session(ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)) as zs:

        def solve() -> None:
            try:
                planner = find_planner(zs, keys, timeout=120.0)
                request = SolveRequest(world, "oracle", args.method, 20, args.seed, "")
                record = solve_remote(
                    zs,
                    keys,
                    request,
                    planner,
                    args.timeout,
                    lambda e: print(describe(e), flush=True),
                )
                assert record.result is not None
                paths = write_record(zs, keys, record, out)
                if record.result.accepted:
                    run = execute(zs, keys, world, record.result.trajectory)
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
            dead = {n: c.returncode for n, c in children.items() if c.poll() is not None}
            if dead and worker.is_alive():
                last = {n: _last_line(out / "logs" / f"{n}.log") for n in dead}
                return f"services stopped early (exit codes {dead}; last words {last})"
    return done[0]


def _last_line(path: Path) -> str:
    """The last non-empty line of a log file."""
    lines = [line for line in path.read_text(errors="replace").splitlines() if line.strip()]
    return lines[-1] if lines else ""
