"""One session in the planner: its worker process, the relay of its reviews, and its replay.

A session is deterministic given its request, its world's problem and map, its G_exp and the
critiques it got. Every candidate is logged (`services.session_log`) before it is put and every
critique before the worker gets it, so a session is resumed (after a planner restart) or its
crashed worker restarted by running a fresh worker and answering its reviews from the log: each
replayed candidate's digest must equal the logged one (else the session ends `replay diverged`);
from the first iteration without a logged critique on, the candidates go to the critic again.
"""

from __future__ import annotations

import logging
import multiprocessing
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.experience_cache import ExperienceCache, graph_key, map_bytes
from services.messages import CritiqueMsg, Observation, ResultMsg, SessionEnd, SolveRequest
from services.remote_critic import (
    CriticTimeoutError,
    RemoteCritic,
    RemoteCriticCfg,
    SessionInfo,
    verdict,
)
from services.session_log import PlannerLog
from services.session_worker import session_worker
from services.wire import MessageError, decode, encode
from services.zenoh_config import RemoteError

log = logging.getLogger(__name__)

#: session workers are spawned, not forked: a fork would copy the zenoh runtime's threads
_SPAWN = multiprocessing.get_context("spawn")


class WorkerDiedError(RuntimeError):
    """A session's worker process exited without a result."""


class PlanningFailedError(RuntimeError):
    """The method raised in the session worker."""


class ReplayDivergedError(RuntimeError):
    """A replayed candidate is not the one the log holds."""


class CriticAbsentError(RuntimeError):
    """The session's critic held no liveliness token for the join timeout."""


class CancelledError(RuntimeError):
    """The client cancelled the session (its result is written already)."""


class PlannerStoppingError(RuntimeError):
    """The planner is stopping: the session stays in the log, to be resumed."""


_ENDS: tuple[tuple[type[Exception], SessionEnd], ...] = (
    (CriticTimeoutError, SessionEnd.CRITIC_TIMEOUT),
    (CriticAbsentError, SessionEnd.CRITIC_ABSENT),
    (ReplayDivergedError, SessionEnd.REPLAY_DIVERGED),
    (WorkerDiedError, SessionEnd.WORKER_DIED),
)


def end_of(err: Exception) -> SessionEnd:
    """The end code of a session that the services ended with err."""
    return next((end for kind, end in _ENDS if isinstance(err, kind)), SessionEnd.PLANNING_FAILED)


@dataclass(frozen=True)
class SessionCfg:
    """How a planner runs each session."""

    critic: RemoteCriticCfg = field(default_factory=RemoteCriticCfg)
    #: seconds a session's critic may hold no liveliness token (from the session's start or
    #: resume, or since the token went) before the session ends as `critic absent`
    join_timeout: float = 60.0
    #: restarts of a crashed session worker (each a replay) before the session ends
    worker_restarts: int = 2

    def __post_init__(self) -> None:
        if self.join_timeout <= 0 or self.worker_restarts < 0:
            raise ValueError(
                f"need join_timeout > 0 and worker_restarts >= 0, got {self.join_timeout}, "
                f"{self.worker_restarts}"
            )


@dataclass
class SessionRun:
    """The planner's record of one session."""

    request: SolveRequest
    info: SessionInfo
    #: the encoded ProblemMsg and Observation it was admitted with
    problem: bytes
    observation: bytes
    #: Unix time of the request, s
    started: float
    #: digest of each logged candidate, by iteration
    candidates: dict[int, str] = field(default_factory=dict)
    #: each logged critique (encoded), by iteration
    critiques: dict[int, bytes] = field(default_factory=dict)
    critic: RemoteCritic | None = None
    #: its status and cancel queryables, declared by this planner alone (the owner answers)
    handles: list[Any] = field(default_factory=list)
    result: ResultMsg | None = None
    #: Unix time of the end, s
    finished: float = 0.0
    cancelled: threading.Event = field(default_factory=threading.Event)

    @property
    def sid(self) -> str:
        return self.info.session

    @property
    def iteration(self) -> int:
        """The last candidate shown, 0 before the first."""
        return max(self.candidates, default=0)


