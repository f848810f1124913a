"""Tests of the scripted evaluation: argument parsing, seeding, summary and a tiny real run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from clients.cli import main as cli_main
from clients.cli_args import parse_names
from clients.eval_cmd import parse_variations
from clients.eval_plan import (
    EvalCfg,
    episode_seed,
    graph_key,
    load_records,
    plan_episodes,
    world_seed,
)
from clients.eval_report import summarise
from clients.eval_worlds import experience_path, no_experience_path
from clients.evaluation import EvalResult, run_evaluation


def test_variations_count_means_zero_to_n_minus_one() -> None:
    assert parse_variations("3") == (0, 1, 2)


def test_variations_ranges_and_lists() -> None:
    assert parse_variations("100-103") == (100, 101, 102, 103)
    assert parse_variations("0,3,5-7") == (0, 3, 5, 6, 7)
    assert parse_variations("7-7") == (7,)


@pytest.mark.parametrize("text", ["0", "", "a", "5-3", "1,,2", "-2", "1-2-3", "3,1-4", "2.5"])
def test_bad_variations_are_rejected_with_the_text(text: str) -> None:
    with pytest.raises(ValueError, match="variations"):
        parse_variations(text)


def test_names_all_and_unknown() -> None:
    allowed = ("blind", "trajopt")
    assert parse_names("all", allowed, "method") == allowed
    assert parse_names("trajopt", allowed, "method") == ("trajopt",)
    with pytest.raises(ValueError, match="nope"):
        parse_names("blind,nope", allowed, "method")


def test_seeds_depend_on_every_part_of_the_episode_only(tmp_path) -> None:
    base = episode_seed(0, "box", "blind", 3, 1)
    assert base == episode_seed(0, "box", "blind", 3, 1)
    others = {
        episode_seed(1, "box", "blind", 3, 1),
        episode_seed(0, "stove", "blind", 3, 1),
        episode_seed(0, "box", "rblind", 3, 1),
        episode_seed(0, "box", "blind", 4, 1),
        episode_seed(0, "box", "blind", 3, 0),
    }
    assert base not in others and len(others) == 5
    small = plan_episodes(EvalCfg(out=tmp_path, methods=("blind",), variations=(3,), runs=2))
    large = plan_episodes(EvalCfg(out=tmp_path, variations=(0, 3), runs=5))
    by_key = {e.key: e.seed for e in large}
    assert all(by_key[e.key] == e.seed for e in small)


def _record(method: str, success: bool, effort: int | None, length: float, run: int) -> dict:
    return {
        "task": "box",
        "method": method,
        "variation": 0,
        "run": run,
        "success": success,
        "teaching_effort": effort,
        "path_length": length,
        "budget": 20,
        "features": "rbf",
    }


def test_failures_count_at_the_budget_and_lengths_only_of_approved() -> None:
    records = [
        _record("blind", True, 2, 10.0, 0),
        _record("blind", False, 20, 99.0, 1),
        _record("trajopt", True, 1, 5.0, 0),
        _record("trajopt", False, 1, 7.0, 1),
    ]
    summary = summarise(records)
    assert summary["box"]["blind"] == {
        "episodes": 2,
        "teaching_effort": 11.0,
        "success_rate": 0.5,
        "path_length": 10.0,
        "targets_met": None,
    }
    assert summary["box"]["trajopt"]["teaching_effort"] is None
    assert summary["box"]["trajopt"]["path_length"] == 5.0


def test_resume_rejects_records_of_another_seed(tmp_path) -> None:
    cfg = EvalCfg(out=tmp_path, tasks=("box",), methods=("blind",), variations=(0,), runs=1)
    (episode,) = plan_episodes(cfg)
    rec = {"task": "box", "method": "blind", "variation": 0, "run": 0, "seed": episode.seed + 1}
    rec |= {"features": cfg.features, "budget": cfg.budget}
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec) + "\n")
    with pytest.raises(ValueError, match="another --out"):
        load_records(path, [episode], cfg)


def test_each_run_plans_its_own_graph_unless_the_graphs_are_shared(tmp_path) -> None:
    """Per-run protocol: the methods of a run share its G_exp, runs do not; shared: one per world.
    Records of the shared protocol (and older ones, which name none) are not resumed by it."""
    per_run = EvalCfg(out=tmp_path, tasks=("box",), methods=("blind", "pblind"), variations=(3,))
    keys = {graph_key(per_run, e) for e in plan_episodes(per_run)}
    assert keys == {("box", 3, run) for run in range(per_run.runs)}
    assert len({world_seed(0, "box", 3, run) for run in range(5)} | {world_seed(0, "box", 3)}) == 6
    shared = EvalCfg(out=tmp_path, tasks=("box",), variations=(3,), graphs="shared")
    assert {graph_key(shared, e) for e in plan_episodes(shared)} == {("box", 3, None)}
    assert experience_path(shared, ("box", 3, None)).name == "box_v3_s0.npz"
    assert experience_path(per_run, ("box", 3, 1)).name == "box_v3_r1_s0.npz"
    (episode, *_) = plan_episodes(per_run)
    rec = {"task": "box", "method": "blind", "variation": 3, "run": 0, "seed": episode.seed}
    rec |= {"features": per_run.features, "budget": per_run.budget}
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec) + "\n")
    assert list(load_records(path, [episode], shared)) == [episode.key]
    with pytest.raises(ValueError, match="'graphs': 'shared'"):
        load_records(path, [episode], per_run)


def test_resume_drops_a_line_cut_short(tmp_path) -> None:
    cfg = EvalCfg(out=tmp_path, tasks=("box",), methods=("blind",), variations=(0,), runs=2)
    first, second = plan_episodes(cfg)
    rec = {"task": "box", "method": "blind", "variation": 0, "run": 0, "seed": first.seed}
    rec |= {"features": cfg.features, "budget": cfg.budget, "graphs": cfg.graphs}
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(rec) + "\n" + json.dumps(rec)[:20])
    assert list(load_records(path, [first, second], cfg)) == [first.key]
    assert path.read_text() == json.dumps(rec) + "\n"


def test_cli_rejects_bad_arguments_with_a_message(capsys) -> None:
    assert cli_main(["eval", "--variations", "5-3"]) == 2
    assert "5-3" in capsys.readouterr().err
    assert cli_main(["eval", "--methods", "blind,astar"]) == 2
    assert "astar" in capsys.readouterr().err


#: the tiny real evaluation: one world, BLIND (graph, BIRL, Guided TrajOpt) and TRAJOPT, budget 2
TINY = {"tasks": ("box",), "methods": ("blind", "trajopt"), "variations": (0,), "runs": 1}
TINY |= {"budget": 2, "progress": False}
ARTEFACTS = ("summary.json", "table1.md", "table2.md", "diagnostics.md", "episodes.csv")
ARTEFACTS += ("summary.csv",)
ARTEFACTS += ("effort_success.png", "reward_box.png", "episodes.jsonl", "experience.jsonl")
ARTEFACTS += ("experience/box_v0_r0_s0.npz",)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, EvalResult]:
    out = tmp_path_factory.mktemp("tiny")
    return out, run_evaluation(EvalCfg(out=out, workers=1, **TINY))


@pytest.mark.slow
def test_tiny_evaluation_writes_every_artefact(tiny) -> None:
    out, result = tiny
    assert not result.errors and result.ran == 2
    assert all((out / name).stat().st_size > 0 for name in ARTEFACTS)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert sorted(r["method"] for r in records) == ["blind", "trajopt"]
    for rec in records:
        assert 1 <= len(rec["iterations"]) <= 2
        assert rec["iterations"][0]["total"] > 0 and rec["wall_time"] > 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["box"]["blind"]) == {
        "episodes",
        "teaching_effort",
        "success_rate",
        "path_length",
        "targets_met",
    }
    assert "| Graph (BLIND) |" in (out / "table1.md").read_text()
    assert "| TRAJOPT | n/a |" in (out / "table2.md").read_text()
    (graph,) = [json.loads(line) for line in (out / "experience.jsonl").read_text().splitlines()]
    # the nominal Box: TrajOpt on the observed map passes through the unsensed lid in some
    # trajectories of G_exp and not in others
    assert 0 < graph["safe_trajectories"] < graph["trajectories"], graph
    assert graph["met_trajectories"] == graph["trajectories"], graph  # none needed filling
    assert graph["build_cpu_time"] > 0 and graph["build_time"] > 0, graph


def test_a_world_without_experience_runs_the_graph_methods_on_the_grid(tmp_path) -> None:
    """Where no TrajOpt solve yields a G_exp (noted by an earlier run), BLIND's episode runs on
    the workspace grid and its record says why; TRAJOPT still runs there."""
    cfg = EvalCfg(out=tmp_path, workers=1, **TINY)
    marker = no_experience_path(cfg, ("box", 0, 0))
    marker.parent.mkdir(parents=True)
    reason = "no trajectory of G_exp was found in 21 attempts"
    marker.write_text(reason)
    result = run_evaluation(cfg)
    assert not result.errors and result.ran == 2 and result.skipped == 0
    blind = next(r for r in result.records if r["method"] == "blind")
    assert blind["fallback"] == reason and blind["iterations"]
    assert blind["status"].endswith(f", on the workspace grid ({reason})"), blind["status"]
    assert len(blind["iterations"][0]["path"]) > 2 and "reward_graph" not in blind
    trajopt = next(r for r in result.records if r["method"] == "trajopt")
    assert trajopt["fallback"] is None
    notes = (tmp_path / "table1.md").read_text()
    assert "Graph methods' episodes on the workspace grid, in worlds where no G_exp" in notes
    assert "could be planned: box 1." in notes
    assert not (tmp_path / "experience" / "box_v0_r0_s0.npz").exists()


@pytest.mark.slow
def test_workers_and_resume_reproduce_the_summary(tiny, tmp_path) -> None:
    out, _ = tiny
    pooled = run_evaluation(EvalCfg(out=tmp_path, workers=2, **TINY))
    assert not pooled.errors and pooled.ran == 2
    for name in ("summary.json", "table1.md", "table2.md"):
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes()
    path = tmp_path / "episodes.jsonl"
    first = path.read_text().splitlines()[0]
    path.write_text(first + "\n" + first[:30])
    resumed = run_evaluation(EvalCfg(out=tmp_path, workers=2, **TINY))
    assert resumed.ran == 1 and len(path.read_text().splitlines()) == 2
    assert (tmp_path / "summary.json").read_bytes() == (out / "summary.json").read_bytes()
    assert run_evaluation(EvalCfg(out=tmp_path, workers=1, **TINY)).ran == 0
