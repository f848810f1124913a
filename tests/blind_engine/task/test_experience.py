"""G_exp and the task model: the paper's edge rule, the DAG property, save/load, reuse."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np
import pytest

from blind_engine.task.experience import (
    Attempt,
    ExperienceCfg,
    ExperienceGraph,
    NoExperienceError,
    build_experience_graph,
    discretise,
)
from blind_engine.task.model import TaskModel
from tests.blind_engine.task_models import (
    make_graph,
    make_model,
    toy_ee,
    via_point_planner,
)


def test_discretise_interpolates_interior_times() -> None:
    trajectory = np.linspace(0.0, 1.0, 11)[:, None] * np.ones((1, 8))
    times, qs = discretise(trajectory, 4)
    np.testing.assert_allclose(times, [0.2, 0.4, 0.6, 0.8])
    np.testing.assert_allclose(qs[:, 0], times)


def test_edges_follow_the_strictly_later_rule_and_form_a_dag() -> None:
    graph = make_graph()
    start, goal = np.full(8, -0.5), np.full(8, 0.5)
    model = make_model(graph, start, goal)
    times = model.times
    assert np.all(times[model.dst] > times[model.src])  # strictly later: a DAG
    ids = np.concatenate([graph.trajectory_ids, [-1, -1]])
    n_traj = len(np.unique(graph.trajectory_ids))
    for u in range(model.n_nodes - 1):
        out = model.dst[model.src == u]
        for b in range(n_traj):
            later = np.flatnonzero((ids == b) & (times > times[u]))
            expect = later[np.argmin(times[later])] if len(later) else model.goal
            assert expect in out, (u, b)
        assert len(out) == len(set(out.tolist())) <= n_traj
    assert np.all(model.height[model.src] > model.height[model.dst])


def test_failed_plans_are_retried_and_all_failures_raise() -> None:
    calls = []

    def flaky(j: int, rng: np.random.Generator) -> Attempt:
        calls.append(j)
        attempt = via_point_planner(j, rng)
        return replace(attempt, shortfall=0.5) if len(calls) % 2 else attempt

    cfg = ExperienceCfg(waypoints=4)
    rng = np.random.default_rng(1)
    graph = build_experience_graph(flaky, toy_ee, 3, cfg, rng, 0.03)
    assert len(graph.trajectories) == 3 and len(graph.configs) == 12
    assert calls == list(range(6))
    np.testing.assert_array_equal(graph.shortfalls, np.zeros(3))

    def never(j: int, rng: np.random.Generator) -> Attempt:
        return replace(via_point_planner(j, rng), shortfall=0.5)

    with pytest.raises(NoExperienceError, match="no trajectory"):
        build_experience_graph(never, toy_ee, 3, cfg, rng, 0.03)


def test_near_misses_make_up_a_graph_short_of_met_trajectories_least_shortfall_first() -> None:
    shortfalls = {0: 0.02, 1: 0.0, 2: 0.01, 3: 0.2, 4: 0.005, 5: float("nan")}

    def planner(j: int, rng: np.random.Generator) -> Attempt:
        return replace(via_point_planner(j, rng), shortfall=shortfalls[j])

    cfg = ExperienceCfg(waypoints=4, attempts_per_trajectory=2)
    graph = build_experience_graph(planner, toy_ee, 3, cfg, np.random.default_rng(2), 0.03)
    # the met attempt first, then the two nearest misses (0.02 would be a fourth; 0.2 and NaN
    # are beyond the bound)
    np.testing.assert_array_equal(graph.shortfalls, [0.0, 0.005, 0.01])
    reference = np.random.default_rng(2)
    seeds = [reference.integers(2**63) for _ in range(6)]
    expected = [via_point_planner(j, np.random.default_rng(seeds[j])).trajectory for j in (1, 4, 2)]
    np.testing.assert_array_equal(graph.trajectories, np.stack(expected))
    loaded = ExperienceGraph.from_npz_bytes(graph.to_npz_bytes())
    np.testing.assert_array_equal(loaded.shortfalls, graph.shortfalls)

    graph = build_experience_graph(planner, toy_ee, 3, cfg, np.random.default_rng(2), 0.0)
    assert len(graph.trajectories) == 1


def test_an_archive_from_before_shortfalls_loads_as_all_met() -> None:
    import io

    graph = make_graph(seed=4)
    buf = io.BytesIO()
    fields = ("configs", "times", "trajectory_ids", "positions", "rotations", "trajectories")
    np.savez(buf, **{k: getattr(graph, k) for k in fields})
    loaded = ExperienceGraph.from_npz_bytes(buf.getvalue())
    np.testing.assert_array_equal(loaded.shortfalls, np.zeros(len(graph.trajectories)))
    np.testing.assert_array_equal(loaded.configs, graph.configs)


def test_trajectories_differ_and_first_solves_the_task_itself() -> None:
    graph = make_graph()
    assert len(graph.trajectories) == 5
    np.testing.assert_allclose(graph.trajectories[0][0], np.full(8, -0.5))
    spread = np.ptp(graph.configs[graph.times == graph.times[0]], axis=0)
    assert spread.max() > 0.1


def test_save_load_round_trip_and_reuse_for_a_new_problem() -> None:
    graph = make_graph(seed=3)
    loaded = ExperienceGraph.from_npz_bytes(graph.to_npz_bytes())
    for field in fields(ExperienceGraph):
        np.testing.assert_array_equal(getattr(loaded, field.name), getattr(graph, field.name))
    model = make_model(loaded, np.full(8, -0.4), np.full(8, 0.6))
    np.testing.assert_allclose(model.configs[model.goal], np.full(8, 0.6))
    assert model.n_nodes == len(graph.configs) + 2


def test_malformed_archive_is_rejected() -> None:
    import io

    buf = io.BytesIO()
    np.savez(buf, configs=np.zeros((2, 8)))
    with pytest.raises(ValueError, match="lacks"):
        ExperienceGraph.from_npz_bytes(buf.getvalue())


def test_cycle_is_rejected() -> None:
    with pytest.raises(ValueError, match="not a DAG"):
        TaskModel(
            positions=np.zeros((3, 3)),
            rotations=None,
            configs=None,
            times=None,
            src=np.array([0, 1, 0]),
            dst=np.array([1, 0, 2]),
            features=np.zeros((3, 1)),
            feature_names=("f",),
            edge_length=np.zeros(3),
            length_weight=0.0,
            start=0,
            goal=2,
        )
