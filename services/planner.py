"""The planner service: BLIND sessions over zenoh, several at once, that survive restarts
(docs/protocol.md).

Each session runs one `Method` (Algorithm 1 or a baseline) in a spawned worker process; a
thread of the planner relays the worker's candidates to its critic (`services.session_run`).
The planner answers `solve` (admission: a free slot and the world's problem and map, else an
error reply), and for each session it owns `status` and `cancel`; it takes critiques from
`{p}/session/*/critique/*`: only the critic a session was requested for, on the key of its own
id, naming the digest of the awaited candidate. Requests, candidates and critiques are logged
(`services.session_log`) in the planner's state folder; a planner started with the same id
resumes the unfinished sessions found there, and a stopped one (SIGTERM) leaves them there.
"""

from __future__ import annotations

import logging
import os
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from services.admission import fetch_world, fill_defaults
from services.experience_cache import ExperienceCache
from services.messages import (
    CritiqueMsg,
    ProblemMsg,
    ResultMsg,
    SessionEnd,
    SolveReply,
    SolveRequest,
    StatusMsg,
)
from services.remote_critic import SessionInfo
from services.session_log import LoggedSession, PlannerLog
from services.session_run import (
    RunContext,
    SessionCfg,
    SessionRun,
    SessionRunner,
    ended_by_services,
)
from services.wire import MessageError, decode, encode, quote
from services.zenoh_config import Keys, Presence, RemoteError, reply_with

if TYPE_CHECKING:
    import zenoh


log = logging.getLogger(__name__)

#: seconds between compactions of the log while the planner is idle
HOUSEKEEPING: float = 60.0


