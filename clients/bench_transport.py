"""`blind bench transport`: what the critic round trip costs through a router, plain or secure.

A planner-side session puts a candidate (a 41 x 8 trajectory, as the planner does) on a
session's candidate key; an echo critic in another process answers each with a critique on its
own key; the round trip is from the put to the critique's arrival. Both are clients of a
`blind router`: plain TCP without credentials, or the secure one (TLS with client certificates,
user/password, access control) that `blind secure init` writes.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from clients.processes import ProcessGroup, free_port
from services.messages import CandidateMsg, CritiqueMsg
from services.wire import decode, encode
from services.zenoh_config import Keys, ZenohCfg, open_session, stop_on_signals, wait_for_signal

SESSION = "p1-1-bench"


def _configs(secure: bool, folder: Path, prefix: str) -> tuple[list[str], ZenohCfg, ZenohCfg]:
    """(the router's options, the planner side's config, the critic's config)."""
    port = free_port()
    if not secure:
        endpoint = f"tcp/127.0.0.1:{port}"
        client = ZenohCfg(mode="client", listen=(), connect=(endpoint,), prefix=prefix)
        return ["--listen", endpoint, "--prefix", prefix], client, client
    from clients.credentials import write_deployment
    from services.access import Identity

    endpoint = f"tls/127.0.0.1:{port}"
    who = [Identity("planner", "p1"), Identity("critic", "echo")]
    done = write_deployment(folder, who, endpoint, ["127.0.0.1"], prefix)

    def cfg(user: str) -> ZenohCfg:
        return ZenohCfg(str(done.clients[user]), mode=None, listen=(), connect=(), prefix=prefix)

    return (
        ["--zenoh-config", str(done.router), "--prefix", prefix],
        cfg("planner.p1"),
        cfg("critic.echo"),
    )


def echo(cfg: ZenohCfg) -> None:
    """The echo critic: accept every candidate at once, until its parent closes stdin."""
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    with open_session(cfg) as session:

        def on(sample: object) -> None:
            msg = decode(CandidateMsg, sample.payload.to_bytes())
            critique = CritiqueMsg(msg.session, "echo", msg.iteration, msg.digest, True, ())
            session.put(keys.critique(msg.session, "echo"), encode(critique))

        sub = session.declare_subscriber(keys.session(SESSION, "candidate"), on)
        print("ready", flush=True)
        wait_for_signal(stop)
        sub.undeclare()


def measure(secure: bool, trips: int) -> dict[str, float]:
    """Median and p90 of `trips` round trips (after 20 not counted), milliseconds."""
    prefix = f"blind-bench-{os.getpid()}"
    with tempfile.TemporaryDirectory(prefix="blind-bench-transport-") as folder:
        router_args, planner, critic = _configs(secure, Path(folder), prefix)
        services = ProcessGroup(Path(folder) / "logs")
        services.start("router", ["router", "--id", "router", *router_args])
        try:
            while "ready" not in services.log("router"):
                services.check()
                time.sleep(0.1)
            echo_cfg = json.dumps([critic.config_file, list(critic.connect), critic.prefix])
            services.start("echo", ["bench", "transport", "--echo", echo_cfg])
            while "ready" not in services.log("echo"):
                services.check()
                time.sleep(0.1)
            return _round_trips(planner, trips)
        finally:
            services.stop_all()


def _round_trips(cfg: ZenohCfg, trips: int) -> dict[str, float]:
    keys = Keys(cfg.prefix)
    arrived = threading.Event()
    trajectory = np.random.default_rng(0).normal(size=(41, 8))
    steps = np.array([[0, 20], [20, 40]])
    times: list[float] = []
    with open_session(cfg) as session:
        sub = session.declare_subscriber(keys.critique(SESSION, "echo"), lambda s: arrived.set())
        for i in range(1, trips + 21):
            msg = CandidateMsg(
                SESSION, "w", "echo", "p1", "blind", i, 20, tuple(f"j{k}" for k in range(8)),
                trajectory, steps, trajectory[:, :3],
            )  # fmt: skip
            payload = encode(msg)
            arrived.clear()
            start = time.perf_counter()
            session.put(keys.session(SESSION, "candidate"), payload)
            while not arrived.wait(1.0):
                session.put(keys.session(SESSION, "candidate"), payload)  # the critic joined late
            if i > 20:
                times.append(1e3 * (time.perf_counter() - start))
            time.sleep(0.005)
        sub.undeclare()
    return {"median_ms": float(np.median(times)), "p90_ms": float(np.percentile(times, 90))}


def bench(args: argparse.Namespace) -> int:
    """Print (or emit as JSON) the round trip through a plain and through a secure router."""
    if args.echo:
        config_file, connect, prefix = json.loads(args.echo)
        mode = None if config_file else "client"
        echo(ZenohCfg(config_file, mode=mode, listen=(), connect=tuple(connect), prefix=prefix))
        return 0
    report = {name: measure(name == "secure", args.trips) for name in ("plain", "secure")}
    if args.json:
        print(json.dumps(report))
    else:
        for name, figures in report.items():
            print(
                f"{name:7} critic round trip: median {figures['median_ms']:.2f} ms, "
                f"p90 {figures['p90_ms']:.2f} ms"
            )
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    """Add `blind bench transport` to the bench command group."""
    parser = commands.add_parser("transport", help="critic round trip, plain vs secure router")
    parser.add_argument("--trips", type=int, default=200, help="round trips measured per mode")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument("--echo", help=argparse.SUPPRESS)
    parser.set_defaults(func=bench)
