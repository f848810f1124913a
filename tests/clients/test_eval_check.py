"""Tests of `blind eval --check`: recorded episodes replay exactly, and a changed one is named."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from clients.cli import main as cli_main
from clients.eval_check import first_difference
from clients.eval_plan import EvalCfg
from clients.evaluation import run_evaluation


def _record(**changes: object) -> dict:
    base = {
        "success": True,
        "status": "accepted at query 2",
        "teaching_effort": 2,
        "path_length": 3.25,
        "iterations": [{"path": [5, 0, 6], "labels": [True, False], "weights": [0.1, -0.2]}],
        "trajectory": [[0.0, 1.0], [0.5, 1.5]],
    }
    return base | changes


def test_equal_records_have_no_difference() -> None:
    assert first_difference(_record(), _record()) == ("", None, None)


def test_the_first_differing_field_is_named_with_both_values() -> None:
    changed = _record(iterations=[{"path": [5, 0, 6], "labels": [True, True], "weights": [0.1]}])
    assert first_difference(_record(), changed) == (
        "iterations[0].labels",
        [True, False],
        [True, True],
    )
    moved = _record(trajectory=[[0.0, 1.0], [0.5, 1.5000001]])
    assert first_difference(_record(), moved) == ("trajectory[1][1]", 1.5, 1.5000001)


def test_discrete_outcomes_are_named_before_float_noise() -> None:
    changed = _record(teaching_effort=3, path_length=3.5)
    assert first_difference(_record(), changed)[0] == "teaching_effort"


def test_a_tolerance_admits_float_noise_but_never_a_changed_label() -> None:
    noisy = _record(path_length=3.25 + 1e-12, trajectory=[[0.0, 1.0], [0.5, 1.5 + 1e-13]])
    assert first_difference(_record(), noisy)[0] == "path_length"
    assert first_difference(_record(), noisy, tolerance=1e-9) == ("", None, None)
    relabelled = _record(iterations=[{"path": [5, 0, 6], "labels": [False, False]}])
    assert first_difference(_record(), relabelled, tolerance=1.0)[0] == "iterations[0].labels"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A tiny real evaluation (TRAJOPT and PBLIND on Box v0, budget 3) compressed like the
    committed records."""
    out = tmp_path_factory.mktemp("recorded")
    cfg = EvalCfg(
        out=out,
        tasks=("box",),
        methods=("trajopt", "pblind"),
        variations=(0,),
        runs=1,
        budget=3,
        workers=1,
        progress=False,
    )
    assert not run_evaluation(cfg).errors
    packed = out / "episodes.jsonl.gz"
    packed.write_bytes(gzip.compress((out / "episodes.jsonl").read_bytes()))
    return packed


def _check(path: Path, *extra: str) -> int:
    return cli_main(["eval", "--check", str(path), "--workers", "1", "--no-progress", *extra])


@pytest.mark.slow
def test_recorded_episodes_replay_bit_identically(recorded, capsys) -> None:
    assert _check(recorded) == 0
    assert "2 of 2 episodes" in capsys.readouterr().out


@pytest.mark.slow
def test_a_changed_record_fails_the_check_and_names_the_field(recorded, tmp_path, capsys) -> None:
    records = [json.loads(line) for line in gzip.decompress(recorded.read_bytes()).splitlines()]
    trajopt = next(r for r in records if r["method"] == "trajopt")
    trajopt["iterations"][0]["planner_status"] = "penalty limit, constraints violated"
    path = tmp_path / "episodes.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    assert _check(path, "--methods", "trajopt") == 1
    out = capsys.readouterr().out
    assert "box trajopt v0 run 0: iterations[0].planner_status recorded" in out
    assert "0 of 1 episodes" in out


def test_a_selection_matching_nothing_or_a_missing_file_is_refused(tmp_path, capsys) -> None:
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps({"task": "box", "method": "blind", "variation": 0, "run": 0}) + "\n")
    assert _check(path, "--tasks", "stove") == 2
    assert "no episode" in capsys.readouterr().err
    assert _check(tmp_path / "absent.jsonl") == 2
    assert "no records file" in capsys.readouterr().err


GOLDEN = Path(__file__).parents[2] / "docs" / "results" / "golden" / "episodes.jsonl.gz"


@pytest.mark.slow
def test_a_slice_of_the_golden_records_replays(capsys) -> None:
    """Box v0 with BLIND, PBLIND, Graph + Cartesian and TRAJOPT, as committed: every discrete
    outcome exactly; floats to 1e-6, since other machines' BLAS kernels differ in the last bits
    (docs/results/golden/README.md)."""
    methods = "blind,pblind,graph_cartesian,trajopt"
    picked = ("--tasks", "box", "--methods", methods, "--variations", "0-0", "--runs", "1")
    assert _check(GOLDEN, *picked, "--tolerance", "1e-6") == 0, capsys.readouterr().out
    assert "4 of 4 episodes" in capsys.readouterr().out
