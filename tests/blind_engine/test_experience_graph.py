"""G_exp and the task model: the paper's edge rule, the DAG property, save/load, reuse."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.experience_graph import (
    ExperienceCfg,
    ExperienceGraph,
    NoExperienceError,
    TaskModel,
    build_experience_graph,
    discretise,
    task_model,
)
from blind_engine.features import make_features
from blind_engine.occupancy import OccupancyGrid

START, GOAL = np.full(8, -0.5), np.full(8, 0.5)


def via_point_planner(j: int, rng: np.random.Generator) -> np.ndarray:
    """A real, simple planner: straight lines in joint space through a random via point, from a
    start and to a goal perturbed for j >= 1."""
    start = START + (rng.normal(0.0, 0.05, 8) if j else 0.0)
    goal = GOAL + (rng.normal(0.0, 0.05, 8) if j else 0.0)
    via = 0.5 * (start + goal) + rng.normal(0.0, 0.3, size=start.shape)
    s = np.linspace(0.0, 1.0, 21)[:, None]
    first, second = start + 2 * s[:11] * (via - start), via + (2 * s[11:] - 1) * (goal - via)
    return np.vstack([first, second])


def toy_ee(qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End effector of a toy arm: position from the first three joints, identity rotation."""
    qs = np.atleast_2d(qs)
    return 0.5 * qs[:, :3] + np.array([0.8, 0.0, 0.8]), np.repeat(np.eye(3)[None], len(qs), 0)


def make_graph(seed: int = 0, cfg: ExperienceCfg | None = None) -> ExperienceGraph:
    cfg = cfg or ExperienceCfg(n_trajectories=5, waypoints=6)
    return build_experience_graph(via_point_planner, toy_ee, cfg, np.random.default_rng(seed))


def free_grid() -> OccupancyGrid:
    return OccupancyGrid(np.zeros(3), 0.1, np.zeros((20, 20, 20), dtype=np.uint8))


def make_model(graph: ExperienceGraph, start: np.ndarray, goal: np.ndarray) -> TaskModel:
    pose = np.eye(4)
    start_pose, goal_pose = pose.copy(), pose.copy()
    start_pose[:3, 3], goal_pose[:3, 3] = toy_ee(start)[0][0], toy_ee(goal)[0][0]
    return task_model(
        graph,
        start,
        goal,
        start_pose,
        goal_pose,
        lambda p: make_features("rbf", "box", free_grid(), p),
        length_weight=0.05,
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

    def flaky(j: int, rng: np.random.Generator) -> np.ndarray | None:
        calls.append(j)
        return None if len(calls) % 2 else via_point_planner(j, rng)

    cfg = ExperienceCfg(n_trajectories=3, waypoints=4)
    rng = np.random.default_rng(1)
    graph = build_experience_graph(flaky, toy_ee, cfg, rng)
    assert len(graph.trajectories) == 3 and len(graph.configs) == 12
    assert calls == list(range(6))

    def never(j: int, rng: np.random.Generator) -> None:
        return None

    with pytest.raises(NoExperienceError, match="no trajectory"):
        build_experience_graph(never, toy_ee, cfg, rng)


def test_trajectories_differ_and_first_solves_the_task_itself() -> None:
    graph = make_graph()
    assert len(graph.trajectories) == 5
    np.testing.assert_allclose(graph.trajectories[0][0], np.full(8, -0.5))
    spread = np.ptp(graph.configs[graph.times == graph.times[0]], axis=0)
    assert spread.max() > 0.1


def test_save_load_round_trip_and_reuse_for_a_new_problem() -> None:
    graph = make_graph(seed=3)
    loaded = ExperienceGraph.from_npz_bytes(graph.to_npz_bytes())
    for name in ("configs", "times", "trajectory_ids", "positions", "rotations", "trajectories"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(graph, name))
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
