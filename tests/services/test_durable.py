"""Sessions that survive (issue 16): a planner killed with SIGKILL or stopped with SIGTERM in
the middle of a session, and a session worker killed with SIGKILL, are resumed from the
planner's log by replay, and the session ends with the same candidates, trajectory and effort as
an uninterrupted one with the same seed and critic. Real world and planner processes on
loopback; the critic is scripted in the test process (tests/services/scripted_critic.py)."""

from __future__ import annotations

import json
import os
import re
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pytest

from clients.processes import free_port
from services.messages import ResultMsg, SolveReply, SolveRequest, StatusMsg
from services.zenoh_config import ANY_LOOPBACK, Keys, ZenohCfg, alive, open_session, query
from tests.services.scripted_critic import ScriptedCritic
from tests.system import wait

if TYPE_CHECKING:
    import zenoh

    from tests.system import Processes

WORLD, CRITIC, PLANNER = "box0", "script", "pd"
#: PBLIND (a graph method: G_exp is built by the first session and shared) on the nominal Box;
#: the critic accepts the fourth candidate
REQUEST = SolveRequest(WORLD, CRITIC, "pblind", 20, 11, "", 0)
ACCEPT_AT = 4


@dataclass
class Durable:
    procs: Processes
    session: zenoh.Session
    keys: Keys
    common: list[str]
    critic: ScriptedCritic
    #: name of the running planner process (each restart is a new process and log)
    planner: str = "planner"

    def start_planner(self, name: str) -> None:
        argv = ["planner", "--id", PLANNER, "--repeat", "0.3", *self.common]
        self.procs.start(name, argv)
        self.procs.wait_for(name, "ready", 120.0)
        self.planner = name

    def solve(self) -> str:
        return query(self.session, self.keys.solve(PLANNER), SolveReply, REQUEST, 20.0).session

    def status(self, sid: str) -> StatusMsg:
        return query(self.session, self.keys.session(sid, "status"), StatusMsg, timeout=5.0)

    def result(self, sid: str, timeout: float = 180.0) -> ResultMsg:
        deadline = time.monotonic() + timeout
        while (status := self.status(sid)).result is None:
            assert time.monotonic() < deadline, f"session {sid} did not end: {status}"
            time.sleep(0.3)
        return status.result

    def wait_candidate(self, sid: str, iteration: int, timeout: float = 180.0) -> None:
        wait(lambda: iteration in self.critic.seen.get(sid, {}), timeout, f"candidate {iteration}")


@pytest.fixture(scope="module")
def durable(module_processes: Processes) -> Iterator[Durable]:
    procs = module_processes
    hub = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"blind-durable-{os.getpid()}"
    common = ["--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub]
    procs.start("world", ["world", "--id", WORLD, "--prefix", prefix, "--listen", hub])
    procs.wait_for("world", "ready", 120.0)
    with open_session(ZenohCfg(listen=(ANY_LOOPBACK,), connect=(hub,), prefix=prefix)) as zs:
        keys = Keys(prefix)
        critic = ScriptedCritic(zs, keys, CRITIC, ACCEPT_AT, held=set())
        system = Durable(procs, zs, keys, common, critic)
        system.start_planner("planner")
        alive(zs, keys, "planner", PLANNER, 30.0)
        try:
            yield system
        finally:
            critic.close()


@pytest.fixture(scope="module")
def reference(durable: Durable) -> tuple[ResultMsg, dict]:
    """The uninterrupted session: its result and candidates."""
    sid = durable.solve()
    result = durable.result(sid)
    assert result.accepted and result.teaching_effort == ACCEPT_AT, result.status
    return result, durable.critic.seen[sid]


def assert_same_session(durable: Durable, sid: str, reference: tuple[ResultMsg, dict]) -> None:
    """The session ended as the reference did, candidate for candidate."""
    result, candidates = durable.result(sid), durable.critic.seen[sid]
    expected, expected_candidates = reference
    assert (result.end, result.teaching_effort, result.iterations) == (
        expected.end,
        expected.teaching_effort,
        expected.iterations,
    )
    np.testing.assert_array_equal(result.trajectory, expected.trajectory)
    assert result.path_length == expected.path_length
    assert sorted(candidates) == sorted(expected_candidates)
    for i, msg in candidates.items():
        np.testing.assert_array_equal(msg.trajectory, expected_candidates[i].trajectory)


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_a_killed_then_stopped_planner_resumes_the_session_to_the_same_end(
    durable: Durable, reference: tuple[ResultMsg, dict]
) -> None:
    procs = durable.procs
    durable.critic.held |= {2, 3}
    argv = ["solve", "--world", WORLD, "--critic", CRITIC, "--method", REQUEST.method, "--seed"]
    argv += [str(REQUEST.seed), "--planner", PLANNER, "--json", *durable.common]
    client = procs.start("solve", argv)
    procs.wait_for("solve", f"on planner {PLANNER}", 60.0)
    sid = procs.log("solve").split("session ")[1].split()[0]
    durable.wait_candidate(sid, 2)
    procs.children[durable.planner].send_signal(signal.SIGKILL)
    procs.children[durable.planner].wait(10.0)
    waiting = f"waiting for planner {PLANNER} to answer for session {sid} (no reply)"
    procs.wait_for("solve", waiting, 30.0)  # the client notices at its next status query

    durable.start_planner("planner-after-kill")  # same id, no other flag: the default log
    log = procs.log(durable.planner)
    assert f"session {sid}: resuming at iteration 2 (1 critiques to replay)" in log
    status = durable.status(sid)
    assert (status.state, status.iteration) == ("running", 2)
    durable.critic.release(2)
    durable.wait_candidate(sid, 3)

    assert procs.stop_one(durable.planner) == 0, "SIGTERM: a clean stop"
    log = procs.log("planner-after-kill")
    assert f"session {sid} left in the log at iteration 3, to resume" in log
    assert "ended" not in log.split(f"session {sid}: resuming")[1], "SIGTERM ended the session"

    durable.start_planner("planner-after-stop")
    durable.critic.release(3)
    assert_same_session(durable, sid, reference)
    log = procs.log(durable.planner)
    assert f"session {sid}: resuming at iteration 3 (2 critiques to replay)" in log

    planned = [procs.log(n).count("planned the G_exp") for n in ("planner", "planner-after-kill")]
    assert planned == [1, 0], "G_exp is planned once, by the first session, then read from disk"
    assert client.wait(60.0) == 0, "blind solve rode out both restarts"
    out = procs.log("solve")
    assert f"planner {PLANNER} answers again: session {sid} is running" in out
    summary = json.loads(out.strip().splitlines()[-1])
    assert (summary["session"], summary["teaching_effort"]) == (sid, ACCEPT_AT)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_killed_session_worker_is_restarted_by_replay_to_the_same_end(
    durable: Durable, reference: tuple[ResultMsg, dict]
) -> None:
    durable.critic.held |= {2}
    sid = durable.solve()
    durable.wait_candidate(sid, 2)
    started = re.findall(
        rf"session {sid}: worker pid (\d+) started", durable.procs.log(durable.planner)
    )
    os.kill(int(started[-1]), signal.SIGKILL)
    wait(
        lambda: (
            f"session {sid}: session worker exited with code -9; restart 1 of 2 replays 1 "
            "critiques" in durable.procs.log(durable.planner)
        ),
        30.0,
        "worker restart",
    )
    durable.critic.release(2)
    assert_same_session(durable, sid, reference)
