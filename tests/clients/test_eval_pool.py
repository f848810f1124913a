"""The evaluation's engines: a Dask cluster's workers make the same records as local workers."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clients.eval_check import first_difference
from clients.eval_plan import RECORDS_FILE, EvalCfg
from clients.eval_pool import DaskEngine, LocalEngine
from clients.evaluation import run_evaluation
from clients.processes import spawned_workers

TINY = {"tasks": ("box",), "methods": ("trajopt", "pblind"), "variations": (0,), "runs": 1}
TINY |= {"budget": 3, "progress": False}


def _records(out: Path) -> dict[tuple, dict]:
    lines = (out / RECORDS_FILE).read_text().splitlines()
    records = [json.loads(line) for line in lines]
    return {(r["task"], r["method"], r["variation"], r["run"]): r for r in records}


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_local_dask_cluster_makes_the_records_of_the_local_pool(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = run_evaluation(EvalCfg(out=tmp_path / "local", workers=1, **TINY), LocalEngine(1))
    assert not local.errors
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        cfg = EvalCfg(out=tmp_path / "dask", **TINY)
        result = run_evaluation(cfg, DaskEngine(cluster.scheduler_address))
    assert not result.errors and result.ran == 2
    ours, theirs = _records(tmp_path / "local"), _records(tmp_path / "dask")
    assert ours.keys() == theirs.keys()
    for key, record in ours.items():
        assert first_difference(record, theirs[key]) == ("", None, None), key


def test_dask_needs_a_scheduler_and_only_dask_takes_one(capsys) -> None:
    from clients.cli import main

    assert main(["eval", "--engine", "dask", "--out", "unused"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    assert main(["eval", "--scheduler", "tcp://x:1", "--out", "unused"]) == 2
    assert "for --engine dask" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_local_workers_end_when_the_evaluation_is_killed(tmp_path: Path) -> None:
    """SIGKILL of `blind eval` (or a SIGTERM, which ends it as abruptly) leaves no worker
    running its jobs on: the kernel ends each one with its parent."""
    argv = [sys.executable, "-m", "clients.cli", "eval", "--tasks", "stove", "--methods"]
    argv += ["trajopt", "--variations", "0-3", "--runs", "1", "--workers", "2", "--no-progress"]
    child = subprocess.Popen([*argv, "--out", str(tmp_path / "eval")], stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60.0
        while len(workers := spawned_workers({child.pid})) < 2:
            assert time.monotonic() < deadline and child.poll() is None, "no workers started"
            time.sleep(0.1)
        child.kill()
        child.wait()
        deadline = time.monotonic() + 10.0
        alive = workers
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [w for w in workers if Path(f"/proc/{w}").exists() and not _zombie(w)]
        assert alive == [], "workers outlived the evaluation"
    finally:
        child.kill()
        child.wait()
        for worker in workers:  # a failure here must not leave them to load the machine
            with contextlib.suppress(ProcessLookupError):
                os.kill(worker, signal.SIGKILL)


def _zombie(pid: int) -> bool:
    """Whether pid has exited and waits to be reaped."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return False
