"""The planner service: BLIND sessions over zenoh, several at once (docs/protocol.md).

Each session runs one `Method` (Algorithm 1 or a baseline) in a spawned worker process; a
thread of the planner relays the worker's candidates to a `RemoteCritic`. The planner answers
`solve` and `status` queries and takes critiques from `{p}/session/*/critique/*`: only the
critic a session was requested for, on the key of its own id, naming the digest of the awaited
candidate. A bad request gets an error reply, a bad critique a log line.
"""

from __future__ import annotations

import logging
import multiprocessing
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from services.messages import (
    CritiqueMsg,
    Observation,
    ProblemMsg,
    ResultMsg,
    SessionEnd,
    SolveReply,
    SolveRequest,
    StatusMsg,
)
from services.remote_critic import (
    CriticTimeoutError,
    RemoteCritic,
    RemoteCriticCfg,
    SessionInfo,
    SessionStoppedError,
)
from services.session_worker import session_worker
from services.wire import MessageError, decode, encode, quote
from services.zenoh_config import (
    Keys,
    RemoteError,
    query,
    reply_with,
    wait_for_signal,
)

if TYPE_CHECKING:
    import zenoh


log = logging.getLogger(__name__)

#: session workers are spawned, not forked: a fork would copy the zenoh runtime's threads
_SPAWN = multiprocessing.get_context("spawn")


class WorkerDiedError(RuntimeError):
    """A session's worker process exited without a result."""


class PlanningFailedError(RuntimeError):
    """The method raised in the session worker."""


class WorldUnavailableError(RemoteError):
    """The session's world gave no problem or map within the world timeout."""


def _end_of(err: Exception) -> SessionEnd:
    """The end code of a session that the services ended with err."""
    ends = (
        (CriticTimeoutError, SessionEnd.CRITIC_TIMEOUT),
        (SessionStoppedError, SessionEnd.PLANNER_STOPPED),
        (WorldUnavailableError, SessionEnd.WORLD_UNAVAILABLE),
        (WorkerDiedError, SessionEnd.WORKER_DIED),
    )
    return next((end for kind, end in ends if isinstance(err, kind)), SessionEnd.PLANNING_FAILED)


@dataclass(frozen=True)
class PlannerCfg:
    """How the planner serves sessions."""

    critic: RemoteCriticCfg = field(default_factory=RemoteCriticCfg)
    #: seconds to wait for the world's problem and observation
    world_timeout: float = 60.0
    #: seconds a finished session's status stays answerable
    keep: float = 600.0
    #: sessions run at once; more are refused with an error reply
    max_sessions: int = 8

    def __post_init__(self) -> None:
        if self.max_sessions < 1 or self.world_timeout <= 0 or self.keep < 0:
            raise ValueError(
                f"need max_sessions >= 1, world_timeout > 0, keep >= 0, got "
                f"{self.max_sessions}, {self.world_timeout}, {self.keep}"
            )


@dataclass
class SessionRun:
    """The planner's record of one session."""

    request: SolveRequest
    critic: RemoteCritic
    started: float
    #: the session's status queryable, declared by this planner alone (the owner answers)
    status: zenoh.Queryable | None = None
    result: ResultMsg | None = None
    finished: float = 0.0


