"""`blind bench blind` and `blind bench posterior` on real G_exp and BLIND episodes."""

from __future__ import annotations

import json

import pytest

from clients.bench_blind import SPLIT
from clients.cli import main


@pytest.mark.slow
def test_bench_blind_prints_the_table_and_its_json_last(capsys) -> None:
    assert main(["bench", "blind", "--task", "box", "--variations", "1", "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("box v0: G_exp ") and "iterations" in lines[0]
    figures = json.loads(lines[-1])["box"]
    keys = ("iteration_median_cpu_s", "iteration_p90_cpu_s", "split", "graph_median_cpu_s")
    assert set(keys) | {"episodes_per_min"} <= set(figures)
    assert set(figures["split"]) == set(SPLIT)
    assert 0 < figures["iteration_median_cpu_s"] <= figures["iteration_p90_cpu_s"]
    assert figures["graph_median_cpu_s"] > 0 and figures["episodes_per_min"] > 0
    assert figures["iterations"] >= 1 and 1 <= figures["mean_teaching_effort"] <= 20
    assert any(line.startswith("box ") and "iter" not in line for line in lines[2:-1])


@pytest.mark.slow
def test_bench_posterior_replays_the_critiques_into_fresh_learners(capsys) -> None:
    """In Box v0-3 some first candidate is critiqued under both likelihoods (BLIND's first in
    v3); each replay's agreement is a share of the seeds (a multiple of 1/3)."""
    argv = ["bench", "posterior", "--task", "box", "--variations", "4", "--seeds", "3"]
    assert main([*argv, "--json"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["box"]
    assert set(figures) == {"blind", "blind_paper"}
    for name, r in figures.items():
        assert r["critiques"] >= 1 and r["seeds"] == 3, name
        assert 1 / 3 <= r["agreement"] <= 1 and 0 <= r["unanimous"] <= 1, name
        assert (
            abs(3 * r["agreement"] * r["critiques"] - round(3 * r["agreement"] * r["critiques"]))
            < 1e-9
        )


def test_bench_posterior_refuses_unknown_methods(capsys) -> None:
    with pytest.raises(ValueError, match="unknown method"):
        main(["bench", "posterior", "--methods", "blind,astar"])
