"""The evaluation's engines: a Dask cluster's workers make the same records as local workers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from clients.eval_check import first_difference
from clients.eval_plan import RECORDS_FILE, EvalCfg
from clients.eval_pool import DaskEngine, LocalEngine
from clients.evaluation import run_evaluation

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
