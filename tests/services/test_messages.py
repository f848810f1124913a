"""Wire messages survive a round trip and every malformed payload is refused with its reason."""

from __future__ import annotations

import dataclasses

import msgpack
import numpy as np
import pytest

from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    Observation,
    ResultMsg,
    SessionEnd,
    Shape,
    SolveRequest,
    StatusMsg,
    Truth,
)
from services.wire import MessageError, decode, encode
from services.zenoh_config import Keys

JOINTS = tuple(f"j{i}" for i in range(8))


def candidate(**over: object) -> CandidateMsg:
    rng = np.random.default_rng(0)
    fields = dict(
        session="s-1",
        world="box0",
        critic="oracle",
        planner="p",
        method="blind",
        iteration=1,
        budget=20,
        joint_names=JOINTS,
        trajectory=rng.normal(size=(7, 8)),
        segment_steps=[[0, 2], [2, 6]],
        ee_positions=rng.normal(size=(7, 3)),
    )
    fields.update(over)
    return CandidateMsg(**fields)


def tampered(message: CandidateMsg, **over: object) -> bytes:
    data = msgpack.unpackb(encode(message))
    data.update(over)
    return msgpack.packb(data, use_bin_type=True)


def test_candidate_round_trip_keeps_arrays_exactly() -> None:
    sent = candidate()
    got = decode(CandidateMsg, encode(sent))
    np.testing.assert_array_equal(got.trajectory, sent.trajectory)
    np.testing.assert_array_equal(got.segment_steps, [[0, 2], [2, 6]])
    assert got.joint_names == JOINTS and got.session == "s-1"


def test_nested_messages_round_trip() -> None:
    result = ResultMsg(
        session="s", world="w", planner="p", method="blind", end="accepted",
        status="accepted at query 3", success=True,
        accepted=True, teaching_effort=3, path_length=4.5, iterations=3,
        trajectory=np.zeros((0, 8)), wall_time=1.5,
    )  # fmt: skip
    got = decode(StatusMsg, encode(StatusMsg("s", "finished", 3, result)))
    assert got.result is not None and got.result.summary()["teaching_effort"] == 3
    assert got.result.end == SessionEnd.ACCEPTED
    with pytest.raises(MessageError, match="end must be one of"):
        dataclasses.replace(result, end="exploded")
    box = Shape("wall", "box", [0.1, 0.2, 0.3], np.eye(4), False, [1.0, 0.0, 0.0])
    can = Shape("can", "cylinder", [0.03, 0.14], np.eye(4), True, [0.0, 1.0, 0.0])
    truth = decode(Truth, encode(Truth("w", "box", 0, (box, can), ())))
    assert [s.kind for s in truth.solids] == ["box", "cylinder"]
    np.testing.assert_array_equal(truth.solids[1].size, [0.03, 0.14])


def test_observation_grid_keeps_uint8_states() -> None:
    states = np.random.default_rng(1).integers(0, 3, size=(4, 5, 6), dtype=np.uint8)
    obs = Observation("w", 0, 1.0, np.eye(4), b"octomap", 0.025, np.zeros(3), states)
    got = decode(Observation, encode(obs))
    np.testing.assert_array_equal(got.grid_states, states)
    assert got.octomap == b"octomap"


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xc1not msgpack", "not msgpack"),
        (msgpack.packb([1, 2, 3]), "must be a map"),
        (tampered(candidate(), v=2), "v must be 1"),
        (tampered(candidate(), iteration="one"), "iteration must be an integer"),
        (tampered(candidate(), session="a/b"), "session must match"),
        (tampered(candidate(), extra=1), "unknown fields ['extra']"),
    ],
)
def test_malformed_payload_is_refused_with_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(MessageError, match=reason.replace("[", r"\[").replace("]", r"\]")):
        decode(CandidateMsg, payload)


def array(values: np.ndarray) -> dict[str, object]:
    return {"dtype": values.dtype.str, "shape": list(values.shape), "data": values.tobytes()}


