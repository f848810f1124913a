"""Start and goal IK of the scenes: several seeds, a collision predicate, the best attempt."""

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.robot.ik import IkCfg
from sim_scenes.ik import solve_ik
from sim_scenes.robot import planning_spec

#: gripper pointing down (MotionBenchMaker's box query orientation, x y z w = 0 0.707 0 0.707)
DOWN = pin.Quaternion(0.707107, 0.0, 0.707107, 0.0).normalized().toRotationMatrix()


def _pose(position, rotation=DOWN) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, position
    return pose


def _ee(spec, q):
    data = spec.model.createData()
    pin.framesForwardKinematics(spec.model, data, spec.to_pin(q))
    return data.oMf[spec.model.getFrameId(spec.ee_frame)]


def test_reaches_a_pose_within_tolerance_and_limits():
    spec = planning_spec()
    target = _pose([0.8, 0.1, 0.8])
    result = solve_ik(spec, target, lambda q: True, np.random.default_rng(0))
    assert result.success, result.status
    assert np.all(result.q >= spec.lower) and np.all(result.q <= spec.upper)
    reached = _ee(spec, result.q)
    assert np.linalg.norm(reached.translation - target[:3, 3]) < 1e-3
    assert np.linalg.norm(pin.log3(reached.rotation.T @ target[:3, :3])) < 1e-2


def test_collision_predicate_selects_among_solutions():
    spec = planning_spec()
    target = _pose([0.7, -0.2, 0.9])
    # only upper-arm-roll-positive solutions are "free": IK keeps trying seeds until one is
    result = solve_ik(spec, target, lambda q: q[3] > 0.0, np.random.default_rng(1))
    assert result.success and result.q[3] > 0.0


def test_unreachable_pose_fails_with_the_best_attempt():
    spec = planning_spec()
    cfg = IkCfg(iterations=60)
    result = solve_ik(
        spec, _pose([3.0, 0.0, 1.0]), lambda q: True, np.random.default_rng(2), cfg, seeds=5
    )
    assert not result.success and "not reached" in result.status
    assert result.position_error > 1.0


def test_rejects_a_malformed_target():
    with pytest.raises(ValueError, match="4x4"):
        solve_ik(planning_spec(), np.full((4, 4), np.nan), lambda q: True, np.random.default_rng(0))
