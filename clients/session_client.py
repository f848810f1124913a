"""The client side of a planning session over zenoh: start it on a planner, follow its
candidates, critiques and result, execute the accepted trajectory, write its record and picture.

Used by `blind solve`, `blind demo` and `blind eval --via zenoh`.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from clients.world_view import world_view
from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    ExecuteReply,
    ExecuteRequest,
    ProblemMsg,
    ResultMsg,
    SolveReply,
    SolveRequest,
    StatusMsg,
)
from services.wire import MessageError, decode, quote
from services.zenoh_config import Keys, RemoteError, StopRequested, alive, ask, query
from sim_scenes.pictures import draw_candidate

if TYPE_CHECKING:
    import zenoh


log = logging.getLogger(__name__)

#: events of a followed session waiting to be handled; more are dropped (with a log line)
FOLLOWED: int = 256

#: seconds between two asks for the live planners, repeated until they agree, before any is
#: asked for a session: a new peer meets the others one by one, and a planner it has not met
#: yet would be skipped (its first answer named one of two planners on loopback)
PLANNERS_SETTLE: float = 0.3


@dataclass
class SessionLog:
    """What a client saw of a session: its candidates, critiques and result."""

    session: str
    candidates: list[CandidateMsg] = field(default_factory=list)
    critiques: list[CritiqueMsg] = field(default_factory=list)
    result: ResultMsg | None = None


@dataclass(frozen=True)
class FollowCfg:
    """How long a client waits for a planner and for its session."""

    #: seconds to wait for a live planner
    planner_wait: float = 60.0
    #: seconds the whole session may take
    session_timeout: float = 3600.0
    #: seconds a planner may take to answer a solve request (it waits up to its world timeout,
    #: 5 s by default, for the world's problem and map)
    solve_timeout: float = 15.0
    #: seconds between status queries while the planner answers them
    poll: float = 5.0
    #: longest wait between status queries while it does not (the wait doubles from 1 s)
    backoff: float = 30.0


def _ignore(_text: str) -> None:
    """A `say` that says nothing."""


def start_session(
    session: zenoh.Session,
    keys: Keys,
    request: SolveRequest,
    planner: str | None,
    cfg: FollowCfg,
    say: Callable[[str], None] = _ignore,
    stop: threading.Event | None = None,
) -> tuple[str, str]:
    """Ask a live planner for a session: (planner, session). The named one, or else each live
    planner in turn (by id) until one takes it: a full, stopping or failing one refuses. The
    wait for a planner ends when stop is set (StopRequested); a solve request, once sent, is
    waited for (a session it started must be known to be cancelled)."""
    settle = 0.0 if planner else PLANNERS_SETTLE
    names = alive(session, keys, "planner", planner or "*", cfg.planner_wait, stop, settle)
    refusals = []
    for name in names:
        try:
            reply = query(session, keys.solve(name), SolveReply, request, cfg.solve_timeout)
        except RemoteError as err:
            refusals.append(f"planner {name}: {err}")
            if name != names[-1]:
                say(f"planner {name} refused ({err}); asking the next")
            continue
        if reply.planner != name:
            refusals.append(f"planner {name} answered as {quote(reply.planner)}")
            continue
        return name, reply.session
    raise RemoteError(f"no planner took the session: {'; '.join(refusals)}")


def solve_remote(
    session: zenoh.Session,
    keys: Keys,
    request: SolveRequest,
    planner: str | None,
    cfg: FollowCfg,
    on_event: Callable[[CandidateMsg | CritiqueMsg], None] = lambda e: None,
) -> SessionLog:
    """Start a session and follow it to its result (RemoteError after the session timeout)."""
    owner, sid = start_session(session, keys, request, planner, cfg)
    return follow(session, keys, sid, owner, request.critic, cfg, on_event)


def cancel(session: zenoh.Session, keys: Keys, sid: str, timeout: float = 0.5) -> StatusMsg:
    """Cancel session sid at its planner (RemoteError if the planner does not answer)."""
    return query(session, keys.session(sid, "cancel"), StatusMsg, timeout=timeout)


#: an event of a followed session: a put, or a status reply (None: a status get ended)
Event = CandidateMsg | CritiqueMsg | ResultMsg | StatusMsg | str | None


def follow(
    session: zenoh.Session,
    keys: Keys,
    sid: str,
    owner: str,
    critic: str,
    cfg: FollowCfg,
    on_event: Callable[[CandidateMsg | CritiqueMsg], None] = lambda e: None,
    stop: threading.Event | None = None,
    say: Callable[[str], None] = _ignore,
) -> SessionLog:
    """Follow session sid to its result, recording what is put from now on: candidates and the
    result only from the planner that owns the session, critiques only from its critic (in
    peer mode anyone can put anything; the secure router refuses what does not come from them).

    The planner's status is asked every `poll` seconds (a result put before we subscribed is
    not lost); while it does not answer (a planner restart) the client says so and asks again
    after 1, 2, 4 ... up to `backoff` seconds, until the session timeout (RemoteError). Every
    wait is in Python, so setting `stop` (a signal handler) ends it at once with StopRequested.
    """
    record = SessionLog(sid)
    events: queue.Queue[Event] = queue.Queue(FOLLOWED)

    def push(event: Event) -> None:
        try:
            events.put_nowait(event)
        except queue.Full:
            log.warning("too many events of session %s: dropped a %s", sid, type(event).__name__)

    def take(sample: zenoh.Sample, cls: type[CandidateMsg | CritiqueMsg | ResultMsg]) -> None:
        try:
            event = decode(cls, sample.payload.to_bytes())
        except MessageError as err:
            log.warning("dropped a put on %s: %s", quote(str(sample.key_expr)), err)
            return
        critique = isinstance(event, CritiqueMsg)
        source = event.critic if critique else event.planner
        if event.session != sid or source != (critic if critique else owner):
            log.warning("refused a %s of session %s from %s", cls.__name__, sid, source)
            return
        push(event)

    def status_reply(reply: zenoh.Reply | None) -> None:
        if reply is None:
            push(None)
        elif reply.ok is None:
            push(reply.err.payload.to_string()[:200])
        else:
            try:
                push(decode(StatusMsg, reply.ok.payload.to_bytes()))
            except MessageError as err:
                push(f"bad status reply: {err}")

    subscribers = [
        session.declare_subscriber(keys.session(sid, "candidate"), lambda s: take(s, CandidateMsg)),
        session.declare_subscriber(keys.critique(sid, critic), lambda s: take(s, CritiqueMsg)),
        session.declare_subscriber(keys.session(sid, "result"), lambda s: take(s, ResultMsg)),
    ]
    try:
        deadline = time.monotonic() + cfg.session_timeout
        seen: set[tuple[str, int]] = set()
        next_poll, asking, answered, backoff = 0.0, False, False, 1.0
        trouble = ""
        while record.result is None:
            if stop is not None and stop.is_set():
                raise StopRequested(f"stopped while following session {sid}")
            now = time.monotonic()
            if now > deadline:
                raise RemoteError(f"session {sid} did not end within {cfg.session_timeout} s")
            if now >= next_poll and not asking:
                ask(session, keys.session(sid, "status"), status_reply, timeout=cfg.poll)
                asking, answered, trouble = True, False, ""
            try:
                event = events.get(timeout=0.1)
            except queue.Empty:
                continue
            if isinstance(event, StatusMsg):
                if backoff > 1.0:
                    say(f"planner {owner} answers again: session {sid} is {event.state}")
                answered, backoff = True, 1.0
                if event.result is not None and event.result.planner == owner:
                    record.result = event.result
            elif isinstance(event, str):
                trouble = event
            elif event is None:  # the status get is over
                asking = False
                next_poll = time.monotonic() + (cfg.poll if answered else backoff)
                if not answered:
                    say(
                        f"waiting for planner {owner} to answer for session {sid} "
                        f"({trouble or 'no reply'}); asking again in {backoff:g} s"
                    )
                    backoff = min(2 * backoff, cfg.backoff)
            elif isinstance(event, ResultMsg):
                record.result = event
            else:
                tag = (type(event).__name__, event.iteration)
                if tag in seen:
                    continue
                seen.add(tag)
                listed = record.candidates if isinstance(event, CandidateMsg) else record.critiques
                listed.append(event)
                on_event(event)
    finally:
        for subscriber in subscribers:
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
        scene, grid = world_view(session, keys, last.world)
        title = f"session {last.session}, candidate {last.iteration}"
        paths["picture"] = str(
            draw_candidate(
                out / f"{record.session}.png",
                title,
                last.trajectory,
                last.segment_steps,
                last.ee_positions,
                scene,
                grid,
            )
        )
    return paths
