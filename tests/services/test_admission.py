"""Slots that cannot be held (issue 16): Ctrl-C of `blind solve` cancels its session within a
second and frees its slot; a session whose critic never shows frees its slot after the join
timeout; a request for a world that does not answer is refused; a refused `blind solve` is
served by a second planner; and a session's status is answered once, by its owner alone. Real
world, planner and `blind solve` processes on loopback; the critics are scripted."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from clients.processes import free_port
from services.messages import SolveReply, SolveRequest, StatusMsg
from services.zenoh_config import (
    ANY_LOOPBACK,
    Keys,
    RemoteError,
    ZenohCfg,
    alive,
    open_session,
    query,
)
from tests.services.scripted_critic import ScriptedCritic
from tests.system import wait

if TYPE_CHECKING:
    import zenoh

    from tests.system import Processes

WORLD = "box0"
#: seconds a critic may be absent on these planners
JOIN = 8.0


@dataclass
class Slots:
    procs: Processes
    session: zenoh.Session
    keys: Keys
    common: list[str]
    #: answers from its second candidate on; the first is held until released
    slow: ScriptedCritic
    #: accepts every candidate at once
    quick: ScriptedCritic

    def solve(self, planner: str, critic: str, world: str = WORLD) -> str:
        request = SolveRequest(world, critic, "trajopt")
        return query(self.session, self.keys.solve(planner), SolveReply, request, 20.0).session

    def refusal(self, planner: str, critic: str, world: str = WORLD) -> str:
        request = SolveRequest(world, critic, "trajopt")
        with pytest.raises(RemoteError) as err:
            query(self.session, self.keys.solve(planner), SolveReply, request, 20.0)
        return str(err.value)

    def status(self, sid: str) -> StatusMsg:
        return query(self.session, self.keys.session(sid, "status"), StatusMsg, timeout=5.0)

    def cancel(self, sid: str) -> StatusMsg:
        return query(self.session, self.keys.session(sid, "cancel"), StatusMsg, timeout=5.0)

    def ended(self, sid: str, timeout: float) -> StatusMsg:
        deadline = time.monotonic() + timeout
        while (status := self.status(sid)).result is None:
            assert time.monotonic() < deadline, f"session {sid} did not end within {timeout} s"
            time.sleep(0.2)
        return status


@pytest.fixture(scope="module")
def slots(module_processes: Processes) -> Iterator[Slots]:
    """A world and two planners: pa with one slot, pb with two."""
    procs = module_processes
    hub = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"blind-slots-{os.getpid()}"
    common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
    procs.start("world", ["world", "--id", WORLD, "--prefix", prefix, "--listen", hub])
    for name, slots_ in (("pa", 1), ("pb", 2)):
        procs.start(
            name,
            [
                *("planner", "--id", name, "--max-sessions", str(slots_), "--repeat", "0.3"),
                *("--join-timeout", str(JOIN), "--world-timeout", "2", *common),
            ],
        )
    for name in ("world", "pa", "pb"):
        procs.wait_for(name, "ready", 120.0)
    with open_session(ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)) as zs:
        keys = Keys(prefix)
        slow = ScriptedCritic(zs, keys, "slow", accept_at=1, held={1})
        quick = ScriptedCritic(zs, keys, "quick", accept_at=1, held=set())
        # alive() returns once any planner is seen; the other's token may come a moment later
        wait(
            lambda: alive(zs, keys, "planner", "*", 30.0) == ["pa", "pb"],
            30.0,
            "liveliness of both planners pa and pb",
        )
        try:
            yield Slots(procs, zs, keys, common, slow, quick)
        finally:
            slow.close()
            quick.close()


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_ctrl_c_of_solve_cancels_its_session_within_a_second_and_frees_the_slot(
    slots: Slots,
) -> None:
    slots.slow.held.add(1)
    argv = ["solve", "--world", WORLD, "--critic", "slow", "--method", "trajopt", "--planner"]
    child = slots.procs.start("solve-interrupted", [*argv, "pa", *slots.common])
    slots.procs.wait_for("solve-interrupted", "on planner pa", 60.0)
    sid = slots.procs.log("solve-interrupted").split("session ")[1].split()[0]
    assert "serving 1 of 1" in slots.refusal("pa", "quick"), "the session holds pa's one slot"
    sent = time.monotonic()
    child.send_signal(signal.SIGINT)
    code = child.wait(10.0)
    took = time.monotonic() - sent
    assert code == 130, slots.procs.log("solve-interrupted")
    assert took < 2.0, f"blind solve took {took:.2f} s to leave after Ctrl-C"
    assert f"session {sid} cancelled" in slots.procs.log("solve-interrupted")
    assert slots.status(sid).result.end == "cancelled"
    again = slots.solve("pa", "quick")  # the slot is free
    assert slots.ended(again, 120.0).result.accepted


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_session_whose_critic_never_shows_frees_its_slot_after_the_join_timeout(
    slots: Slots,
) -> None:
    started = time.monotonic()
    sid = slots.solve("pa", "ghost")
    assert "serving 1 of 1" in slots.refusal("pa", "quick")
    result = slots.ended(sid, JOIN + 60.0).result
    assert result.end == "critic absent" and f"ghost held no liveliness token for {JOIN:g} s" in (
        result.status
    )
    assert time.monotonic() - started >= JOIN
    slots.cancel(slots.solve("pa", "quick"))  # the slot is free


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_world_that_does_not_answer_is_refused_and_takes_no_slot(slots: Slots) -> None:
    assert "world unavailable: world 'nowhere' gave no problem within 2 s" in (
        slots.refusal("pa", "quick", world="nowhere")
    )
    slots.cancel(slots.solve("pa", "quick"))


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_refused_solve_is_served_by_a_second_planner_and_status_answers_once(
    slots: Slots,
) -> None:
    slots.slow.held.add(1)
    held = slots.solve("pa", "slow")  # pa is full until its critic answers
    argv = ["solve", "--world", WORLD, "--critic", "quick", "--method", "trajopt", "--json"]
    child = slots.procs.start("solve-failover", [*argv, *slots.common])
    assert child.wait(120.0) in (0, 1), slots.procs.log("solve-failover")
    out = slots.procs.log("solve-failover")
    assert "planner pa refused (" in out and "serving 1 of 1" in out, out
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["session"].startswith("pb-") and summary["end"] in ("accepted", "rejected")
    for sid in (held, summary["session"]):
        replies = list(slots.session.get(slots.keys.session(sid, "status"), timeout=5.0))
        assert [r.ok is not None for r in replies] == [True], f"status of {sid}: {replies}"
    assert list(slots.session.get(slots.keys.session("pa-0-nosuch", "status"), timeout=2.0)) == []
    slots.slow.release(1)
    assert slots.ended(held, 60.0).result.accepted


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_second_planner_with_the_same_id_leaves_the_first_ones_log_alone(slots: Slots) -> None:
    child = slots.procs.start("pa-again", ["planner", "--id", "pa", *slots.common])
    assert child.wait(60.0) == 2
    assert "is held by another planner (pid" in slots.procs.log("pa-again")


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_record_and_picture_are_written_before_an_execution_that_fails(
    slots: Slots, tmp_path: Path
) -> None:
    """Last of this module: it stops the world, which then cannot execute the trajectory."""
    slots.slow.held.add(1)
    argv = ["solve", "--world", WORLD, "--critic", "slow", "--method", "trajopt", "--json"]
    argv += ["--planner", "pb", "--execute", "--out", str(tmp_path)]
    child = slots.procs.start("solve-execute", [*argv, *slots.common])
    slots.procs.wait_for("solve-execute", "candidate 1:", 60.0)
    assert slots.procs.stop_one("world") == 0
    slots.slow.release(1)
    assert child.wait(120.0) == 2
    out = slots.procs.log("solve-execute")
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["accepted"] and "not executed: " in out and summary["execute_error"]
    assert json.loads(Path(summary["record"]).read_text())["result"]["accepted"]
    assert Path(summary["picture"]).stat().st_size > 10_000
