"""`blind demo`: world, planner and oracle critic as separate processes, one Box solve, stop all.

By default everything runs in zenoh peer mode on loopback without credentials: the world listens
on a free port of 127.0.0.1, the others listen on any free port and connect to it (gossip joins
them into a mesh), multicast scouting is off; no router, no daemon. With `--secure` a
`blind router` runs too, with TLS, client certificates, passwords and access control made for
the run, and every process logs in to it as its own identity. Each child is ended with SIGTERM
(and, should the demo itself die, by the kernel: PR_SET_PDEATHSIG), then SIGKILL if it does not
leave.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from clients.cli_args import given
from clients.processes import ProcessGroup, free_port, last_line
from services.zenoh_config import ANY_LOOPBACK, ZenohCfg

if TYPE_CHECKING:
    from services.messages import ResultMsg, SolveRequest

#: seconds the demo waits for its world to be built and sensed
WORLD_WAIT: float = 600.0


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
    parser.add_argument(
        "--secure",
        action="store_true",
        help="run through a blind router with TLS, passwords and access control (credentials "
        "made for this run in a temporary folder) instead of as peers without credentials",
    )
    parser.set_defaults(func=run)


@dataclass(frozen=True)
class Topology:
    """How the demo's processes reach one another: the role's argv options and the demo's own
    zenoh settings."""

    #: the options each role adds to its command line
    options: dict[str, list[str]]
    #: the demo's own session
    own: ZenohCfg
    #: one line saying how they connect
    summary: str


def _peers(prefix: str, port: int) -> Topology:
    """Peers on loopback: the world listens on a free port, the others connect to it."""
    hub = f"tcp/127.0.0.1:{port or free_port()}"
    common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
    options = {
        "world": ["--prefix", prefix, "--listen", hub],
        "planner": common,
        "oracle": common,
    }
    own = ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)
    return Topology(options, own, f"peers on {hub} without credentials")


def _secure(prefix: str, port: int, world: str, folder: Path) -> Topology:
    """Clients of a `blind router` with TLS (client certificates), user/password and a
    default-deny access control, each process logging in as its own identity; the credentials
    and certificates are made now, in folder."""
    from clients.credentials import write_deployment
    from services.access import Identity

    endpoint = f"tls/127.0.0.1:{port or free_port()}"
    identities = [
        Identity("world", world),
        Identity("planner", "planner"),
        Identity("critic", "oracle"),
        Identity("solve", "demo"),
    ]
    done = write_deployment(folder, identities, endpoint, ["127.0.0.1", "localhost"], prefix)
    config = {who.role: str(done.clients[who.user]) for who in identities}
    options = {
        name: ["--prefix", prefix, "--zenoh-config", config[role]]
        for name, role in (("world", "world"), ("planner", "planner"), ("oracle", "critic"))
    }
    options["router"] = ["--prefix", prefix, "--zenoh-config", str(done.router)]
    own = ZenohCfg(config_file=config["solve"], mode=None, listen=(), connect=(), prefix=prefix)
    return Topology(options, own, f"clients of a secure router on {endpoint}")


def run(args: argparse.Namespace) -> int:
    """Start the services, solve once through them, print the result, stop them."""
    from clients.session_client import error_summary
    from services.messages import SolveRequest
    from services.world import WorldCfg

    out = Path(args.out)
    prefix = f"blind-demo-{os.getpid()}"  # a private prefix: other systems on the host stay apart
    world = WorldCfg(**given(args, task="task", variation="variation"))
    wid = f"{world.task}{world.variation}"
    request = SolveRequest(wid, "oracle", **given(args, method="method", seed="seed"))
    secrets_folder = tempfile.TemporaryDirectory(prefix="blind-demo-secure-")
    with secrets_folder:
        state = Path(secrets_folder.name) / "planner"
        if args.secure:
            topology = _secure(prefix, args.port, wid, Path(secrets_folder.name))
        else:
            topology = _peers(prefix, args.port)
        roles = {
            "world": [
                "world",
                "--id",
                wid,
                "--task",
                world.task,
                "--variation",
                str(world.variation),
            ],
            # a log of its own: the sessions of an earlier demo are not for this one's world
            "planner": ["planner", "--id", "planner", "--state-dir", str(state)],
            "oracle": ["critic", "oracle", "--id", "oracle", "--world", wid, "--wait", "600"],
        }
        if "router" in topology.options:
            roles = {"router": ["router", "--id", "router"], **roles}
        services = ProcessGroup(out / "logs")
        previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
        started = time.monotonic()
        try:
            for name, argv in roles.items():
                (out / "logs" / f"{name}.log").unlink(missing_ok=True)
                services.start(name, [*argv, *topology.options[name]])
            pids = [c.pid for c in services.children.values()]
            print(
                f"started {', '.join(roles)} (pids {pids}), {topology.summary}, key prefix "
                f"{prefix}, logs in {out / 'logs'}",
                flush=True,
            )
            outcome = _solve(request, args.timeout, topology.own, services, out)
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
        print(json.dumps({**result.summary(), **paths, "secure": args.secure}), flush=True)
    return 0 if result.success else 1


def _solve(
    request: SolveRequest,
    timeout: float,
    own: ZenohCfg,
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
    from services.zenoh_config import Keys, RemoteError, alive, open_session

    keys = Keys(own.prefix)
    timing = FollowCfg(planner_wait=120.0, session_timeout=timeout)
    done: list[tuple[ResultMsg, dict[str, Any]] | str] = []
    with open_session(own) as zs:

        def solve() -> None:
            try:
                # the planner fetches the world when it takes the session: wait until it is up
                alive(zs, keys, "world", request.world, WORLD_WAIT)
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
