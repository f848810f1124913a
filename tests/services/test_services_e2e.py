"""World, planner and critics as real processes on loopback zenoh: sessions end right, bad input
is refused on every key a service reads, and a console critic may come late and restart."""

from __future__ import annotations

import itertools
import json
import math
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import msgpack
import numpy as np
import pexpect
import pytest

from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    ExecuteReply,
    ExecuteRequest,
    ProblemMsg,
    SolveRequest,
    StatusMsg,
)
from services.wire import Message, encode
from services.zenoh_config import query
from tests.system import WORLD, System, running_system

if TYPE_CHECKING:
    from tests.system import Processes


@pytest.fixture(scope="module")
def system(
    module_processes: Processes, running_with: Callable[[str], list[int]]
) -> Iterator[System]:
    """`blind world` (Box, nominal) and `blind planner` as processes for the tests of this file."""
    # the console of the tests below joins its session minutes after it started
    planner_args = ("--repeat", "0.5", "--join-timeout", "600")
    yield from running_system(module_processes, running_with, planner_args)


def tampered(message: Message, **fields: object) -> bytes:
    """The msgpack of message with some fields replaced."""
    data = msgpack.unpackb(encode(message))
    data.update(fields)
    return msgpack.packb(data, use_bin_type=True)


def contacts_along(trajectory: np.ndarray) -> list[list[str]]:
    """What the exact checker finds along each motion of the trajectory."""
    from sim_scenes.ground_truth import GroundTruth
    from sim_scenes.scene import make_scene

    truth = GroundTruth(make_scene("box", 0))
    return [[str(c) for c in truth.check_motion(a, b)] for a, b in itertools.pairwise(trajectory)]


def raw(values: np.ndarray) -> dict[str, object]:
    """An array on the wire, whatever its shape or values."""
    return {"dtype": values.dtype.str, "shape": list(values.shape), "data": values.tobytes()}


