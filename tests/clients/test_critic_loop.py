"""The critics' protocol loop: each new candidate is handed out once, a lost critique is put
again, and what does not decode or sits on another session's key is dropped."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from blind_engine.loop.critique import Accept, Critique
from clients.critic_loop import AnsweredError, CriticLoop, verdict_text
from services.messages import CandidateMsg, ResultMsg
from services.wire import encode
from services.zenoh_config import Keys

KEYS = Keys("t")


@dataclass
class Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class Sample:
    key_expr: str
    payload: Payload


@dataclass
class FakeSession:
    """The part of a zenoh session the loop uses: subscribers it can be fed through, and puts."""

    callbacks: dict[str, object] = field(default_factory=dict)
    puts: list[tuple[str, bytes]] = field(default_factory=list)

    def declare_subscriber(self, key: str, callback: object) -> FakeSession:
        self.callbacks[key.rsplit("/", 1)[1]] = callback
        return self

    def undeclare(self) -> None:
        pass

    def put(self, key: str, payload: bytes) -> None:
        self.puts.append((key, payload))

    def feed(self, kind: str, sid: str, payload: bytes) -> None:
        self.callbacks[kind](Sample(KEYS.session(sid, kind), Payload(payload)))


def candidate(iteration: int, sid: str = "s1", critic: str = "me", shift: float = 0.0) -> bytes:
    trajectory = np.zeros((5, 8)) + shift
    return encode(
        CandidateMsg(
            sid,
            "w",
            critic,
            "p",
            "blind",
            iteration,
            20,
            tuple(f"j{i}" for i in range(8)),
            trajectory,
            np.array([[0, 2], [2, 4]]),
            np.zeros((5, 3)),
        )
    )


def result(sid: str = "s1") -> bytes:
    return encode(
        ResultMsg(sid, "w", "p", "blind", "accepted", "accepted", True, True, 2, 1.0, 2,
                  np.zeros((5, 8)), 3.0)
    )  # fmt: skip


def test_each_candidate_is_handed_out_once_and_a_lost_critique_is_put_again() -> None:
    session = FakeSession()
    loop = CriticLoop(session, KEYS, "me", "s1")
    session.feed("candidate", "s1", candidate(1))
    session.feed("candidate", "s1", candidate(1))  # the planner's repeat while we think
    first = loop.poll(0.1)
    assert isinstance(first, CandidateMsg) and first.iteration == 1
    assert loop.poll(0.05) is None
    sent = loop.send(first, Critique((False, True)))
    assert encode(sent) == session.puts[-1][1] and sent.digest == first.digest
    assert session.puts[-1][0] == "t/session/s1/critique/me" and sent.labels == (False, True)
    with pytest.raises(AnsweredError):
        loop.send(first, Accept())
    session.feed("candidate", "s1", candidate(1))  # our critique was lost
    assert loop.poll(0.05) is None and len(session.puts) == 2
    assert session.puts[0] == session.puts[1]
    session.feed("candidate", "s1", candidate(2))
    assert loop.poll(0.1).iteration == 2
    session.feed("candidate", "s1", candidate(1))  # late: its critique again, nothing handed out
    assert loop.poll(0.05) is None and len(session.puts) == 3
    session.feed("result", "s1", result())
    assert isinstance(loop.poll(0.1), ResultMsg)


def test_a_forged_candidate_hides_no_real_one_and_others_candidates_are_not_ours() -> None:
    session = FakeSession()
    loop = CriticLoop(session, KEYS, "me", "s1")
    session.feed("candidate", "s1", candidate(1, critic="someone-else"))
    assert loop.poll(0.05) is None
    session.feed("candidate", "s1", candidate(9, shift=1.0))  # forged, a higher iteration
    session.feed("candidate", "s1", candidate(1))  # the planner's real one
    handed = [loop.poll(0.1), loop.poll(0.1)]
    assert [c.iteration for c in handed] == [9, 1]
    assert handed[0].digest != handed[1].digest


def test_undecodable_puts_and_foreign_keys_are_dropped(caplog: pytest.LogCaptureFixture) -> None:
    session = FakeSession()
    loop = CriticLoop(session, KEYS, "me", "*")
    session.feed("candidate", "s1", b"junk")
    session.feed("candidate", "other", candidate(1, sid="s1"))
    assert loop.poll(0.1) is None
    assert "not msgpack" in caplog.text and "put on the key of 'other'" in caplog.text


def test_verdicts_in_words_use_the_tables_numbers() -> None:
    assert verdict_text(()) == "accept"
    assert verdict_text((True, False, False)) == "bad 2 3; good 1"
    assert verdict_text((True, True)) == "bad none; good 1 2"
