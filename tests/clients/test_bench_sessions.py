"""`blind bench sessions`: concurrent sessions through a router, one planner killed and started
again in the middle, none lost."""

from __future__ import annotations

import json

import pytest

from clients.cli import main


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_sessions_bench_loses_no_session_across_a_planner_restart(capsys) -> None:
    argv = ["bench", "sessions", "--sessions", "2", "--planners", "2", "--method", "pblind"]
    argv += ["--variation", "0"]
    assert main([*argv, "--restart-from", "2", "--json"]) == 0
    (row,) = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert row["restart"] and row["restarted_at_s"] is not None
    assert (row["completed"], row["lost"]) == (2, 0), row["lost_why"]
    assert row["by_planner"] == {"planner0": 1, "planner1": 1}, "one slot each: spilled over"
    assert row["critique_to_candidate_s"]["samples"] >= 1
    assert row["worker_rss_mb"]["workers"] >= 2 and row["worker_rss_mb"]["median"] > 50
