"""The planner's side of a critic over zenoh: put the candidate, wait for its critique.

`RemoteCritic.review` puts a `CandidateMsg` and puts it again every `repeat` seconds until a
valid critique of that iteration is offered, so a critic that joins late or restarts still sees
it (docs/protocol.md, step 4). Critiques arrive from a zenoh callback through `offer`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from blind_engine.loop.critique import Accept, Candidate, Critique
from services.messages import CandidateMsg, CritiqueMsg
from services.wire import encode


class CriticTimeoutError(RuntimeError):
    """No critique of the awaited iteration arrived in time."""


class SessionStoppedError(RuntimeError):
    """The planner is shutting down while a critique is awaited."""


@dataclass(frozen=True)
class RemoteCriticCfg:
    """Timing of the wait for a critique."""

    #: seconds between puts of the same candidate while no critique has come
    repeat: float = 1.0
    #: seconds to wait for the critique of one candidate before giving up
    timeout: float = 600.0

    def __post_init__(self) -> None:
        if not (0 < self.repeat <= self.timeout):
            raise ValueError(f"need 0 < repeat <= timeout, got {self.repeat}, {self.timeout}")


@dataclass(frozen=True)
class SessionInfo:
    """What every candidate of a session carries besides the trajectory."""

    session: str
    world: str
    critic: str
    planner: str
    method: str
    budget: int
    joint_names: tuple[str, ...]


class RemoteCritic:
    """A `blind_engine.critique.Critic` whose verdicts come over zenoh."""

    def __init__(
        self,
        info: SessionInfo,
        publish: Callable[[bytes], None],
        cfg: RemoteCriticCfg,
        stop: threading.Event,
    ) -> None:
        """Put candidates with `publish`; give up when `stop` is set."""
        self.info = info
        self.cfg = cfg
        self._publish = publish
        self._stop = stop
        self._lock = threading.Lock()
        self._arrived = threading.Event()
        self._awaiting: tuple[int, int] | None = None
        self._answer: CritiqueMsg | None = None
        #: candidates put so far (the teaching effort when the session ends)
        self.shown = 0
        #: iteration of the last candidate put, 0 before the first
        self.iteration = 0
        #: seconds spent waiting for critiques (for the overhead measurement)
        self.waited = 0.0

    def review(self, candidate: Candidate) -> Accept | Critique:
        """Put the candidate until its critique comes (CriticTimeoutError, SessionStoppedError)."""
        i = self.info
        message = CandidateMsg(
            session=i.session,
            world=i.world,
            critic=i.critic,
            planner=i.planner,
            method=i.method,
            iteration=candidate.iteration,
            budget=i.budget,
            joint_names=i.joint_names,
            trajectory=candidate.trajectory,
            segment_steps=candidate.segment_steps,
            ee_positions=candidate.ee_positions,
        )
        payload = encode(message)
        with self._lock:
            self._awaiting = (candidate.iteration, candidate.n_segments, message.digest)
            self._answer = None
            self._arrived.clear()
        self.shown += 1
        self.iteration = candidate.iteration
        start = time.monotonic()
        try:
            while True:
                self._publish(payload)
                if self._arrived.wait(self.cfg.repeat):
                    break
                if self._stop.is_set():
                    raise SessionStoppedError(
                        f"planner stopped while awaiting {candidate.iteration}"
                    )
                if time.monotonic() - start > self.cfg.timeout:
                    raise CriticTimeoutError(
                        f"critic timed out: no critique of iteration {candidate.iteration} "
                        f"within {self.cfg.timeout} s"
                    )
        finally:
            self.waited += time.monotonic() - start
        with self._lock:
            answer, self._awaiting = self._answer, None
        assert answer is not None
        return Accept() if answer.accept else Critique(answer.labels)

    def offer(self, critique: CritiqueMsg) -> str | None:
        """Take a critique from the wire; the reason it was ignored, or None if it was taken."""
        with self._lock:
            if self._awaiting is None:
                return f"iteration {critique.iteration} is not awaited: stale or duplicate"
            iteration, n_segments, digest = self._awaiting
            if critique.iteration != iteration:
                return f"iteration {critique.iteration} while awaiting {iteration}: stale"
            if critique.digest != digest:
                return f"digest {critique.digest} is not that of candidate {iteration} ({digest})"
            if self._answer is not None:
                return f"iteration {critique.iteration} already has a critique: duplicate"
            if not critique.accept and len(critique.labels) != n_segments:
                return f"{len(critique.labels)} labels for a candidate of {n_segments} segments"
            self._answer = critique
            self._arrived.set()
        return None