@pytest.fixture(scope="module")
def waiting(system: System) -> str:
    """A session whose critic ("person") is not there yet, so its first candidate is put again
    and again: the good session beside the bad messages, answered by the console test."""
    sid = system.start(SolveRequest(WORLD, "person", "blind", 20, 1, ""))
    system.wait_candidates(sid, 2, 180.0)
    return sid


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_bad_messages_on_every_key_are_refused_and_logged(system: System, waiting: str) -> None:
    procs, keys, zs, sid = system.procs, system.keys, system.session, waiting
    procs.start("oracle", ["critic", "oracle", "--id", "oracle", "--world", WORLD, *system.common])
    procs.wait_for("oracle", "ready", 60.0)

    good = SolveRequest(WORLD, "oracle", "blind", 20, 0, "", 0)
    solve = keys.solve("p1")
    assert "not msgpack" in system.errors(solve, b"\xc1junk")[0]
    assert "v must be 1" in system.errors(solve, tampered(good, v=7))[0]
    assert "world must match" in system.errors(solve, tampered(good, world="a/b"))[0]
    assert "method must be one of" in system.errors(solve, tampered(good, method="magic"))[0]
    assert (
        "budget, seed and graph_seed must be >= 0"
        in system.errors(solve, tampered(good, budget=-1))[0]
    )
    assert "seed must be an integer" in system.errors(solve, tampered(good, seed=math.nan))[0]
    # a session's status is answered by its owner alone: nobody answers for an unknown one
    assert system.errors(keys.session("nosuch", "status"), None, timeout=2.0) == []

    execute = keys.world(WORLD, "execute")
    joints = query(zs, keys.world(WORLD, "problem"), ProblemMsg).joint_names
    ok = ExecuteRequest(joints, np.zeros((3, 8)))
    nan = np.zeros((3, 8))
    nan[1, 1] = np.nan
    assert "not msgpack" in system.errors(execute, b"junk")[0]
    assert "along D" in system.errors(execute, tampered(ok, trajectory=raw(np.zeros((3, 7)))))[0]
    assert "finite" in system.errors(execute, tampered(ok, trajectory=raw(nan)))[0]
    reversed_joints = encode(ExecuteRequest(joints[::-1], np.zeros((3, 8))))
    assert "joint_names must be" in system.errors(execute, reversed_joints)[0]
    for what in ("observation", "problem", "truth"):
        assert system.errors(keys.world(WORLD, what), b"junk") == ["ok"]

    rng = np.random.default_rng(0)
    fake = CandidateMsg(
        "fake",
        WORLD,
        "oracle",
        "p1",
        "blind",
        1,
        20,
        joints,
        rng.normal(size=(5, 8)),
        [[0, 4]],
        rng.normal(size=(5, 3)),
    )
    candidate = keys.session("fake", "candidate")
    zs.put(candidate, b"junk")
    zs.put(candidate, tampered(fake, ee_positions=raw(np.full((5, 3), np.nan))))
    zs.put(candidate, tampered(fake, segment_steps=raw(np.array([[0, 3]]))))

    critique, digest = keys.critique(sid, "person"), system.last[sid].digest
    zs.put(critique, b"\x00\xffjunk")
    zs.put(critique, tampered(CritiqueMsg(sid, "person", 1, digest, True, ()), v=0))
    zs.put(critique, encode(CritiqueMsg(sid, "person", 1, digest, False, (False,) * 99)))
    zs.put(critique, encode(CritiqueMsg(sid, "person", 5, digest, True, ())))
    zs.put(critique, encode(CritiqueMsg("other", "person", 1, digest, True, ())))
    zs.put(critique, encode(CritiqueMsg(sid, "person", 1, "0" * 32, True, ())))
    zs.put(keys.critique(sid, "mallory"), encode(CritiqueMsg(sid, "mallory", 1, digest, True, ())))
    nosuch = encode(CritiqueMsg("nosuch", "x", 1, digest, True, ()))
    zs.put(keys.critique("nosuch", "x"), nosuch)
    deadline = time.monotonic() + 10.0
    while "unknown session nosuch" not in procs.log("planner"):
        assert time.monotonic() < deadline, procs.log("planner")[-2000:]
        time.sleep(0.1)
    planner_log, oracle_log = procs.log("planner"), procs.log("oracle")
    assert "bad critique" in planner_log and "not msgpack" in planner_log
    assert "v must be 1, got 0" in planner_log
    assert "99 labels for a candidate of" in planner_log
    assert "iteration 5 while awaiting 1: stale" in planner_log
    assert "critique of 'other' by 'person' put on the key of" in planner_log
    assert f"digest {'0' * 32} is not that of candidate 1" in planner_log
    assert f"refused a critique of session {sid} from mallory: its critic is person" in planner_log
    assert oracle_log.count("dropped a put on") >= 3, oracle_log[-2000:]
    assert "must be finite" in oracle_log and "contiguous from 0 to 4" in oracle_log

    status = query(zs, keys.session(sid, "status"), StatusMsg)
    assert status.state == "running" and status.iteration == 1, "the good session was disturbed"
    assert procs.stop_one("oracle") == 0


