"""The zenoh-side critic re-puts a candidate until the critique of its iteration arrives."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from blind_engine.loop.critique import Accept, Candidate, Critique
from services.messages import CandidateMsg, CritiqueMsg
from services.remote_critic import (
    CriticTimeoutError,
    RemoteCritic,
    RemoteCriticCfg,
    SessionInfo,
    verdict,
)
from services.wire import decode, encode

INFO = SessionInfo("s1", "box0", "oracle", "p", "blind", 20, tuple(f"j{i}" for i in range(8)))


def candidate(iteration: int) -> CandidateMsg:
    return INFO.message(Candidate(iteration, np.zeros((5, 8)), ((0, 2), (2, 4)), np.zeros((5, 3))))


def review(critic: RemoteCritic, iteration: int) -> Accept | Critique:
    message = candidate(iteration)
    return verdict(critic.review(message, encode(message)))


def test_late_critique_is_taken_after_reputs_and_stale_ones_are_ignored() -> None:
    puts: list[CandidateMsg] = []
    critic = RemoteCritic(
        lambda b: puts.append(decode(CandidateMsg, b)), RemoteCriticCfg(0.02, 5.0), lambda: None
    )
    reasons: list[str | None] = []

    def critic_side() -> None:
        while len(puts) < 3:
            threading.Event().wait(0.01)
        d = puts[0].digest
        reasons.append(critic.offer(CritiqueMsg("s1", "c", 2, d, True, ())))
        reasons.append(critic.offer(CritiqueMsg("s1", "c", 1, d, False, (True,))))
        reasons.append(critic.offer(CritiqueMsg("s1", "c", 1, "f" * 32, False, (True, False))))
        reasons.append(critic.offer(CritiqueMsg("s1", "c", 1, d, False, (True, False))))
        reasons.append(critic.offer(CritiqueMsg("s1", "c", 1, d, True, ())))

    worker = threading.Thread(target=critic_side)
    worker.start()
    assert review(critic, 1) == Critique((True, False))
    worker.join()
    assert len(puts) >= 3 and {p.iteration for p in puts} == {1}
    assert "while awaiting 1: stale" in reasons[0]
    assert "1 labels for a candidate of 2 segments" in reasons[1]
    assert f"digest {'f' * 32} is not that of candidate 1" in reasons[2]
    assert reasons[3] is None and "duplicate" in reasons[4]


def test_accept_then_timeout() -> None:
    puts: list[bytes] = []
    critic = RemoteCritic(puts.append, RemoteCriticCfg(0.01, 0.05), lambda: None)

    def accept() -> None:
        while not puts:
            threading.Event().wait(0.005)
        digest = decode(CandidateMsg, puts[0]).digest
        critic.offer(CritiqueMsg("s1", "c", 1, digest, True, ()))

    timer = threading.Thread(target=accept)
    timer.start()
    assert review(critic, 1) == Accept()
    with pytest.raises(CriticTimeoutError, match=r"iteration 2 within 0\.05 s"):
        review(critic, 2)


def test_the_sessions_check_ends_the_wait() -> None:
    """What `check` raises (the session cancelled, the planner stopping, the critic absent)
    ends the wait at the next put; a critique offered afterwards is not awaited."""
    puts: list[bytes] = []

    def check() -> None:
        if len(puts) >= 2:
            raise RuntimeError("cancelled")

    critic = RemoteCritic(puts.append, RemoteCriticCfg(0.01, 5.0), check)
    with pytest.raises(RuntimeError, match="cancelled"):
        review(critic, 1)
    late = CritiqueMsg("s1", "c", 1, candidate(1).digest, True, ())
    assert "not awaited" in critic.offer(late)