def default_state_dir(prefix: str, ident: str) -> Path:
    """Where a planner keeps its session log and experience graphs unless told otherwise:
    `$XDG_STATE_HOME/blind/<prefix>/planner-<id>` (`~/.local/state` when unset)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "blind" / prefix.replace("/", "+") / f"planner-{ident}"


@dataclass(frozen=True)
class PlannerCfg:
    """How the planner serves sessions."""

    session: SessionCfg = field(default_factory=SessionCfg)
    #: seconds a solve request waits for its world's problem and map before it is refused
    world_timeout: float = 5.0
    #: seconds a finished session stays answerable (status) before the log forgets it
    keep: float = 600.0
    #: sessions run at once; more are refused with an error reply
    max_sessions: int = 8
    #: folder of the session log and experience graphs; None: `default_state_dir`
    state_dir: Path | None = None

    def __post_init__(self) -> None:
        if self.max_sessions < 1 or self.world_timeout <= 0 or self.keep < 0:
            raise ValueError(
                f"need max_sessions >= 1, world_timeout > 0, keep >= 0, got "
                f"{self.max_sessions}, {self.world_timeout}, {self.keep}"
            )


class PlannerService:
    """Sessions of one planner process and the zenoh callbacks that feed them."""

    def __init__(self, session: zenoh.Session, keys: Keys, ident: str, cfg: PlannerCfg) -> None:
        self.session = session
        self.keys = keys
        self.ident = ident
        self.cfg = cfg
        self.stop = threading.Event()
        self.folder = cfg.state_dir or default_state_dir(keys.prefix, ident)
        self.log = PlannerLog(self.folder)
        self.runs: dict[str, SessionRun] = {}
        self._lock = threading.Lock()
        self._threads: dict[str, threading.Thread] = {}
        self._admitting = 0
        self.critics = Presence(session, keys, "critic")
        self.context = RunContext(
            cfg=cfg.session,
            log=self.log,
            cache=ExperienceCache(self.folder / "experience"),
            stop=self.stop,
            present=self.critics.__contains__,
            publish=lambda sid, payload: session.put(keys.session(sid, "candidate"), payload),
            finish=self.finish,
        )

    def declare(self) -> list[Any]:
        """Declare the solve queryable and the critique subscriber (each session's status and
        cancel queryables are declared with the session)."""
        return [
            self.session.declare_queryable(self.keys.solve(self.ident), self._on_solve),
            self.session.declare_subscriber(self.keys.critique("*", "*"), self._on_critique),
        ]

    def _declare_session(self, run: SessionRun) -> None:
        sid = run.sid

        def answer(make: Callable[[], StatusMsg], what: str) -> Callable[[zenoh.Query], None]:
            return lambda query_: reply_with(query_, make, what)

        run.handles = [
            self.session.declare_queryable(
                self.keys.session(sid, "status"), answer(lambda: self.status(sid), "status")
            ),
            self.session.declare_queryable(
                self.keys.session(sid, "cancel"), answer(lambda: self.cancel(sid), "cancel")
            ),
        ]

    def _start(self, run: SessionRun) -> None:
        """Declare a session's queryables and run it on a thread of its own."""
        thread = None
        with self._lock:
            self.runs[run.sid] = run
            if run.result is None:
                thread = threading.Thread(
                    target=SessionRunner(self.context, run).serve, name=run.sid, daemon=True
                )
                self._threads[run.sid] = thread
        self._declare_session(run)
        if thread is not None:
            thread.start()

    def resume(self) -> None:
        """Re-create the sessions of the log: the unfinished ones run again (by replay), the
        finished ones within the retention period answer their status."""
        self.log.compact(time.time() - self.cfg.keep)
        for logged in self.log.sessions():
            try:
                run = self._from_log(logged)
            except MessageError as err:  # written by another version of the protocol
                log.error("session %s of the log cannot be resumed: %s", logged.sid, err)
                if logged.finished is None:
                    self.log.finish(logged.sid, b"", time.time())  # compacted after `keep`
                continue
            if run.result is None:
                log.info(
                    "session %s: resuming at iteration %d (%d critiques to replay)",
                    run.sid,
                    run.iteration,
                    len(run.critiques),
                )
            self._start(run)

    def _from_log(self, logged: LoggedSession) -> SessionRun:
        request = decode(SolveRequest, logged.request)
        problem = decode(ProblemMsg, logged.problem)
        run = SessionRun(
            request,
            self._info(logged.sid, request, problem),
            logged.problem,
            logged.observation,
            logged.started,
            dict(logged.candidates),
            dict(logged.critiques),
        )
        if logged.result is not None:
            run.result, run.finished = decode(ResultMsg, logged.result), logged.finished or 0.0
        return run

    def _info(self, sid: str, request: SolveRequest, problem: ProblemMsg) -> SessionInfo:
        return SessionInfo(
            sid,
            request.world,
            request.critic,
            self.ident,
            request.method,
            request.budget,
            problem.joint_names,
        )

    def _on_solve(self, query_: zenoh.Query) -> None:
        """Check the request and take a slot now; fetch the world on a thread (the reply comes
        from there, so zenoh's callback threads stay free)."""
        try:
            if query_.payload is None:
                raise MessageError("solve needs a SolveRequest payload, got none")
            request = fill_defaults(decode(SolveRequest, query_.payload.to_bytes()))
            with self._lock:
                active = self._admitting + sum(r.result is None for r in self.runs.values())
                if active >= self.cfg.max_sessions or self.stop.is_set():
                    raise RemoteError(
                        f"planner {self.ident} is serving {active} of {self.cfg.max_sessions} "
                        f"sessions{' and stopping' if self.stop.is_set() else ''}; try another"
                    )
                self._admitting += 1
        except (MessageError, ValueError, RemoteError) as err:
            log.warning("solve %s: %s", query_.key_expr, err)
            query_.reply_err(str(err))
            return
        threading.Thread(target=self._admit, args=(query_, request), daemon=True).start()

    def _admit(self, query_: zenoh.Query, request: SolveRequest) -> None:
        try:
            reply_with(query_, lambda: self._open(request), "solve")
        finally:
            with self._lock:
                self._admitting -= 1

    def _open(self, request: SolveRequest) -> SolveReply:
        """Fetch the world's problem and map, log the session, start it; the reply names it."""
        problem, observation = fetch_world(
            self.session, self.keys, request.world, self.cfg.world_timeout, self.stop
        )
        if self.stop.is_set():
            raise RemoteError(f"planner {self.ident} is stopping; try another")
        sid = f"{self.ident}-{self.log.next_number()}-{secrets.token_hex(3)}"
        started = time.time()
        problem_bytes, observation_bytes = encode(problem), encode(observation)
        self.log.start(sid, encode(request), problem_bytes, observation_bytes, started)
        info = self._info(sid, request, problem)
        self._start(SessionRun(request, info, problem_bytes, observation_bytes, started))
        present = "" if request.critic in self.critics else " (not present yet)"
        log.info(
            "session %s: %s on %s, critic %s%s, budget %d, seed %d, graph seed %d",
            sid,
            request.method,
            request.world,
            request.critic,
            present,
            request.budget,
            request.seed,
            request.graph_seed,
        )
        return SolveReply(sid, self.ident)

    def status(self, sid: str) -> StatusMsg:
        """Where session sid is; KeyError for a session this planner does not know."""
        with self._lock:
            run = self.runs.get(sid)
        if run is None:
            raise KeyError(f"planner {self.ident} has no session {quote(sid)}")
        state = "running" if run.result is None else "finished"
        return StatusMsg(sid, state, run.iteration, run.result)

    def cancel(self, sid: str) -> StatusMsg:
        """End session sid as cancelled (its slot is free at once, its worker stopped within a
        second); a finished session keeps its result. The status after it."""
        with self._lock:
            run = self.runs.get(sid)
        if run is None:
            raise KeyError(f"planner {self.ident} has no session {quote(sid)}")
        self.finish(run, ended_by_services(SessionEnd.CANCELLED, "cancelled by its client", run))
        run.cancelled.set()
        return self.status(sid)

    def finish(self, run: SessionRun, fields: dict[str, Any]) -> None:
        """End a session with ResultMsg fields: logged, then put; the first end wins."""
        with self._lock:
            if run.result is not None:
                return
            now = time.time()
            result = ResultMsg(
                session=run.sid,
                world=run.request.world,
                planner=self.ident,
                method=run.request.method,
                wall_time=now - run.started,
                **fields,
            )
            self.log.finish(run.sid, encode(result), now)
            run.result, run.finished = result, now
            self._threads.pop(run.sid, None)
        self.session.put(self.keys.session(run.sid, "result"), encode(result))
        critic = run.critic
        log.info(
            "session %s ended: %s, teaching effort %d, path length %.2f rad, %.1f s "
            "(%.3f s waiting for %d critiques)",
            run.sid,
            result.status,
            result.teaching_effort,
            result.path_length,
            result.wall_time,
            critic.waited if critic else 0.0,
            len(run.critiques),
        )

    def _on_critique(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            sid, critic = self.keys.critique_of(key)
            critique = decode(CritiqueMsg, sample.payload.to_bytes())
            if (critique.session, critique.critic) != (sid, critic):
                raise MessageError(
                    f"critique of {quote(critique.session)} by {quote(critique.critic)} put on "
                    f"the key of {sid} by {critic}"
                )
        except (MessageError, ValueError) as err:
            log.warning("bad critique on %s: %s", quote(key), err)
            return
        with self._lock:
            run = self.runs.get(sid)
        if run is None:
            log.warning("critique on %s for unknown session %s (from %s)", key, sid, critic)
            return
        if critic != run.request.critic:
            log.warning(
                "refused a critique of session %s from %s: its critic is %s",
                sid,
                critic,
                run.request.critic,
            )
            return
        reason = "the session is not waiting" if run.critic is None else run.critic.offer(critique)
        if reason is None:
            verdict = "accept" if critique.accept else f"{critique.labels.count(False)} bad"
            log.info(
                "session %s iteration %d: %s from %s", sid, critique.iteration, verdict, critic
            )
        else:
            log.info("ignored critique on %s from %s: %s", key, critique.critic, reason)

    def housekeeping(self) -> None:
        """Forget the sessions finished more than `keep` seconds ago (status and log)."""
        cutoff = time.time() - self.cfg.keep
        with self._lock:
            old = [s for s, r in self.runs.items() if r.result is not None and r.finished < cutoff]
            for sid in old:
                for handle in self.runs.pop(sid).handles:
                    handle.undeclare()
        gone = self.log.compact(cutoff)
        if gone:
            log.info("compacted the log: %d finished sessions forgotten", gone)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop: running sessions stay in the log to be resumed; wait for their threads."""
        self.stop.set()
        with self._lock:
            threads = list(self._threads.values())
        for thread in threads:
            thread.join(timeout)
        with self._lock:
            left = [r.sid for r in self.runs.values() if r.result is None]
            for run in self.runs.values():
                for handle in run.handles:
                    handle.undeclare()
        self.critics.close()
        self.log.close()
        if left:
            log.info("stopped; %d sessions left in %s to resume: %s", len(left), self.folder, left)


def serve(
    session: zenoh.Session,
    keys: Keys,
    ident: str,
    cfg: PlannerCfg,
    stop: threading.Event,
    ready: Callable[[], None] = lambda: None,
) -> None:
    """Serve sessions on session until stop is set; unfinished sessions are resumed from the
    planner's log on start and left in it on stop."""
    service = PlannerService(session, keys, ident, cfg)
    service.resume()  # first: the resumed sessions count against max_sessions
    handles = service.declare()
    token = session.liveliness().declare_token(keys.alive("planner", ident))
    log.info("session log and experience graphs in %s", service.folder)
    ready()
    tidy = time.monotonic() + HOUSEKEEPING
    while not stop.wait(0.5):  # wakes often: a signal's Python handler runs on this thread
        if time.monotonic() > tidy:
            service.housekeeping()
            tidy = time.monotonic() + HOUSEKEEPING
    token.undeclare()
    for handle in handles:
        handle.undeclare()
    service.shutdown()