@dataclass(frozen=True)
class RunContext:
    """What a session's run uses of its planner."""

    cfg: SessionCfg
    log: PlannerLog
    cache: ExperienceCache
    #: the planner's stop event: sessions stay in the log when it is set
    stop: threading.Event
    #: whether a critic id holds a liveliness token
    present: Callable[[str], bool]
    #: put a candidate of session sid
    publish: Callable[[str, bytes], None]
    #: end a session with ResultMsg fields (the first end wins)
    finish: Callable[[SessionRun, dict[str, Any]], None]


def ended_by_services(end: SessionEnd, status: str, run: SessionRun) -> dict[str, Any]:
    """The ResultMsg fields of a session the services ended before its method did."""
    shown = len(run.candidates)
    return dict(
        end=end,
        status=status,
        success=False,
        accepted=False,
        teaching_effort=shown,
        path_length=0.0,
        iterations=shown,
        trajectory=np.zeros((0, 8)),
    )


def graph_settings() -> str:
    """The methods' settings as a key part of G_exp: the defaults, which every session plans
    with (its budget and feature set do not change G_exp)."""
    from blind_engine.methods.config import MethodCfg

    return repr(MethodCfg())


class SessionRunner:
    """Runs one session on a thread: admitted, resumed, or restarted after its worker died."""

    def __init__(self, ctx: RunContext, run: SessionRun) -> None:
        self.ctx = ctx
        self.run = run
        self._absent_since: float | None = None
        self._claimed: str | None = None
        self._worker: multiprocessing.process.BaseProcess | None = None
        run.critic = RemoteCritic(
            lambda payload: ctx.publish(run.sid, payload), ctx.cfg.critic, self.check
        )

    def check(self) -> None:
        """Raise when the session must stop waiting: cancelled, planner stopping, worker dead
        (also while a critique is awaited), critic absent."""
        if self.run.cancelled.is_set():
            raise CancelledError(f"session {self.run.sid} cancelled")
        if self.ctx.stop.is_set():
            raise PlannerStoppingError("planner stopping")
        if self._worker is not None and not self._worker.is_alive():
            raise WorkerDiedError(f"session worker exited with code {self._worker.exitcode}")
        now, critic = time.monotonic(), self.run.request.critic
        if self.ctx.present(critic):
            self._absent_since = None
        elif self._absent_since is None:
            self._absent_since = now
        elif now - self._absent_since > self.ctx.cfg.join_timeout:
            raise CriticAbsentError(
                f"critic absent: {critic} held no liveliness token for "
                f"{self.ctx.cfg.join_timeout:g} s"
            )

    def serve(self) -> None:
        """Run the session to its end and write its result; never raises."""
        run = self.run
        try:
            fields = self._solve()
        except CancelledError:
            log.info("session %s cancelled", run.sid)
            return
        except PlannerStoppingError:
            log.info(
                "session %s left in the log at iteration %d, to resume", run.sid, run.iteration
            )
            return
        except Exception as err:  # the session ends with its reason; the planner keeps serving
            if not isinstance(err, (RemoteError, MessageError, ValueError, RuntimeError)):
                log.exception("session %s failed", run.sid)
            fields = ended_by_services(end_of(err), str(err) or type(err).__name__, run)
        finally:
            run.problem = run.observation = b""  # the log keeps them for a resume
        self.ctx.finish(run, fields)

    def _solve(self) -> dict[str, Any]:
        """Run the worker (a graph method's G_exp is keyed here), restart it by replay when it
        dies."""
        from blind_engine.methods.registry import make_method

        run, ctx = self.run, self.ctx
        key = ""
        if make_method(run.request.method).uses_experience:
            grid = map_bytes(decode(Observation, run.observation))
            key = graph_key(
                run.request.world, run.problem, grid, graph_settings(), run.request.graph_seed
            )
        restarts = 0
        try:
            while True:
                try:
                    return self._relay(key)
                except WorkerDiedError as err:
                    if restarts >= ctx.cfg.worker_restarts:
                        raise WorkerDiedError(f"{err}, {restarts} restarts") from err
                    restarts += 1
                    log.warning(
                        "session %s: %s; restart %d of %d replays %d critiques",
                        run.sid,
                        err,
                        restarts,
                        ctx.cfg.worker_restarts,
                        len(run.critiques),
                    )
        finally:
            if self._claimed:
                ctx.cache.release(self._claimed)

    def _relay(self, key: str) -> dict[str, Any]:
        """Run one worker: answer its request for G_exp (from the cache, waiting while another
        session's worker plans it, or "plan it") and its reviews (from the log, else from the
        critic) until its result.

        The method runs in its own process because long native calls (pinocchio, PIQP) hold
        the GIL for seconds, which would starve this process's zenoh callbacks (measured: 3.9 s).
        """
        run = self.run
        here, there = _SPAWN.Pipe()
        worker = _SPAWN.Process(
            target=session_worker,
            args=(there, run.request, run.problem, run.observation),
            name=f"blind-session-{run.sid}",
            daemon=True,
        )
        worker.start()
        there.close()
        self._worker = worker
        log.info(
            "session %s: worker pid %d started (%d critiques to replay)",
            run.sid,
            worker.pid,
            len(run.critiques),
        )
        done = False
        try:
            while True:
                if not here.poll(0.5):
                    self.check()
                    continue
                try:
                    kind, body = here.recv()
                    if kind == "review":
                        here.send(self._review(body))
                        continue
                    if kind == "experience?":  # another session may be planning it: wait
                        found = None  # still ours to plan, if an earlier worker of ours died at it
                        if self._claimed != key:
                            found = self.ctx.cache.fetch_or_claim(
                                run.request.world, key, self.check
                            )
                            self._claimed = None if found is not None else key
                        here.send(found)
                        continue
                except (EOFError, BrokenPipeError):
                    worker.join(5.0)
                    raise WorkerDiedError(
                        f"session worker exited with code {worker.exitcode}"
                    ) from None
                if kind == "experience":
                    self.ctx.cache.put(run.request.world, key, body)
                    self._claimed = None
                    log.info(
                        "session %s: planned the G_exp of %s (graph seed %d), shared from now on",
                        run.sid,
                        run.request.world,
                        run.request.graph_seed,
                    )
                elif kind == "error":
                    done = True
                    raise PlanningFailedError(body)
                else:
                    done = True
                    return body
        finally:
            self._worker = None
            here.close()
            if not done:  # stopped, cancelled or given up: its work is of no use
                worker.kill()
            worker.join(5.0)
            if worker.is_alive():
                worker.kill()
                worker.join(5.0)

    def _review(self, candidate: Any) -> Any:
        """The verdict on one of the worker's candidates: logged (replay), else the critic's."""
        run, journal = self.run, self.ctx.log
        message = run.info.message(candidate)
        payload = encode(message)
        i = message.iteration
        logged = run.candidates.get(i)
        if logged is not None and logged != message.digest:
            raise ReplayDivergedError(
                f"replay diverged: candidate {i} has digest {message.digest}, the log holds "
                f"{logged}"
            )
        if i in run.critiques:
            return verdict(decode(CritiqueMsg, run.critiques[i]))
        if logged is None:
            journal.step(run.sid, i, "candidate", message.digest, payload)
            run.candidates[i] = message.digest
        assert run.critic is not None
        critique = run.critic.review(message, payload)
        taken = encode(critique)
        journal.step(run.sid, i, "critique", critique.digest, taken)
        run.critiques[i] = taken
        return verdict(critique)
