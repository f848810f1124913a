"""Real `blind` processes for the tests that run services: children on free loopback ports that
are always stopped, and a world with a planner under a private prefix."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from clients.processes import ProcessGroup, free_port
from services.messages import CandidateMsg, SolveReply, SolveRequest, StatusMsg
from services.wire import decode
from services.zenoh_config import ANY_LOOPBACK, Keys, ZenohCfg, alive, open_session, query

if TYPE_CHECKING:
    import zenoh

#: the world every system serves: the nominal Box
WORLD = "box0"


def wait(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll condition every 0.1 s until it holds; fail naming `what` after timeout seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(0.1)


class Processes(ProcessGroup):
    """Children of one test (or test module), each logging to its own file in a folder."""

    def wait_for(self, name: str, text: str, timeout: float) -> None:
        """Wait until `text` shows in the log of `name`; fail with the log otherwise."""
        deadline = time.monotonic() + timeout
        while text not in self.log(name):
            if self.children[name].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"{name} never wrote {text!r}; its log:\n{self.log(name)[-3000:]}")
            time.sleep(0.1)

    def stop_one(self, name: str) -> int | None:
        """SIGTERM one child and wait for it; its exit code."""
        return self.stop([name])[0]


def stopped(folder: Path) -> Iterator[Processes]:
    """Processes logging to folder, all stopped (and checked gone) when the generator closes."""
    procs = Processes(folder)
    try:
        yield procs
    finally:
        children = list(procs.children.values())
        procs.stop_all()
        assert all(c.poll() is not None for c in children)


class System:
    """A world and a planner serving under a private prefix, and a zenoh session to reach them."""

    def __init__(self, procs: Processes, hub: str, prefix: str, session: zenoh.Session) -> None:
        self.procs, self.session, self.keys, self.prefix = procs, session, Keys(prefix), prefix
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

    def start(self, request: SolveRequest, planner: str = "p1") -> str:
        """Start a session and record the iterations of its candidates as they are put."""
        sid = query(self.session, self.keys.solve(planner), SolveReply, request).session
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


def running_system(
    procs: Processes, running_with: Callable[[str], list[int]], planner_args: tuple[str, ...]
) -> Iterator[System]:
    """`blind world` (Box, nominal) and `blind planner p1` as processes, stopped at the end."""
    hub = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"blind-test-{os.getpid()}-{free_port()}"
    world = ["world", "--id", WORLD, "--task", "box", "--prefix", prefix, "--listen", hub]
    planner = ["planner", "--id", "p1", *planner_args, "--prefix", prefix]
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
