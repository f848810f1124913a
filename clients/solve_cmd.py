"""`blind solve`: ask a planner for a session, follow it, print (and record) its result.

With `--json` the last line on stdout is the result summary as JSON (`ResultMsg.summary()`
plus `picture` and `record` when `--out` is given).
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    ExecuteReply,
    ExecuteRequest,
    MessageError,
    Observation,
    ProblemMsg,
    ResultMsg,
    SolveReply,
    SolveRequest,
    StatusMsg,
    Truth,
    decode,
)
from services.zenoh_config import (
    Keys,
    RemoteError,
    add_zenoh_args,
    alive,
    cfg_from_args,
    open_session,
    query,
    stop_on_signals,
)

if TYPE_CHECKING:
    import zenoh

log = logging.getLogger(__name__)


@dataclass
class SessionLog:
    """What a client saw of a session: its candidates, critiques and result."""

    session: str
    candidates: list[CandidateMsg] = field(default_factory=list)
    critiques: list[CritiqueMsg] = field(default_factory=list)
    result: ResultMsg | None = None


def find_planner(session: zenoh.Session, keys: Keys, timeout: float) -> str:
    """The id of a live planner (the first liveliness token), waiting up to timeout seconds."""
    return alive(session, keys, "planner", "*", timeout)[0]


def solve_remote(
    session: zenoh.Session,
    keys: Keys,
    request: SolveRequest,
    planner: str,
    timeout: float,
    on_event: Callable[[CandidateMsg | CritiqueMsg], None] = lambda e: None,
) -> SessionLog:
    """Start a session on planner and follow it to its result (RemoteError after timeout s)."""
    reply = query(session, keys.solve(planner), SolveReply, request, timeout=10.0)
    return follow(session, keys, reply.session, timeout, on_event)


def follow(
    session: zenoh.Session,
    keys: Keys,
    sid: str,
    timeout: float,
    on_event: Callable[[CandidateMsg | CritiqueMsg], None] = lambda e: None,
) -> SessionLog:
    """Follow session sid to its result, recording what is put from now on."""
    record = SessionLog(sid)
    events: queue.Queue[CandidateMsg | CritiqueMsg | ResultMsg] = queue.Queue()
    kinds = {"candidate": CandidateMsg, "critique": CritiqueMsg, "result": ResultMsg}

    def on_sample(sample: zenoh.Sample) -> None:
        what = str(sample.key_expr).rsplit("/", 1)[-1]
        try:
            events.put(decode(kinds[what], sample.payload.to_bytes()))
        except (MessageError, KeyError) as err:
            log.warning("dropped a put on %s: %s", sample.key_expr, err)

    subscriber = session.declare_subscriber(keys.session(sid, "*"), on_sample)
    try:
        deadline = time.monotonic() + timeout
        seen: set[tuple[str, int]] = set()
        next_poll = 0.0
        while record.result is None:
            if time.monotonic() > deadline:
                raise RemoteError(f"session {sid} did not end within {timeout} s")
            if time.monotonic() >= next_poll:  # a result put before we subscribed is not lost
                status = query(session, keys.session(sid, "status"), StatusMsg)
                record.result = status.result
                next_poll = time.monotonic() + 5.0
            try:
                event = events.get(timeout=0.2)
            except queue.Empty:
                continue
            if isinstance(event, ResultMsg):
                record.result = event
                continue
            tag = (type(event).__name__, event.iteration)
            if tag in seen:
                continue
            seen.add(tag)
            (record.candidates if isinstance(event, CandidateMsg) else record.critiques).append(
                event
            )
            on_event(event)
    finally:
        subscriber.undeclare()
    return record


def describe(event: CandidateMsg | CritiqueMsg) -> str:
    """One progress line for a candidate or a critique."""
    if isinstance(event, CandidateMsg):
        return (
            f"candidate {event.iteration}: {len(event.segment_steps)} segments, "
            f"{len(event.trajectory)} waypoints"
        )
    if event.accept:
        return f"  critic {event.critic}: accept"
    bad = [k + 1 for k, good in enumerate(event.labels) if not good]
    return f"  critic {event.critic}: bad segments {bad or 'none'} of {len(event.labels)}"


def execute(session: zenoh.Session, keys: Keys, world: str, trajectory: np.ndarray) -> ExecuteReply:
    """Run an accepted trajectory in the world's SAPIEN simulation; what it met."""
    joints = query(session, keys.world(world, "problem"), ProblemMsg).joint_names
    request = ExecuteRequest(joints, trajectory)
    return query(session, keys.world(world, "execute"), ExecuteReply, request, timeout=120.0)


