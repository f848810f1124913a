"""World, planner and critics as real processes on loopback zenoh: sessions end right, bad input
is refused on every key a service reads, and a console critic may come late and restart."""

from __future__ import annotations

import itertools
import json
import math
import os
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

from clients.processes import free_port
from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    ExecuteReply,
    ExecuteRequest,
    ProblemMsg,
    SolveReply,
    SolveRequest,
    StatusMsg,
)
from services.wire import Message, decode, encode
from services.zenoh_config import ANY_LOOPBACK, Keys, ZenohCfg, alive, open_session, query

if TYPE_CHECKING:
    import zenoh
    from conftest import Processes

WORLD = "box0"


class System:
    """A world and a planner serving under a private prefix, and a zenoh session to reach them."""

    def __init__(self, procs: Processes, hub: str, prefix: str, session: zenoh.Session) -> None:
        self.procs, self.session, self.keys = procs, session, Keys(prefix)
        self.common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
        self.seen: dict[str, list[int]] = {}
        #: the last candidate of each session
        self.last: dict[str, CandidateMsg] = {}
        self.subscribers: list[zenoh.Subscriber] = []

    def errors(self, key: str, payload: bytes | None, timeout: float = 10.0) -> list[str]:
        """Replies of a get on key: the error texts, or "ok" for a normal reply."""
        return [
            "ok" if r.ok is not None else r.err.payload.to_string()
            for r in self.session.get(key, payload=payload, timeout=timeout)
        ]

    def start(self, request: SolveRequest) -> str:
        """Start a session and record the iterations of its candidates as they are put."""
        sid = query(self.session, self.keys.solve("p1"), SolveReply, request).session
        seen = self.seen.setdefault(sid, [])

        def on(sample: zenoh.Sample) -> None:
            self.last[sid] = decode(CandidateMsg, sample.payload.to_bytes())
            seen.append(self.last[sid].iteration)

        key = self.keys.session(sid, "candidate")
        self.subscribers.append(self.session.declare_subscriber(key, on))
        return sid

    def wait_candidates(self, sid: str, count: int, timeout: float) -> None:
        """Wait until count candidates (puts and re-puts) of sid were seen; fail if it ended."""
        deadline = time.monotonic() + timeout
        while len(self.seen[sid]) < count:
            assert time.monotonic() < deadline, f"only {self.seen[sid]} candidates of {sid}"
            status = query(self.session, self.keys.session(sid, "status"), StatusMsg)
            assert status.result is None, f"session {sid} ended: {status.result.status}"
            time.sleep(0.5)


@pytest.fixture(scope="module")
def system(
    module_processes: Processes, running_with: Callable[[str], list[int]]
) -> Iterator[System]:
    """`blind world` (Box, nominal) and `blind planner` as processes for the tests of this file."""
    procs = module_processes
    hub = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"blind-test-{os.getpid()}"
    world = ["world", "--id", WORLD, "--task", "box", "--prefix", prefix, "--listen", hub]
    planner = ["planner", "--id", "p1", "--repeat", "0.5", "--prefix", prefix]
    procs.start("world", world)
    procs.start("planner", [*planner, "--listen", ANY_LOOPBACK, "--connect", hub])
    procs.wait_for("world", "ready", 120.0)
    procs.wait_for("planner", "ready", 60.0)
    with open_session(ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)) as zs:
        system = System(procs, hub, prefix, zs)
        alive(zs, system.keys, "planner", "p1", 30.0)
        alive(zs, system.keys, "world", WORLD, 30.0)
        yield system
        for subscriber in system.subscribers:
            subscriber.undeclare()
    codes = procs.stop_all()
    assert codes["world"] == codes["planner"] == 0, f"services did not stop cleanly: {codes}"
    assert running_with(prefix) == [], "a process of the test system is still running"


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

    good = SolveRequest(WORLD, "oracle", "blind", 20, 0, "")
    solve = keys.solve("p1")
    assert "not msgpack" in system.errors(solve, b"\xc1junk")[0]
    assert "v must be 1" in system.errors(solve, tampered(good, v=7))[0]
    assert "world must match" in system.errors(solve, tampered(good, world="a/b"))[0]
    assert "method must be one of" in system.errors(solve, tampered(good, method="magic"))[0]
    assert "budget and seed must be >= 0" in system.errors(solve, tampered(good, budget=-1))[0]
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


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_console_critic_late_killed_and_restarted(
    system: System, waiting: str, tmp_path: Path
) -> None:
    zs, keys, sid = system.session, system.keys, waiting
    assert len(system.seen[sid]) >= 2, "the critic must come after the first candidate"

    argv = [
        sys.executable,
        "-m",
        "clients.cli",
        "critic",
        "console",
        "--id",
        "person",
        "--session",
        sid,
        "--out",
        str(tmp_path),
        *system.common,
    ]
    console = pexpect.spawn(argv[0], argv[1:], timeout=120, encoding="utf-8")
    try:
        console.expect("candidate 1 of at most 20")
        console.expect(r"picture: (\S+\.png)")
        assert Path(console.match.group(1)).stat().st_size > 10_000
        console.expect("critique> ")
        console.sendline("help")
        console.expect("Answers:")
        console.sendline("bad 99")
        console.expect("within 1-")
        console.sendline("show 1")
        console.expect("segment 1: steps 0-")
        console.sendline("bad 1")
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
