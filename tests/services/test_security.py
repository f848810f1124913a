"""The attacks of issue 15 against a secure deployment: real router, world, planner and oracle
processes on loopback, each logged in as its own identity; the attackers are plain zenoh sessions
with other identities' credentials (or none), putting and getting what they should not."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from zenoh import CongestionControl

from clients.credentials import Deployment, write_deployment
from clients.processes import free_port
from services.access import Identity
from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    ExecuteReply,
    ExecuteRequest,
    ProblemMsg,
    ResultMsg,
    SolveReply,
    SolveRequest,
    StatusMsg,
    Truth,
)
from services.wire import decode, encode
from services.zenoh_config import Keys, RemoteError, ZenohCfg, open_session, query
from sim_scenes.scene import make_scene

if TYPE_CHECKING:
    import zenoh

    from tests.system import Processes

WORLD = "box0"
IDENTITIES = [
    Identity("world", WORLD),
    Identity("planner", "p1"),
    Identity("critic", "oracle"),
    Identity("critic", "alice"),
    Identity("critic", "bob"),
    Identity("solve", "cli"),
]


class Secure:
    """The deployment of the tests and zenoh sessions logged in as its identities."""

    def __init__(self, deployment: Deployment, procs: Processes, prefix: str) -> None:
        self.deployment, self.procs, self.keys = deployment, procs, Keys(prefix)
        self.prefix = prefix
        self._open: dict[str, tuple[object, zenoh.Session]] = {}

    def cfg(self, user: str) -> ZenohCfg:
        return ZenohCfg(
            config_file=str(self.deployment.clients[user]),
            mode=None,
            listen=(),
            connect=(),
            prefix=self.prefix,
        )

    def session(self, user: str) -> zenoh.Session:
        """A session logged in as user, opened once and closed with the fixture."""
        if user not in self._open:
            context = open_session(self.cfg(user))
            self._open[user] = (context, context.__enter__())
        return self._open[user][1]

    def close(self) -> None:
        for context, _ in self._open.values():
            context.__exit__(None, None, None)


def _variant(deployment: Deployment, user: str, folder: Path, change: object) -> ZenohCfg:
    """The configuration of user changed by change(dict), trying the router once only."""
    data = json.loads(deployment.clients[user].read_text())
    data["connect"]["timeout_ms"] = 0
    change(data)
    path = folder / f"{user}-variant.json5"
    path.write_text(json.dumps(data))
    return ZenohCfg(config_file=str(path), mode=None, listen=(), connect=())


@pytest.fixture(scope="module")
def secure(
    module_processes: Processes, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Secure]:
    procs = module_processes
    prefix = f"blind-sec-{os.getpid()}"
    folder = tmp_path_factory.mktemp("deployment")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    deployment = write_deployment(folder, IDENTITIES, endpoint, ["127.0.0.1"], prefix)
    config = {
        u: ["--prefix", prefix, "--zenoh-config", str(p)] for u, p in deployment.clients.items()
    }
    procs.start("router", ["router", "--prefix", prefix, "--zenoh-config", str(deployment.router)])
    procs.wait_for("router", "ready", 30.0)
    procs.start("world", ["world", "--id", WORLD, *config[f"world.{WORLD}"]])
    procs.start("planner", ["planner", "--id", "p1", "--repeat", "0.5", *config["planner.p1"]])
    procs.start("oracle", ["critic", "oracle", "--world", WORLD, *config["critic.oracle"]])
    for name in ("world", "planner", "oracle"):
        procs.wait_for(name, "ready", 120.0)
    system = Secure(deployment, procs, prefix)
    try:
        yield system
    finally:
        system.close()


def _start(secure: Secure, critic: str, method: str = "trajopt") -> str:
    request = SolveRequest(WORLD, critic, method, 3, 0, "")
    cli = secure.session("solve.cli")
    return query(cli, secure.keys.solve("p1"), SolveReply, request, timeout=20.0).session


def _candidate(secure: Secure, user: str, sid: str, timeout: float = 60.0) -> CandidateMsg:
    """The first candidate of session sid that user receives (the planner re-puts it)."""
    got: list[CandidateMsg] = []
    zs = secure.session(user)
    sub = zs.declare_subscriber(
        secure.keys.session(sid, "candidate"),
        lambda s: got.append(decode(CandidateMsg, s.payload.to_bytes())),
    )
    try:
        deadline = time.monotonic() + timeout
        while not got:
            assert time.monotonic() < deadline, f"{user} got no candidate of {sid}"
            time.sleep(0.1)
        return got[0]
    finally:
        sub.undeclare()


def _status(secure: Secure, sid: str) -> StatusMsg:
    return query(secure.session("solve.cli"), secure.keys.session(sid, "status"), StatusMsg)


def _wait_log(secure: Secure, name: str, text: str, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in secure.procs.log(name):
        assert time.monotonic() < deadline, secure.procs.log(name)[-3000:]
        time.sleep(0.1)


@pytest.mark.slow
def test_without_credentials_nobody_gets_in(secure: Secure, tmp_path: Path) -> None:
    deployment = secure.deployment

    def plain(data: dict) -> None:
        data.pop("transport")
        data["connect"]["endpoints"] = [
            e.replace("tls/", "tcp/") for e in data["connect"]["endpoints"]
        ]

    def no_password(data: dict) -> None:
        data["transport"].pop("auth")

    def wrong_password(data: dict) -> None:
        data["transport"]["auth"]["usrpwd"]["password"] = "guess"

    def no_certificate(data: dict) -> None:
        for name in ("enable_mtls", "connect_certificate", "connect_private_key"):
            data["transport"]["link"]["tls"].pop(name)

    for change in (plain, no_password, wrong_password, no_certificate):
        variant = _variant(deployment, "critic.alice", tmp_path, change)
        with pytest.raises(RemoteError, match="cannot join the system"), open_session(variant):
            pass


@pytest.mark.slow
def test_only_the_sessions_critic_is_taken_and_only_for_the_candidate_it_judged(
    secure: Secure,
) -> None:
    sid = _start(secure, "alice")
    seen = _candidate(secure, "critic.alice", sid)
    keys = secure.keys
    # bob on his own key: the router lets it through, the planner refuses it
    bob = CritiqueMsg(sid, "bob", 1, seen.digest, True, ())
    secure.session("critic.bob").put(keys.critique(sid, "bob"), encode(bob))
    _wait_log(secure, "planner", f"refused a critique of session {sid} from bob")
    # bob forging alice's key: the router drops it, the planner never hears of it
    forged = CritiqueMsg(sid, "alice", 1, seen.digest, True, ())
    secure.session("critic.bob").put(keys.critique(sid, "alice"), encode(forged))
    # alice judging another candidate than the one shown: refused
    stale = CritiqueMsg(sid, "alice", 1, "0" * 32, True, ())
    secure.session("critic.alice").put(keys.critique(sid, "alice"), encode(stale))
    _wait_log(secure, "planner", "is not that of candidate 1")
    time.sleep(1.0)
    assert _status(secure, sid).state == "running", "a forged accept was taken"
    labels = (False,) * len(seen.segment_steps)
    real = CritiqueMsg(sid, "alice", 1, seen.digest, False, labels)
    secure.session("critic.alice").put(keys.critique(sid, "alice"), encode(real))
    deadline = time.monotonic() + 30.0
    while (status := _status(secure, sid)).result is None:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert status.result.end == "rejected" and not status.result.accepted


@pytest.mark.slow
def test_only_a_planner_puts_candidates_and_results(secure: Secure) -> None:
    sid = _start(secure, "alice")  # nobody answers as alice here: the session keeps waiting
    got: list[tuple[str, bytes]] = []
    cli = secure.session("solve.cli")
    subs = [
        cli.declare_subscriber(
            secure.keys.session(sid, what),
            lambda s: got.append((str(s.key_expr), s.payload.to_bytes())),
        )
        for what in ("candidate", "result")
    ]
    try:
        real = _candidate(secure, "solve.cli", sid)
        result = ResultMsg(
            sid, WORLD, "p1", "trajopt", "accepted", "forged", True, True, 1, 1.0, 1,
            real.trajectory, 0.1,
        )  # fmt: skip
        other = CandidateMsg(
            sid, WORLD, "alice", "p1", "trajopt", 1, 3, real.joint_names,
            real.trajectory + 0.1, real.segment_steps, real.ee_positions,
        )  # fmt: skip
        alice = secure.session("critic.alice")
        alice.put(secure.keys.session(sid, "result"), encode(result))
        alice.put(secure.keys.session(sid, "candidate"), encode(other))
        time.sleep(1.5)
        assert not [k for k, _ in got if k.endswith("/result")], "a forged result arrived"
        digests = {decode(CandidateMsg, b).digest for k, b in got if k.endswith("/candidate")}
        assert digests == {real.digest}, "a forged candidate arrived"
    finally:
        for sub in subs:
            sub.undeclare()


@pytest.mark.slow
def test_nobody_else_can_be_the_world(secure: Secure) -> None:
    scene = make_scene("box", 0)
    fake = ProblemMsg(
        "box0", "box", 0, tuple(f"j{i}" for i in range(8)), np.zeros(2), np.zeros(8), np.ones(8),
        np.eye(4), np.eye(4), 7, True,
    )  # fmt: skip
    queryable = secure.session("critic.bob").declare_queryable(
        secure.keys.world(WORLD, "problem"), lambda q: q.reply(q.key_expr, encode(fake))
    )
    try:
        time.sleep(0.5)
        replies = list(
            secure.session("solve.cli").get(secure.keys.world(WORLD, "problem"), timeout=5.0)
        )
        answers = [decode(ProblemMsg, r.ok.payload.to_bytes()) for r in replies if r.ok]
        assert len(answers) == 1
        np.testing.assert_array_equal(answers[0].start_q, scene.start_q)
    finally:
        queryable.undeclare()


@pytest.mark.slow
def test_the_truth_is_for_critics_only(secure: Secure) -> None:
    key = secure.keys.world(WORLD, "truth")
    for user in ("solve.cli", "planner.p1"):
        with pytest.raises(RemoteError, match="no reply"):
            query(secure.session(user), key, Truth, timeout=3.0)
    assert query(secure.session("critic.alice"), key, Truth).world == WORLD


@pytest.mark.slow
def test_a_bad_execute_is_refused_and_a_good_one_beside_it_completes(secure: Secure) -> None:
    cli, key = secure.session("solve.cli"), secure.keys.world(WORLD, "execute")
    joints = query(cli, secure.keys.world(WORLD, "problem"), ProblemMsg).joint_names
    start = make_scene("box", 0).start_q
    jump = np.vstack([start, start + np.array([0, 1e6, 0, 0, 0, 0, 0, 0])])
    replies = list(cli.get(key, payload=encode(ExecuteRequest(joints, jump)), timeout=10.0))
    assert "a joint moves" in replies[0].err.payload.to_string()
    good = ExecuteRequest(joints, np.vstack([start, start]))
    assert query(cli, key, ExecuteReply, good, timeout=60.0).steps > 0
    with pytest.raises(RemoteError, match="no reply"):
        query(secure.session("critic.alice"), key, ExecuteReply, good, timeout=3.0)


@pytest.mark.slow
def test_oversized_messages_cost_the_planner_nothing(secure: Secure) -> None:
    """Critiques far over their size limit: the router drops those over its message bound,
    the planner refuses the rest by size before decoding, and a session beside them ends."""
    sid = _start(secure, "oracle", "trajopt")
    bob = secure.session("critic.bob")
    huge = b"\x80" * (20 * 1024 * 1024)
    big = b"\x80" * (1024 * 1024)
    bob.put(secure.keys.critique(sid, "bob"), huge)
    # blocking, so that zenoh's default of dropping under congestion cannot lose them all
    for _ in range(10):
        bob.put(secure.keys.critique(sid, "bob"), big, congestion_control=CongestionControl.BLOCK)
    _wait_log(secure, "planner", "over its limit of 16384 bytes")
    deadline = time.monotonic() + 60.0
    while (status := _status(secure, sid)).result is None:
        assert time.monotonic() < deadline, "the session beside the big messages did not end"
        time.sleep(0.2)
    assert status.result.end in ("accepted", "rejected")


@pytest.mark.slow
def test_only_a_solve_client_may_cancel_a_session(secure: Secure) -> None:
    sid = _start(secure, "alice")  # nobody answers as alice: the session waits
    key = secure.keys.session(sid, "cancel")
    with pytest.raises(RemoteError, match="no reply"):
        query(secure.session("critic.bob"), key, StatusMsg, timeout=3.0)
    assert _status(secure, sid).state == "running", "a critic cancelled a session"
    status = query(secure.session("solve.cli"), key, StatusMsg, timeout=10.0)
    assert status.state == "finished" and status.result.end == "cancelled"
