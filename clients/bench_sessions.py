"""`blind bench sessions`: many concurrent Box sessions through a router: the time from a critique
to the next candidate, memory per session, and whether a session is lost across a planner
restart.

A plain `blind router`, the nominal Box world, one oracle and P planners run as children on
loopback (all clients of the router); each planner has ceil(N / P) slots, so that sessions spill
over to the next one. This process starts N sessions at once (seeds 0..N-1) with
`start_session` naming no planner (each is taken by the first planner with a free slot) and
follows each one. In runs of `restart_from` sessions or more, planner0 is killed with SIGKILL
once half the sessions have had a critique and started again with the same id and state
folder: its sessions resume from its log. A session is lost when it ends by the services
(`SERVICE_ENDS`) or its client gives up.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import tempfile
import threading
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from clients.cli_args import given
from clients.processes import ProcessGroup, free_port, spawned_workers
from services.messages import SERVICE_ENDS, CandidateMsg, SolveRequest
from services.zenoh_config import Keys, ZenohCfg, alive, open_session

ORACLE = "oracle"


@dataclass(frozen=True)
class LoadCfg:
    """One load run."""

    #: sessions started at once
    sessions: int = 8
    #: planner processes sharing them
    planners: int = 1
    #: planning method of every session
    method: str = "blind"
    #: Box variation of the world: in 16 BLIND needs 6 to 20 critiques (the full protocol's
    #: records), so every session runs long enough to be measured and interrupted
    variation: int = 16
    #: kill planner0 with SIGKILL in the middle of the run, then start it again
    restart: bool = False
    #: seconds the whole run may take
    timeout: float = 1800.0

    def __post_init__(self) -> None:
        if self.sessions < 1 or self.planners < 1 or self.timeout <= 0:
            raise ValueError(
                f"need sessions >= 1, planners >= 1, timeout > 0, got {self.sessions}, "
                f"{self.planners}, {self.timeout}"
            )


def _rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (0 when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


class Memory:
    """Peak resident memory of the planners and of each session worker, sampled twice a second."""

    def __init__(self, services: ProcessGroup) -> None:
        self.services = services
        self.workers: dict[int, float] = {}
        self.planners: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        while not self._stop.wait(0.5):
            planners = {
                c.pid for name, c in list(self.services.children.items()) if "planner" in name
            }
            for pid in planners:
                self.planners[pid] = max(self.planners.get(pid, 0.0), _rss_mb(pid))
            for pid in spawned_workers(planners):
                self.workers[pid] = max(self.workers.get(pid, 0.0), _rss_mb(pid))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


@dataclass
class Followed:
    """One session of the run as its client saw it."""

    seed: int
    requested: float
    planner: str = ""
    #: (arrival time, "candidate" or "critique", iteration)
    events: list[tuple[float, str, int]] | None = None
    end: str = ""
    error: str = ""


def _follow_one(session: Any, keys: Keys, cfg: LoadCfg, out: Followed) -> None:
    from clients.session_client import FollowCfg, follow, start_session

    timing = FollowCfg(planner_wait=60.0, session_timeout=cfg.timeout, solve_timeout=30.0)
    request = SolveRequest(f"box{cfg.variation}", ORACLE, cfg.method, seed=out.seed)
    events: list[tuple[float, str, int]] = []
    out.events = events

    def seen(event: Any) -> None:
        kind = "candidate" if isinstance(event, CandidateMsg) else "critique"
        events.append((time.monotonic(), kind, event.iteration))

    try:
        out.planner, sid = start_session(session, keys, request, None, timing)
        record = follow(session, keys, sid, out.planner, ORACLE, timing, seen)
        assert record.result is not None
        out.end = record.result.end
    except Exception as err:  # the session is lost; the run goes on and counts it
        out.error = f"{type(err).__name__}: {err}"


def _figures(values: list[float]) -> dict[str, float]:
    if not values:
        return {"samples": 0}
    return {
        "samples": len(values),
        "p50": float(np.percentile(values, 50)),
        "p90": float(np.percentile(values, 90)),
        "max": float(max(values)),
    }


def _planner_argv(i: int, slots: int, state: Path) -> list[str]:
    return [
        *("planner", "--id", f"planner{i}", "--max-sessions", str(slots)),
        *("--state-dir", str(state / f"planner{i}")),
    ]


def run_load(cfg: LoadCfg) -> dict[str, Any]:
    """Start the services, run cfg.sessions sessions at once, stop; the figures."""
    prefix = f"blind-bench-sessions-{os.getpid()}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    client = ("--mode", "client", "--connect", endpoint, "--prefix", prefix)
    slots = math.ceil(cfg.sessions / cfg.planners)
    with tempfile.TemporaryDirectory(prefix="blind-bench-sessions-") as folder:
        state = Path(folder)
        services = ProcessGroup(state / "logs")
        try:
            services.start("router", ["router", "--listen", endpoint, "--prefix", prefix])
            while "ready" not in services.log("router"):  # clients fail at once without it
                services.check()
                time.sleep(0.1)
            world = f"box{cfg.variation}"
            variation = ("--variation", str(cfg.variation))
            services.start("world", ["world", "--id", world, *variation, *client])
            services.start(
                "oracle", ["critic", "oracle", "--id", ORACLE, "--world", world, *client]
            )
            for i in range(cfg.planners):
                services.start(f"planner{i}", [*_planner_argv(i, slots, state), *client])
            own = ZenohCfg(mode="client", listen=(), connect=(endpoint,), prefix=prefix)
            with open_session(own) as session:
                keys = Keys(prefix)
                for role, ident in [("world", world), ("critic", ORACLE)] + [
                    ("planner", f"planner{i}") for i in range(cfg.planners)
                ]:
                    alive(session, keys, role, ident, 300.0)
                return _run(cfg, services, session, keys, slots, state, client)
        finally:
            services.stop_all()


def _run(
    cfg: LoadCfg,
    services: ProcessGroup,
    session: Any,
    keys: Keys,
    slots: int,
    state: Path,
    client: tuple[str, ...],
) -> dict[str, Any]:
    memory = Memory(services)
    started = time.monotonic()
    runs = [Followed(seed, started) for seed in range(cfg.sessions)]
    threads = [
        threading.Thread(
            target=_follow_one,
            args=(session, keys, cfg, r),
            daemon=True,
        )
        for r in runs
    ]
    for thread in threads:
        thread.start()
    restarted_at = None
    while any(t.is_alive() for t in threads):
        time.sleep(0.2)
        critiqued = sum(any(e[1] == "critique" for e in (r.events or [])) for r in runs)
        if cfg.restart and restarted_at is None and critiqued >= cfg.sessions / 2:
            restarted_at = time.monotonic() - started
            victim = services.children["planner0"]
            victim.send_signal(signal.SIGKILL)
            victim.wait(10.0)
            services.start("planner0-restarted", [*_planner_argv(0, slots, state), *client])
    memory.stop()
    wall = time.monotonic() - started
    latencies, across, first = [], [], []
    killed = math.inf if restarted_at is None else started + restarted_at
    for r in runs:
        events = r.events or []
        candidates = {i: t for t, kind, i in events if kind == "candidate"}
        critiques = {i: t for t, kind, i in events if kind == "critique"}
        if 1 in candidates:
            first.append(candidates[1] - r.requested)
        for i, t in critiques.items():
            if i + 1 in candidates:  # a wait across the restart includes the session's replay
                (across if t < killed <= candidates[i + 1] else latencies).append(
                    candidates[i + 1] - t
                )
    lost = [r for r in runs if r.error or r.end in SERVICE_ENDS]
    workers = list(memory.workers.values())
    return {
        **asdict(cfg),
        "slots_per_planner": slots,
        "completed": sum(not r.error for r in runs),
        "lost": len(lost),
        "lost_why": [r.error or r.end for r in lost],
        "ends": dict(Counter(r.end for r in runs if r.end)),
        "by_planner": dict(Counter(r.planner for r in runs)),
        "restarted_at_s": restarted_at,
        "critique_to_candidate_s": _figures(latencies),
        "across_restart_s": _figures(across),
        "first_candidate_s": _figures(first),
        "worker_rss_mb": {
            "workers": len(workers),
            "median": float(np.median(workers)) if workers else 0.0,
            "max": max(workers, default=0.0),
        },
        "planner_rss_mb": max(memory.planners.values(), default=0.0),
        "wall_s": wall,
    }


def format_row(r: dict[str, Any]) -> str:
    """One line of the report."""
    lat, first, rss = r["critique_to_candidate_s"], r["first_candidate_s"], r["worker_rss_mb"]
    over = r["across_restart_s"]
    return (
        f"{r['planners']:>8} {r['sessions']:>8} {'yes' if r['restart'] else 'no':>7} "
        f"{r['completed']:>4} {r['lost']:>4}  {lat.get('p50', 0):6.2f} {lat.get('p90', 0):6.2f} "
        f"{lat.get('max', 0):6.1f} {lat['samples']:>4}  {over.get('p50', 0):6.1f} "
        f"{over.get('max', 0):6.1f} {over['samples']:>3}  {first.get('p50', 0):7.1f}  "
        f"{rss['median']:6.0f} {rss['max']:6.0f}  {r['planner_rss_mb']:7.0f}  {r['wall_s']:6.0f}"
    )


HEADER = (
    "planners sessions restart done lost  crit->cand s: p50    p90    max    n  "
    "across restart: p50 max n  first s  worker MB: med   max  planner MB  wall s"
)


def bench(args: argparse.Namespace) -> int:
    """Run every (planners, sessions) configuration; print a table (or JSON lines)."""
    report = []
    for planners in args.planners:
        for sessions in args.sessions:
            restart = bool(args.restart_from) and sessions >= args.restart_from
            fields = given(args, method="method", timeout="timeout", variation="variation")
            cfg = LoadCfg(sessions=sessions, planners=planners, restart=restart, **fields)
            row = run_load(cfg)
            report.append(row)
            print(json.dumps(row) if args.json else format_row(row), flush=True)
    if not args.json:
        print(HEADER)
        for row in report:
            print(format_row(row))
    return 0 if all(r["lost"] == 0 for r in report) else 1


def register(commands: argparse._SubParsersAction) -> None:
    """Add `blind bench sessions` to the bench command group."""
    parser = commands.add_parser("sessions", help="concurrent sessions through a router")
    parser.add_argument("--sessions", type=int, nargs="+", default=[8, 16], help="N per run")
    parser.add_argument("--planners", type=int, nargs="+", default=[1, 2], help="P per run")
    parser.add_argument("--method", help="method of every session (default blind)")
    parser.add_argument("--variation", type=int, help="Box variation of the world (default 16)")
    parser.add_argument(
        "--restart-from",
        type=int,
        default=16,
        help="kill and restart planner0 mid-run in runs of this many sessions or more (0: never)",
    )
    parser.add_argument("--timeout", type=float, help="seconds per run (default 1800)")
    parser.add_argument("--json", action="store_true", help="one JSON object per run")
    parser.set_defaults(func=bench)
