"""The sampled initialisation: OMPL's RRT-Connect on the planner's map, its clearance check against
the exact distances, the path laid onto waypoints, and TrajOpt started from it."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.constraints import TrajectoryConstraints
from blind_engine.trajopt.sampled import along_path, sampled_path
from blind_engine.trajopt.solver import TrajOpt, within_step_bound
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from tests.blind_engine import walls


@pytest.fixture(scope="module")
def geometry() -> RobotGeometry:
    return planning_geometry(head=(0.0, 0.6))


@pytest.fixture(scope="module")
def planner(geometry: RobotGeometry) -> TrajOpt:
    return TrajOpt(geometry, DistanceField(walls.wall_grid()))


def exact_clear(constraints: TrajectoryConstraints, qs: np.ndarray, clearance: float) -> np.ndarray:
    """The clearance check from exact distances: every moving sphere at least `clearance` (or an
    endpoint's own) from the map, every self contact at least 0 (or an endpoint's own)."""
    kin, s = constraints.kinematics, constraints.kinematics.spheres
    batch = kin.evaluate(qs)
    moving = np.flatnonzero(s.joint > 0)
    value = constraints.field.distance(batch.centres[:, moving]) - s.radius[moving]
    need = np.minimum(clearance, constraints._end_env.min(axis=0))
    ok = np.all(value >= need, axis=1)
    contacts = constraints.self_collision.contacts(batch, np.inf)
    need_self = np.minimum(0.0, constraints._self_end[:, contacts.key].min(axis=0))
    ok[contacts.config[contacts.value < need_self]] = False
    return ok


def test_clearance_check_decides_as_the_exact_distances(planner: TrajOpt) -> None:
    """The compiled check reads bounds where they decide and exact distances elsewhere: on
    random configurations, near the wall and against the body, it agrees with exact values."""
    constraints = planner.constraints
    constraints.prepare(walls.START, walls.GOAL)
    robot = planner.robot
    rng = np.random.default_rng(0)
    qs = np.vstack(
        [
            rng.uniform(robot.lower, robot.upper, (1500, robot.dof)),
            np.linspace(walls.START, walls.GOAL, 300) + rng.normal(0, 0.05, (300, robot.dof)),
        ]
    )
    qs = np.clip(qs, robot.lower, robot.upper)
    for clearance in (0.0, 0.03):
        fast = constraints.clearance.keeps(qs, clearance, 0.0)
        exact = exact_clear(constraints, qs, clearance)
        assert 0.1 < exact.mean() < 0.9
        np.testing.assert_array_equal(fast, exact)


def test_edge_check_decides_as_the_check_of_its_states(
    planner: TrajOpt, geometry: RobotGeometry
) -> None:
    """The kernel's edge check, which interpolates and stops at the first blocked state, agrees
    with the state check over the same interpolated states, edge for edge; neither answers
    before the problem's endpoints are known."""
    constraints = planner.constraints
    constraints.prepare(walls.START, walls.GOAL)
    robot = planner.robot
    rng = np.random.default_rng(2)
    ends = np.linspace(walls.START, walls.GOAL, 400) + rng.normal(0, 0.1, (400, robot.dof))
    ends = np.clip(ends, robot.lower, robot.upper)
    verdicts = []
    for a, b in zip(ends[:-5], ends[5:], strict=True):
        n = int(rng.integers(1, 40))
        states = a + (np.arange(1, n + 1) / n)[:, None] * (b - a)
        for clearance in (0.0, 0.03):
            expected = bool(constraints.clearance.keeps(states, clearance, 0.0).all())
            assert constraints.clearance.keeps_edge(a, b, n, clearance, 0.0) == expected
            verdicts.append(expected)
    assert 0.1 < np.mean(verdicts) < 0.9
    unprepared = TrajectoryConstraints(geometry, planner.field, planner.cfg)
    with pytest.raises(RuntimeError, match="endpoints first"):
        unprepared.clearance.keeps(ends[:1], 0.0, 0.0)


def test_path_is_clear_reproducible_and_laid_onto_its_edges(planner: TrajOpt) -> None:
    cfg, constraints = planner.cfg, planner.constraints
    constraints.prepare(walls.START, walls.GOAL)
    sampling = dataclasses.replace(cfg.sampling, seed=3)
    path = sampled_path(constraints, walls.START, walls.GOAL, sampling)
    assert path is not None
    np.testing.assert_array_equal(path[[0, -1]], [walls.START, walls.GOAL])
    again = sampled_path(constraints, walls.START, walls.GOAL, sampling)
    np.testing.assert_array_equal(path, again)
    trajectory = along_path(path, cfg.n_steps)
    assert trajectory.shape == (cfg.n_steps + 1, planner.robot.dof)
    # every vertex is a waypoint, so the trajectory's segments lie on the checked edges
    assert all(np.abs(trajectory - vertex).max(axis=1).min() < 1e-12 for vertex in path)
    dense = np.vstack([np.linspace(a, b, 10) for a, b in itertools.pairwise(trajectory)])
    assert exact_clear(constraints, dense, 0.0).all()
    assert not any(GroundTruth(walls.wall_scene()).check_trajectory(trajectory))


def test_trajopt_from_a_sampled_path_clears_the_wall(planner: TrajOpt) -> None:
    result = planner.solve(walls.START, walls.GOAL, init="sampled")
    assert result.success and result.init == "sampled", result.status
    assert result.profile.sampling > 0
    assert not any(GroundTruth(walls.wall_scene()).check_trajectory(result.trajectory))
    with pytest.raises(ValueError, match="init must be a trajectory or one of"):
        planner.solve(walls.START, walls.GOAL, init="random")
    with pytest.raises(ValueError, match="init must be one of"):
        TrajOptCfg(init="random")


def test_steps_beyond_the_bound_are_spread_over_the_others() -> None:
    rng = np.random.default_rng(1)
    trajectory = np.cumsum(rng.normal(0, 0.2, (41, 3)), axis=0)
    bounded = within_step_bound(trajectory, 0.25)
    np.testing.assert_array_equal(bounded[[0, -1]], trajectory[[0, -1]])
    assert np.abs(np.diff(bounded, axis=0)).max() <= 0.25 + 1e-12
    assert within_step_bound(bounded, 0.25) is bounded  # within the bound: unchanged
    with pytest.raises(ValueError, match=r"more than 40 steps of 0\.25"):
        within_step_bound(np.array([[0.0], *[[0.0]] * 39, [11.0]]), 0.25)
