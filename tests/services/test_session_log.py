"""The planner's durable session log: what is written is there after a crash, one planner holds
a log at a time, and finished sessions are forgotten after the retention period."""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path

import pytest

from services.session_log import LogBusyError, PlannerLog


def _write_and_die(folder: Path) -> None:
    """A planner that logs a session and dies without closing anything (as kill -9 would)."""
    log = PlannerLog(folder)
    log.start("p1-1-aa", b"request", b"problem", b"map" * 1000, 100.0)
    log.step("p1-1-aa", 1, "candidate", "d1", b"cand1")
    log.step("p1-1-aa", 1, "critique", "d1", b"crit1")
    log.step("p1-1-aa", 2, "candidate", "d2", b"cand2")
    os._exit(9)


def test_what_was_written_survives_a_crash_and_the_log_is_held_by_one_planner(
    tmp_path: Path,
) -> None:
    child = multiprocessing.get_context("spawn").Process(target=_write_and_die, args=(tmp_path,))
    child.start()
    child.join(60.0)
    assert child.exitcode == 9
    log = PlannerLog(tmp_path)
    try:
        with pytest.raises(LogBusyError, match="held by another planner"):
            PlannerLog(tmp_path)
        (session,) = log.sessions()
        assert (session.sid, session.request, session.problem) == (
            "p1-1-aa",
            b"request",
            b"problem",
        )
        assert session.observation == b"map" * 1000 and session.result is None
        assert session.candidates == {1: "d1", 2: "d2"} and session.critiques == {1: b"crit1"}
        assert log.next_number() == 1 and log.next_number() == 2
    finally:
        log.close()


def test_finished_sessions_are_compacted_after_the_retention_and_maps_are_shared(
    tmp_path: Path,
) -> None:
    log = PlannerLog(tmp_path)
    try:
        for n, (started, finished) in enumerate([(10.0, 20.0), (30.0, 40.0), (50.0, None)]):
            sid = f"p1-{n}-aa"
            log.start(sid, b"r", b"problem", b"the same map", started)
            log.step(sid, 1, "candidate", "d", b"c")
            if finished is not None:
                log.finish(sid, b"result", finished)
        assert log.compact(before=25.0) == 1
        left = {s.sid: s for s in log.sessions()}
        assert set(left) == {"p1-1-aa", "p1-2-aa"}
        assert left["p1-1-aa"].result == b"result" and left["p1-1-aa"].finished == 40.0
        assert left["p1-2-aa"].observation == b"the same map"
        assert log.compact(before=1e9) == 1, "an unfinished session is never compacted"
        assert [s.sid for s in log.sessions()] == ["p1-2-aa"]
    finally:
        log.close()
    reopened = PlannerLog(tmp_path)
    try:
        assert reopened.next_number() == 1 and [s.sid for s in reopened.sessions()] == ["p1-2-aa"]
    finally:
        reopened.close()
