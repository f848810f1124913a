"""The one damped-least-squares IK: pose error, its Jacobian, the step, the null-space task."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import IkCfg, roll_twins, rotation_error, solve_ik
from sim_scenes.robot import TUCK, planning_spec


@pytest.fixture(scope="module")
def frames() -> FrameKinematics:
    return FrameKinematics(planning_spec(head=(0.0, 0.6)))


def _reachable(frames: FrameKinematics, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A pose the arm reaches (at a random configuration) and that configuration."""
    robot = frames.robot
    q = np.random.default_rng(seed).uniform(robot.lower, robot.upper)
    return frames.pose(q), q


def test_rotation_error_is_the_angle_between_rotations() -> None:
    turn = pin.exp3(np.array([0.0, 0.0, 0.3]))
    np.testing.assert_allclose(rotation_error(np.eye(3), turn), [0.0, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(rotation_error(turn, turn), np.zeros(3), atol=1e-12)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_a_pose_is_reached_from_a_nearby_seed_within_tolerance_and_limits(
    frames: FrameKinematics, seed: int
) -> None:
    target, q = _reachable(frames, seed)
    near = q + np.random.default_rng(seed).uniform(-0.4, 0.4, q.shape)
    result = solve_ik(frames, target[:3, 3], target[:3, :3], near, IkCfg())
    assert result.success, result.status
    robot = frames.robot
    assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)
    reached = frames.pose(result.q)
    assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= 1e-3
    assert np.linalg.norm(rotation_error(target[:3, :3], reached[:3, :3])) <= 1e-2


def test_an_unreachable_position_gives_the_closest_attempt(frames: FrameKinematics) -> None:
    result = solve_ik(frames, np.array([3.0, 0.0, 1.0]), None, TUCK, IkCfg(iterations=60))
    assert not result.success and result.status == "pose not reached"
    assert result.position_error > 1.0


def test_the_null_space_task_moves_the_arm_but_not_the_gripper(frames: FrameKinematics) -> None:
    """A position-only target leaves 5 degrees of freedom: a posture pull in the null space
    brings the elbow towards the wanted posture while the gripper still reaches its target."""
    target, q_reach = _reachable(frames, 6)
    posture = q_reach + 0.3
    plain = solve_ik(frames, target[:3, 3], None, TUCK, IkCfg())

    def pull(q: np.ndarray) -> tuple[np.ndarray, bool]:
        return 0.5 * (posture - q), True

    pulled = solve_ik(frames, target[:3, 3], None, TUCK, IkCfg(), secondary=pull)
    assert plain.success and pulled.success
    assert np.linalg.norm(pulled.q - posture) < np.linalg.norm(plain.q - posture)


def test_an_inadmissible_answer_is_never_a_success(frames: FrameKinematics) -> None:
    target, _ = _reachable(frames, 7)
    result = solve_ik(
        frames, target[:3, 3], None, TUCK, IkCfg(iterations=40), secondary=lambda q: (None, False)
    )
    assert not result.success and result.status == "no admissible configuration"


def test_roll_twins_put_the_gripper_at_the_same_pose_across_the_elbow_and_wrist(
    frames: FrameKinematics,
) -> None:
    robot = frames.robot
    elbow, wrist = (
        robot.joint_names.index("elbow_flex_joint"),
        robot.joint_names.index("wrist_flex_joint"),
    )
    for seed in range(20):
        _, q = _reachable(frames, seed)
        twins = roll_twins(robot, q)
        assert len(twins) == 4 and np.array_equal(twins[0], q)
        signs = {(np.sign(t[elbow]), np.sign(t[wrist])) for t in twins}
        assert len(signs) == 4  # each pitch on both sides
        for twin in twins:
            assert np.all(twin >= robot.lower) and np.all(twin <= robot.upper)
            np.testing.assert_allclose(frames.pose(twin), frames.pose(q), atol=1e-9)