def test_wrong_shapes_nan_and_dtype_are_refused() -> None:
    msg = candidate()
    nan = msg.trajectory.copy()
    nan[3, 2] = np.nan
    cases = {
        "along D": tampered(msg, trajectory=array(np.zeros((7, 7)))),
        "along T": tampered(msg, ee_positions=array(np.zeros((6, 3)))),
        "finite": tampered(msg, trajectory=array(nan)),
        "dtype '<i8'": tampered(msg, segment_steps=array(np.zeros((2, 2)))),
        "data holds": tampered(msg, trajectory={"dtype": "<f8", "shape": [7, 8], "data": b"x"}),
        "contiguous": tampered(msg, segment_steps=array(np.array([[0, 3], [2, 6]]))),
    }
    for reason, payload in cases.items():
        with pytest.raises(MessageError, match=reason):
            decode(CandidateMsg, payload)


def test_critique_labels_must_match_verdict() -> None:
    d = "ab" * 16
    CritiqueMsg("s", "c", 2, d, False, (True, False))
    with pytest.raises(MessageError, match="accept=True with 1 labels"):
        CritiqueMsg("s", "c", 2, d, True, (True,))
    with pytest.raises(MessageError, match="labels\\[1\\] must be a bool"):
        decode(
            CritiqueMsg, encode(CritiqueMsg("s", "c", 2, d, False, (True, False)))[:-1] + b"\x01"
        )
    with pytest.raises(MessageError, match="digest must be 32 hex digits"):
        CritiqueMsg("s", "c", 2, "nothex", True, ())
    with pytest.raises(MessageError, match="budget, seed and graph_seed must be >= 0"):
        SolveRequest("w", "c", "blind", -1, 0, "")
    with pytest.raises(MessageError, match="graph_seed must be >= 0"):
        SolveRequest("w", "c", graph_seed=-1)
    assert SolveRequest("w", "c").budget == 0  # the planner's default
    assert SolveRequest("w", "c", graph_seed=2**64 - 1).graph_seed == 2**64 - 1  # a world seed


def test_keys_name_the_session() -> None:
    keys = Keys("blind")
    assert keys.session("abc", "result") == "blind/session/abc/result"
    assert keys.session_of("blind/session/abc/result") == "abc"
    with pytest.raises(ValueError, match="not a blind/session"):
        keys.session_of("blind/world/abc/result")
    assert keys.critique("abc", "alice") == "blind/session/abc/critique/alice"
    assert keys.critique_of("blind/session/abc/critique/alice") == ("abc", "alice")
    for bad in ("blind/session/abc/critique", "blind/session/abc/result/alice", "x/y"):
        with pytest.raises(ValueError, match="critique/<critic> key"):
            keys.critique_of(bad)


def test_oversized_deep_and_high_dimensional_payloads_are_refused_cheaply() -> None:
    big = msgpack.packb({"v": 1, "session": "s", "method": "x" * (CritiqueMsg.MAX_BYTES + 1)})
    with pytest.raises(MessageError, match="over its limit of 16384 bytes"):
        decode(CritiqueMsg, big)
    deep = b"\x81\xa1a" * 1000 + b"\xc0"
    with pytest.raises(MessageError, match="nests deeper than"):
        decode(CritiqueMsg, deep)
    shape = [1] * 100
    trajectory = {"dtype": "<f8", "shape": shape, "data": np.zeros(1).tobytes()}
    data = msgpack.unpackb(encode(candidate()))
    data["trajectory"] = trajectory
    with pytest.raises(MessageError, match="trajectory shape must be a list of 2 sizes"):
        decode(CandidateMsg, msgpack.packb(data, use_bin_type=True))


def test_a_candidate_digest_binds_its_session_iteration_and_arrays() -> None:
    base = candidate()
    same = decode(CandidateMsg, encode(base))
    assert same.digest == base.digest and len(base.digest) == 32
    moved = dataclasses.replace(base, trajectory=base.trajectory + 1e-9)
    later = dataclasses.replace(base, iteration=base.iteration + 1)
    other = dataclasses.replace(base, session="s-2")
    assert len({base.digest, moved.digest, later.digest, other.digest}) == 4
