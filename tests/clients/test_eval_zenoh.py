"""`blind eval --via zenoh`: the evaluation through world, oracle and planner processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from clients.eval_check import first_difference
from clients.eval_plan import RECORDS_FILE, EvalCfg, plan_episodes
from clients.eval_zenoh import ZenohEvalCfg, run_zenoh_evaluation
from clients.evaluation import run_evaluation
from clients.processes import ServiceDiedError


def tiny(out: Path, task: str = "box") -> EvalCfg:
    """Box, BLIND and TRAJOPT, one variation, one run."""
    return EvalCfg(
        out=out, tasks=(task,), methods=("blind", "trajopt"), variations=(0,), runs=1, workers=1
    )


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_tiny_evaluation_via_zenoh_writes_the_report_and_resumes(
    tmp_path: Path, running_with: Callable[[str], list[int]]
) -> None:
    cfg = tiny(tmp_path / "eval")
    zcfg = ZenohEvalCfg(planners=2, session_timeout=120.0, startup_timeout=60.0)
    result = run_zenoh_evaluation(cfg, zcfg)
    assert result.errors == () and result.ran == 2
    assert running_with(f"blind-eval-{os.getpid()}") == [], "a service is still running"
    for name in ("summary.json", "table1.md", "table2.md", "episodes.csv", "effort_success.png"):
        assert (cfg.out / name).stat().st_size > 0, name
    records = [json.loads(line) for line in (cfg.out / RECORDS_FILE).read_text().splitlines()]
    planned = {e.key: e.seed for e in plan_episodes(cfg)}
    assert {(r["task"], r["method"], r["variation"], r["run"]): r["seed"] for r in records} == (
        planned
    )
    assert all(r["via"] == "zenoh" for r in records)
    assert {r["planner"] for r in records} == {"planner0", "planner1"}, "sessions not spread"
    blind = next(r for r in records if r["method"] == "blind")
    assert blind["success"], f"Box nominal not solved via zenoh: {blind['status']}"
    assert blind["iterations"][-1]["labels"] is None
    assert len(blind["iterations"]) == blind["teaching_effort"]
    trajopt = next(r for r in records if r["method"] == "trajopt")
    if not trajopt["success"]:  # as in-process: nothing approved, nothing measured
        assert trajopt["trajectory"] is trajopt["path_length"] is trajopt["teaching_effort"] is None
    summary = json.loads((cfg.out / "summary.json").read_text())
    assert summary["box"]["blind"]["success_rate"] == 1.0

    again = run_zenoh_evaluation(cfg, zcfg)
    assert again.ran == 0 and again.summary == result.summary


@pytest.mark.timeout(120)
def test_a_world_that_cannot_start_stops_the_evaluation_and_its_services(
    tmp_path: Path, running_with: Callable[[str], list[int]]
) -> None:
    cfg = tiny(tmp_path / "eval", task="no-such-task")
    with pytest.raises(ServiceDiedError, match="no-such-task"):
        run_zenoh_evaluation(cfg, ZenohEvalCfg(planners=1, startup_timeout=60.0))
    assert running_with(f"blind-eval-{os.getpid()}") == [], "a service is still running"


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_ctrl_c_stops_every_service(
    tmp_path: Path, running_with: Callable[[str], list[int]]
) -> None:
    """Ctrl-C while the first episode runs: every service stops and no record is written.
    The child gets SIGINT's default action, as a terminal's foreground job does: a test run
    started in the background (`make test &`) inherits SIGINT ignored, and so would the child,
    which would then rightly finish its evaluation."""
    out = tmp_path / "eval"
    argv = [sys.executable, "-m", "clients.cli", "eval", "--via", "zenoh", "--tasks", "box"]
    argv += ["--methods", "blind", "--variations", "1", "--runs", "1", "--out", str(out)]
    child = subprocess.Popen(
        argv,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 90.0
        log = out / "logs" / "box-v0.log"
        while not (log.exists() and "ready" in log.read_text()):
            assert time.monotonic() < deadline and child.poll() is None, "the world never came up"
            time.sleep(0.2)
        child.send_signal(signal.SIGINT)
        assert child.wait(60.0) != 0
    finally:
        child.kill()
        child.wait()
    assert running_with(f"blind-eval-{child.pid}") == [], "a service is still running"
    assert not (out / RECORDS_FILE).exists() or (out / RECORDS_FILE).read_text() == ""


def test_records_of_an_in_process_evaluation_are_not_resumed(tmp_path: Path) -> None:
    cfg = tiny(tmp_path / "eval")
    episode = plan_episodes(cfg)[0]
    record = {"task": episode.task, "method": episode.method, "variation": episode.variation}
    record |= {"run": episode.run, "seed": episode.seed, "features": cfg.features}
    cfg.out.mkdir()
    record |= {"budget": cfg.budget, "graphs": cfg.graphs}
    (cfg.out / RECORDS_FILE).write_text(json.dumps(record) + "\n")
    with pytest.raises(ValueError, match="in-process records"):
        run_zenoh_evaluation(cfg, ZenohEvalCfg())
    assert not (cfg.out / "logs").exists(), "services started for a refused evaluation"


def test_bad_service_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="planners >= 1"):
        ZenohEvalCfg(planners=0)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_graph_methods_via_zenoh_reproduce_the_in_process_records(tmp_path: Path) -> None:
    """Every graph method on the nominal Box (budget 3 keeps it short), in-process and through
    the services: the sessions name their run's graph seed, so each record agrees with the
    in-process one in every field it holds."""
    settings = dict(
        tasks=("box",),
        methods=("blind", "graph_cartesian", "pblind", "rblind"),
        variations=(0,),
        runs=1,
        workers=1,
        budget=3,
        progress=False,
    )
    local = run_evaluation(EvalCfg(out=tmp_path / "local", **settings))
    zcfg = ZenohEvalCfg(planners=1, session_timeout=300.0, startup_timeout=120.0)
    remote = run_zenoh_evaluation(EvalCfg(out=tmp_path / "zenoh", **settings), zcfg)
    assert local.errors == remote.errors == ()
    assert len(remote.records) == len(local.records) == 4
    for ours, theirs in zip(remote.records, local.records, strict=True):
        assert ours["method"] == theirs["method"]
        assert first_difference(ours, theirs) == ("", None, None), ours["method"]
        assert ours["iterations"], "nothing compared"
