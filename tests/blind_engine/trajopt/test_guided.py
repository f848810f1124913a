"""Guided TrajOpt: reachable pose targets are met to 1 mm; unreachable ones never break safety."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.map.distance_field import DistanceField
from blind_engine.trajopt.guided import GuidedTrajOpt, kept_run
from blind_engine.trajopt.poses import GuidanceCfg, PoseTarget
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from tests.blind_engine import walls


@pytest.fixture(scope="module")
def planner() -> GuidedTrajOpt:
    return GuidedTrajOpt(planning_geometry(head=(0.0, 0.6)), DistanceField(walls.wall_grid()))


@pytest.fixture(scope="module")
def reference(planner: GuidedTrajOpt) -> np.ndarray:
    result = planner.solve(walls.START, walls.GOAL)
    assert result.success
    return result.trajectory


def targets_along(planner: GuidedTrajOpt, trajectory: np.ndarray) -> list[PoseTarget]:
    """Five gripper poses of a safe trajectory, raised 2 cm; the middle one with its rotation."""
    targets = []
    for step in (8, 14, 20, 26, 32):
        position, rotation, _ = planner.frames.pose_jacobian(trajectory[step])
        keep = rotation if step == 20 else None
        targets.append(
            PoseTarget(step, position + np.array([0.0, 0.0, 0.02]), keep, orientation_weight=0.5)
        )
    return targets


def test_reachable_targets_are_met_to_a_millimetre(
    planner: GuidedTrajOpt, reference: np.ndarray
) -> None:
    targets = targets_along(planner, reference)
    result = planner.solve(walls.START, walls.GOAL, targets)
    assert result.success, result.status
    assert result.targets_met == (True,) * len(targets)
    for target in targets:
        position, rotation, _ = planner.frames.pose_jacobian(result.trajectory[target.step])
        assert np.abs(position - target.position).max() <= 1e-3
        if target.rotation is not None:
            assert np.linalg.norm(pin.log3(target.rotation.T @ rotation)) <= 0.01
    assert not any(GroundTruth(walls.wall_scene()).check_trajectory(result.trajectory))


def test_unreachable_target_is_reported_and_the_motion_stays_safe(
    planner: GuidedTrajOpt, reference: np.ndarray
) -> None:
    targets = targets_along(planner, reference)
    targets[2] = PoseTarget(20, walls.WALL_CENTRE + np.array([0.0, 0.0, 0.05]))  # inside the wall
    result = planner.solve(walls.START, walls.GOAL, targets)
    assert result.success, result.status
    assert result.targets_met[2] is False
    assert sum(result.targets_met) >= 3
    assert not any(GroundTruth(walls.wall_scene()).check_trajectory(result.trajectory))
    assert result.max_violation <= planner.cfg.constraint_tol


def test_target_outside_the_trajectory_is_rejected(planner: GuidedTrajOpt) -> None:
    with pytest.raises(ValueError, match="target step 99"):
        planner.solve(walls.START, walls.GOAL, [PoseTarget(99, np.zeros(3))])
    with pytest.raises(ValueError, match="rotation must be"):
        PoseTarget(3, np.zeros(3), rotation=np.ones((3, 3)))


def test_iterations_are_capped_over_every_round(
    planner: GuidedTrajOpt, reference: np.ndarray
) -> None:
    targets = targets_along(planner, reference)
    targets[2] = PoseTarget(20, walls.WALL_CENTRE + np.array([0.0, 0.0, 0.05]))  # inside the wall
    capped = GuidedTrajOpt(
        planning_geometry(head=(0.0, 0.6)),
        planner.field,
        planner.cfg,
        dataclasses.replace(planner.guidance, max_iterations=3),
    )
    result = capped.solve(walls.START, walls.GOAL, targets)
    assert result.iterations <= 3
    with pytest.raises(ValueError, match="max_iterations must be >= 0"):
        GuidanceCfg(max_iterations=-1)


def test_the_guided_run_is_kept_when_dropping_targets_buys_no_safety(
    planner: GuidedTrajOpt,
) -> None:
    """Of the runs (all targets, then fewer): the one that meets the constraints; else the first
    within d_s of them; else the least violating."""
    solved = planner.solve(walls.START, walls.GOAL)
    assert solved.success

    def run(violation: float):
        return dataclasses.replace(solved, success=violation == 0.0, max_violation=violation)

    guided, fewer, none = run(0.004), run(0.002), run(0.0)
    assert kept_run([guided, none], 0.03) is none
    assert kept_run([guided, fewer], 0.03) is guided
    deep = run(0.08)
    assert kept_run([deep, fewer], 0.03) is fewer
    assert kept_run([deep, run(0.05)], 0.03).max_violation == 0.05
