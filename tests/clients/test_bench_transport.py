"""`blind bench transport`: the critic round trip through a plain and a secure router."""

from __future__ import annotations

import json

import pytest

from clients.cli import main


@pytest.mark.slow
def test_transport_bench_measures_plain_and_secure_round_trips(capsys) -> None:
    assert main(["bench", "transport", "--trips", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for mode in ("plain", "secure"):
        assert 0 < report[mode]["median_ms"] <= report[mode]["p90_ms"] < 1000
