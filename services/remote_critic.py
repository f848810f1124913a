"""The planner's side of a critic over zenoh: put the candidate, wait for its critique.

`RemoteCritic.review` puts a `CandidateMsg` and puts it again every `repeat` seconds until a
valid critique of that iteration is offered, so a critic that joins late or restarts still sees
it (docs/protocol.md, step 4). Critiques arrive from a zenoh callback through `offer`. Between
puts it calls the session's `check`, which raises to end the wait (the planner stopping, the
session cancelled, the critic absent).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from blind_engine.loop.critique import Accept, Candidate, Critique
from services.messages import CandidateMsg, CritiqueMsg


class CriticTimeoutError(RuntimeError):
    """No critique of the awaited iteration arrived in time."""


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

    def message(self, candidate: Candidate) -> CandidateMsg:
        """The wire message of one of the session's candidates."""
        return CandidateMsg(
            session=self.session,
            world=self.world,
            critic=self.critic,
            planner=self.planner,
            method=self.method,
            iteration=candidate.iteration,
            budget=self.budget,
            joint_names=self.joint_names,
            trajectory=candidate.trajectory,
            segment_steps=candidate.segment_steps,
            ee_positions=candidate.ee_positions,
        )


def verdict(critique: CritiqueMsg) -> Accept | Critique:
    """The engine's verdict of a wire critique."""
    return Accept() if critique.accept else Critique(critique.labels)


class RemoteCritic:
    """Waits for the critiques of one session's candidates, which come over zenoh."""

    def __init__(
        self,
        publish: Callable[[bytes], None],
        cfg: RemoteCriticCfg,
        check: Callable[[], None],
    ) -> None:
        """Put candidates with `publish`; between puts call `check`, which raises to give up."""
        self.cfg = cfg
        self._publish = publish
        self._check = check
        self._lock = threading.Lock()
        self._arrived = threading.Event()
        self._awaiting: tuple[int, int, str] | None = None
        self._answer: CritiqueMsg | None = None
        #: seconds spent waiting for critiques (for the overhead measurement)
        self.waited = 0.0

    def review(self, message: CandidateMsg, payload: bytes) -> CritiqueMsg:
        """Put the candidate (its encoded payload) until its critique comes, and return it
        (CriticTimeoutError, or what `check` raises)."""
        with self._lock:
            self._awaiting = (message.iteration, len(message.segment_steps), message.digest)
            self._answer = None
            self._arrived.clear()
        start = time.monotonic()
        try:
            while True:
                self._publish(payload)
                if self._arrived.wait(self.cfg.repeat):
                    break
                self._check()
                if time.monotonic() - start > self.cfg.timeout:
                    raise CriticTimeoutError(
                        f"critic timed out: no critique of iteration {message.iteration} "
                        f"within {self.cfg.timeout} s"
                    )
        finally:
            self.waited += time.monotonic() - start
            with self._lock:
                answer, self._awaiting = self._answer, None
        assert answer is not None
        return answer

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