def console_argv(system: System, sid: str, *more: str) -> list[str]:
    """The command line of `blind critic console` for session sid of the test system."""
    return [
        sys.executable,
        "-m",
        "clients.cli",
        "critic",
        "console",
        "--id",
        "person",
        "--session",
        sid,
        *more,
        *system.common,
    ]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_console_critic_confirms_undoes_and_restarts(
    system: System, waiting: str, tmp_path: Path
) -> None:
    zs, keys, sid = system.session, system.keys, waiting
    assert len(system.seen[sid]) >= 2, "the critic must come after the first candidate"
    argv = console_argv(system, sid, "--out", str(tmp_path))
    console = pexpect.spawn(argv[0], argv[1:], timeout=120, encoding="utf-8")
    try:
        console.expect("candidate 1 of at most 20")
        console.expect(r"picture: (\S+\.png)")
        assert Path(console.match.group(1)).stat().st_size > 10_000
        console.expect("critique> ")
        console.sendline("help")
        console.expect("spaces or commas")
        console.sendline("bad 99")
        console.expect("within 1-")
        console.sendline("good 1 1")
        console.expect("segment 1 is named twice")
        console.sendline("bad 1 good 2")
        console.expect("one verdict word per answer")
        console.sendline("show 1")
        console.expect("segment 1: steps 0-")
        console.sendline("bad 1,2")
        console.expect(r"about to send for candidate 1: bad 1 2; good 3")
        console.expect("send it\\? yes / undo> ")
        console.sendline("maybe")
        console.expect("type yes to send it, or undo")
        console.sendline("undo")
        console.expect("not sent: answer again")
        console.expect("critique> ")
        console.sendline("bad 1")
        console.expect("about to send for candidate 1: bad 1; good 2")
        console.sendline("yes")
        console.expect("sent for candidate 1: bad 1; good 2")
        console.expect("candidate 2 of at most 20")
        console.expect("critique> ")
        console.kill(signal.SIGKILL)
    finally:
        console.close(force=True)

    console = pexpect.spawn(argv[0], argv[1:], timeout=120, encoding="utf-8")
    try:
        console.expect("candidate 2 of at most 20")
        console.expect("critique> ")
        console.sendline("accept")
        console.expect("about to send for candidate 2: accept")
        console.sendline("y")
        console.expect(f"session {sid} ended: accepted")
        console.expect(pexpect.EOF)
    finally:
        console.close(force=True)
    assert console.exitstatus == 0
    status = query(zs, keys.session(sid, "status"), StatusMsg)
    assert status.result is not None and status.result.accepted
    assert status.result.teaching_effort == 2
    joints = query(zs, keys.world(WORLD, "problem"), ProblemMsg).joint_names
    trajectory = ExecuteRequest(joints, status.result.trajectory)
    run = query(zs, keys.world(WORLD, "execute"), ExecuteReply, trajectory, 120.0)
    assert run.steps > 0
    if any(contacts_along(status.result.trajectory)):  # accepted unseen: the walls stop it
        assert run.contacts and all(" x " in c for c in run.contacts), run.contacts


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_console_shows_a_timeout_at_once_and_refuses_bad_sessions(
    system: System, tmp_path: Path
) -> None:
    procs = system.procs
    impatient = ["planner", "--id", "p2", "--critic-timeout", "6", "--repeat", "0.5"]
    procs.start("planner2", [*impatient, *system.common])
    procs.wait_for("planner2", "ready", 60.0)
    sid = system.start(SolveRequest(WORLD, "person", "trajopt", 20, 0, ""), planner="p2")
    argv = console_argv(system, sid, "--out", str(tmp_path))
    console = pexpect.spawn(argv[0], argv[1:], timeout=60, encoding="utf-8")
    try:
        console.expect("critique> ")
        started = time.monotonic()
        console.expect(f"session {sid} ended: critic timed out", timeout=30)
        assert time.monotonic() - started < 15, "the timeout was shown late"
        console.expect(pexpect.EOF)
    finally:
        console.close(force=True)
    assert console.exitstatus == 1
    assert procs.stop_one("planner2") == 0

    for sid, said in (
        ("no/such", "session id must match"),
        ("p1-99-abcdef", "gave up: no planner knows session p1-99-abcdef after 2 s"),
    ):
        argv = console_argv(system, sid, "--wait", "2")
        refused = pexpect.spawn(argv[0], argv[1:], timeout=30, encoding="utf-8")
        refused.expect(said)
        refused.expect(pexpect.EOF)
        refused.close()
        assert refused.exitstatus == 2


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_solve_command_prints_progress_and_json(system: System, tmp_path: Path) -> None:
    procs = system.procs
    procs.start("oracle2", ["critic", "oracle", "--id", "o2", "--world", WORLD, *system.common])
    procs.wait_for("oracle2", "ready", 60.0)
    solve = [
        "solve",
        "--world",
        WORLD,
        "--critic",
        "o2",
        "--method",
        "trajopt",
        "--json",
        "--out",
        str(tmp_path),
        "--planner",
        "p1",
        *system.common,
    ]
    procs.start("solve", solve).wait(180.0)
    lines = procs.log("solve").strip().splitlines()
    summary = json.loads(lines[-1])
    assert {"status", "accepted", "teaching_effort", "path_length", "session"} <= set(summary)
    assert f"session {summary['session']} on planner p1" in lines[0]
    assert any(line.startswith("candidate 1: 1 segments") for line in lines)
    assert any("critic o2:" in line for line in lines)
    record = json.loads(Path(summary["record"]).read_text())
    assert record["result"]["teaching_effort"] == summary["teaching_effort"] == 1
    assert Path(summary["picture"]).stat().st_size > 10_000
    assert procs.children["solve"].returncode == (0 if summary["success"] else 1)
    assert procs.stop_one("oracle2") == 0