def describe_execution(run: ExecuteReply) -> str:
    """One line on an execution in simulation."""
    met = ", ".join(run.contacts[:5]) + (" ..." if len(run.contacts) > 5 else "")
    return (
        f"executed in simulation: {run.steps} steps, worst tracking error "
        f"{run.max_tracking_error:.3f} rad, {len(run.contacts)} contacts{': ' + met if met else ''}"
    )


def error_summary(reason: str) -> dict[str, object]:
    """The `--json` summary of a session that could not run."""
    return {
        "status": f"error: {reason}",
        "accepted": False,
        "success": False,
        "teaching_effort": 0,
        "path_length": 0.0,
        "session": "",
    }


def write_record(session: zenoh.Session, keys: Keys, record: SessionLog, out: Path) -> dict:
    """Write the session's JSON record and a picture of its last candidate; their paths."""
    from clients.critic_cmd import draw_candidate

    out.mkdir(parents=True, exist_ok=True)
    assert record.result is not None
    paths = {"record": str(out / f"{record.session}.json")}
    body = {
        "result": record.result.summary(),
        "trajectory": record.result.trajectory.tolist(),
        "critiques": [
            {
                "iteration": c.iteration,
                "critic": c.critic,
                "accept": c.accept,
                "labels": list(c.labels),
            }
            for c in record.critiques
        ],
    }
    Path(paths["record"]).write_text(json.dumps(body, indent=1))
    if record.candidates:
        last = record.candidates[-1]
        seen = []
        for what, cls in (("observation", Observation), ("truth", Truth)):
            try:
                seen.append(query(session, keys.world(last.world, what), cls))
            except RemoteError as err:
                log.warning("picture without the %s: %s", what, err)
                seen.append(None)
        path = draw_candidate(last, seen[0], seen[1], out / f"{record.session}.png")
        paths["picture"] = str(path)
    return paths


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind solve`."""
    parser = subparsers.add_parser("solve", help="solve a world's problem with a planner")
    parser.add_argument("--world", required=True, help="world id")
    parser.add_argument("--critic", required=True, help="id of the critic that reviews")
    parser.add_argument("--method", default="blind", help="blind, grid_gto, pblind, ...")
    parser.add_argument("--budget", type=int, default=20, help="most candidates shown (N_q)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the session")
    parser.add_argument("--features", default="", help="feature set (default: the method's)")
    parser.add_argument("--planner", help="planner id (default: the first one alive)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds for the session")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds to wait for a planner")
    parser.add_argument("--out", help="folder for the record (JSON) and picture (PNG)")
    parser.add_argument("--execute", action="store_true", help="execute an accepted trajectory")
    parser.add_argument("--json", action="store_true", help="last stdout line: result as JSON")
    add_zenoh_args(parser, "solve")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Submit one session and print its progress and result; exit 0 when it succeeded."""
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s solve %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop_on_signals()
    request = SolveRequest(
        args.world, args.critic, args.method, args.budget, args.seed, args.features
    )
    with open_session(cfg) as session:
        token = session.liveliness().declare_token(keys.alive("solve", args.id))
        try:
            planner = alive(session, keys, "planner", args.planner or "*", args.wait)[0]
            sid = query(session, keys.solve(planner), SolveReply, request).session
            print(
                f"session {sid} on planner {planner}: {args.method} on {args.world}, critic "
                f"{args.critic}",
                flush=True,
            )
            record = follow(
                session, keys, sid, args.timeout, lambda e: print(describe(e), flush=True)
            )
            result = record.result
            assert result is not None
            summary = result.summary()
            print(
                f"session {result.session}: {result.status}; teaching effort "
                f"{result.teaching_effort}, success {result.success}, path length "
                f"{result.path_length:.2f} rad, {result.wall_time:.1f} s",
                flush=True,
            )
            if args.execute and result.accepted:
                run_ = execute(session, keys, args.world, result.trajectory)
                summary["executed_contacts"] = list(run_.contacts)
                print(describe_execution(run_), flush=True)
            if args.out:
                summary.update(write_record(session, keys, record, Path(args.out)))
                print(f"record: {summary['record']}", flush=True)
                if "picture" in summary:
                    print(f"picture: {summary['picture']}", flush=True)
        except RemoteError as err:
            print(f"error: {err}", flush=True)
            if args.json:
                print(json.dumps(error_summary(str(err))), flush=True)
            return 2
        finally:
            token.undeclare()
    if args.json:
        print(json.dumps(summary), flush=True)
    return 0 if result.success else 1
