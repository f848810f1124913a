"""`blind bench blind`: a real G_exp and BLIND episode per variation, figures from its records."""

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