class PlannerService:
    """Sessions of one planner process and the zenoh callbacks that feed them."""

    def __init__(self, session: zenoh.Session, keys: Keys, ident: str, cfg: PlannerCfg) -> None:
        self.session = session
        self.keys = keys
        self.ident = ident
        self.cfg = cfg
        self.stop = threading.Event()
        self.runs: dict[str, SessionRun] = {}
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._count = 0

    def declare(self) -> list[object]:
        """Declare the solve queryable and the critique subscriber (each session's status
        queryable is declared with the session)."""
        return [
            self.session.declare_queryable(self.keys.solve(self.ident), self._on_solve),
            self.session.declare_subscriber(self.keys.critique("*", "*"), self._on_critique),
        ]

    def _on_solve(self, query_: zenoh.Query) -> None:
        reply_with(query_, lambda: self.start(query_), "solve")

    def _status_queryable(self, sid: str) -> zenoh.Queryable:
        def answer(query_: zenoh.Query) -> None:
            reply_with(query_, lambda: self.status(sid), "status")

        return self.session.declare_queryable(self.keys.session(sid, "status"), answer)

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
        reason = run.critic.offer(critique)
        if reason is None:
            verdict = "accept" if critique.accept else f"{critique.labels.count(False)} bad"
            log.info(
                "session %s iteration %d: %s from %s",
                sid,
                critique.iteration,
                verdict,
                critique.critic,
            )
        else:
            log.info("ignored critique on %s from %s: %s", key, critique.critic, reason)

    def start(self, query_: zenoh.Query) -> SolveReply:
        """Check a solve request and start its session; the reply names the session."""
        from blind_engine.loop.episode import BlindCfg
        from blind_engine.methods.registry import METHOD_NAMES
        from blind_engine.task.features import DEFAULT_FEATURES, FEATURE_SETS

        if query_.payload is None:
            raise MessageError("solve needs a SolveRequest payload, got none")
        request = decode(SolveRequest, query_.payload.to_bytes())
        # the method's defaults, named in the session's candidates and result
        request = replace(
            request,
            budget=request.budget or BlindCfg().budget,
            features=request.features or DEFAULT_FEATURES,
        )
        if request.method not in METHOD_NAMES:
            raise ValueError(f"method must be one of {METHOD_NAMES}, got {quote(request.method)}")
        if request.features and request.features not in FEATURE_SETS:
            raise ValueError(
                f"features must be one of {list(FEATURE_SETS)}, got {quote(request.features)}"
            )
        with self._lock:
            self._prune()
            active = sum(r.result is None for r in self.runs.values())
            if active >= self.cfg.max_sessions or self.stop.is_set():
                raise RemoteError(
                    f"planner {self.ident} is serving {active} of {self.cfg.max_sessions} "
                    f"sessions{' and stopping' if self.stop.is_set() else ''}; try another"
                )
            self._count += 1
            sid = f"{self.ident}-{self._count}-{secrets.token_hex(3)}"
            info = SessionInfo(
                sid, request.world, request.critic, self.ident, request.method, request.budget, ()
            )
            critic_key = self.keys.session(sid, "candidate")
            critic = RemoteCritic(
                info,
                lambda payload: self.session.put(critic_key, payload),
                self.cfg.critic,
                self.stop,
            )
            self.runs[sid] = SessionRun(
                request, critic, time.monotonic(), self._status_queryable(sid)
            )
        thread = threading.Thread(target=self._serve, args=(sid,), name=sid, daemon=True)
        self._threads.append(thread)
        thread.start()
        log.info(
            "session %s: %s on %s, critic %s, budget %d, seed %d",
            sid,
            request.method,
            request.world,
            request.critic,
            request.budget,
            request.seed,
        )
        return SolveReply(sid, self.ident)

    def status(self, sid: str) -> StatusMsg:
        """Where session sid is; KeyError for a session this planner does not know."""
        with self._lock:
            run = self.runs.get(sid)
        if run is None:
            raise KeyError(f"planner {self.ident} has no session {quote(sid)}")
        state = "running" if run.result is None else "finished"
        return StatusMsg(sid, state, run.critic.iteration, run.result)

    def _prune(self) -> None:
        now = time.monotonic()
        for sid in [
            s for s, r in self.runs.items() if r.result and now - r.finished > self.cfg.keep
        ]:
            self.runs.pop(sid).status.undeclare()

    def _serve(self, sid: str) -> None:
        """Run one session to its end and put its result; never raises."""
        run = self.runs[sid]
        request = run.request
        try:
            fields = self._solve(run)
        except Exception as err:  # the session ends with its reason; the planner keeps serving
            if not isinstance(err, (RemoteError, MessageError, ValueError, RuntimeError)):
                log.exception("session %s failed", sid)
            fields = dict(
                end=_end_of(err),
                status=str(err) or type(err).__name__,
                success=False,
                accepted=False,
                teaching_effort=run.critic.shown,
                path_length=0.0,
                iterations=run.critic.shown,
                trajectory=np.zeros((0, 8)),
            )
        result = ResultMsg(
            session=sid,
            world=request.world,
            planner=self.ident,
            method=request.method,
            wall_time=time.monotonic() - run.started,
            **fields,
        )
        with self._lock:
            run.result = result
            run.finished = time.monotonic()
        self.session.put(self.keys.session(sid, "result"), encode(result))
        log.info(
            "session %s ended: %s, teaching effort %d, path length %.2f rad, %.1f s "
            "(%.3f s waiting for %d critiques)",
            sid,
            result.status,
            result.teaching_effort,
            result.path_length,
            result.wall_time,
            run.critic.waited,
            run.critic.shown,
        )

    def _solve(self, run: SessionRun) -> dict[str, Any]:
        """Fetch the world's problem and map, run the method in a worker process, relay reviews.

        The method runs in its own process because long native calls (pinocchio, PIQP) hold
        the GIL for seconds, which would starve this process's zenoh callbacks (measured: 3.9 s).
        """
        request = run.request
        started = time.perf_counter()
        problem = self._fetch(request.world, "problem", ProblemMsg)
        observation = self._fetch(request.world, "observation", Observation)
        log.info(
            "session %s: problem and map of %s fetched in %.3f s",
            run.critic.info.session,
            request.world,
            time.perf_counter() - started,
        )
        info = run.critic.info
        run.critic.info = replace(info, joint_names=problem.joint_names)
        here, there = _SPAWN.Pipe()
        worker = _SPAWN.Process(
            target=session_worker,
            args=(there, request, encode(problem), encode(observation)),
            name=f"blind-session-{info.session}",
            daemon=True,
        )
        worker.start()
        there.close()
        try:
            while True:
                if not here.poll(0.5):
                    if not worker.is_alive():
                        raise WorkerDiedError(f"session worker exited with code {worker.exitcode}")
                    if self.stop.is_set():
                        raise SessionStoppedError("planner stopped while planning")
                    continue
                kind, body = here.recv()
                if kind == "review":
                    here.send(run.critic.review(body))
                elif kind == "error":
                    raise PlanningFailedError(body)
                else:
                    return body
        finally:
            here.close()
            worker.join(2.0)
            if worker.is_alive():
                worker.kill()
                worker.join(5.0)

    def _fetch(self, world: str, what: str, cls: type) -> object:
        """Query a world's problem or observation, retrying until world_timeout."""
        deadline = time.monotonic() + self.cfg.world_timeout
        while True:
            try:
                return query(self.session, self.keys.world(world, what), cls, timeout=5.0)
            except RemoteError as err:
                if self.stop.is_set() or time.monotonic() > deadline:
                    raise WorldUnavailableError(f"world {world!r} did not answer: {err}") from err
                self.stop.wait(0.5)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop the sessions (each ends with a result) and wait for their threads."""
        self.stop.set()
        for thread in self._threads:
            thread.join(timeout)
        with self._lock:
            for run in self.runs.values():
                run.status.undeclare()


def serve(
    session: zenoh.Session,
    keys: Keys,
    ident: str,
    cfg: PlannerCfg,
    stop: threading.Event,
    ready: Callable[[], None] = lambda: None,
) -> None:
    """Serve sessions on session until stop is set, then end them (each with a result)."""
    service = PlannerService(session, keys, ident, cfg)
    handles = service.declare()
    token = session.liveliness().declare_token(keys.alive("planner", ident))
    ready()
    wait_for_signal(stop)
    token.undeclare()
    service.shutdown()
    for handle in handles:
        handle.undeclare()
