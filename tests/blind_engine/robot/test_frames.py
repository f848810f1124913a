"""Frame poses and the end effector's Jacobian against pinocchio and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.robot.frames import FrameKinematics
from sim_scenes.robot import CAMERA_FRAME, planning_spec


@pytest.fixture(scope="module")
def frames() -> FrameKinematics:
    return FrameKinematics(planning_spec(head=(0.0, 0.6)))


def test_end_effector_pose_and_frame_jacobian(frames: FrameKinematics) -> None:
    robot = frames.robot
    q = np.random.default_rng(4).uniform(robot.lower, robot.upper)
    position, rotation, jac = frames.pose_jacobian(q)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.to_pin(q))
    frame = data.oMf[robot.model.getFrameId(robot.ee_frame)]
    np.testing.assert_allclose(position, frame.translation, atol=1e-12)
    np.testing.assert_allclose(rotation, frame.rotation, atol=1e-12)
    np.testing.assert_allclose(frames.pose(q), frame.homogeneous, atol=1e-12)
    eps = 1e-6
    for d in range(robot.dof):
        moved = q.copy()
        moved[d] += eps
        p2, r2, _ = frames.pose_jacobian(moved)
        np.testing.assert_allclose((p2 - position) / eps, jac[:3, d], atol=1e-5)
        np.testing.assert_allclose(pin.log3(r2 @ rotation.T) / eps, jac[3:, d], atol=1e-5)


def test_batched_poses_named_frames_and_joint_origins(frames: FrameKinematics) -> None:
    robot = frames.robot
    qs = np.random.default_rng(5).uniform(robot.lower, robot.upper, (3, robot.dof))
    poses = frames.poses(qs)
    assert poses.shape == (3, 4, 4)
    for q, pose in zip(qs, poses, strict=True):
        np.testing.assert_array_equal(pose, frames.pose(q))
    camera = frames.pose(qs[0], CAMERA_FRAME)
    assert not np.allclose(camera, poses[0])
    origins = frames.joint_origins(qs[0])
    assert origins.shape == (robot.model.njoints, 3)
    np.testing.assert_allclose(origins[-1], poses[0][:3, 3], atol=1e-12)
    with pytest.raises(ValueError, match="no frame 'nose'"):
        frames.pose(qs[0], "nose")
    with pytest.raises(ValueError, match="finite joint values"):
        frames.pose(np.full(robot.dof, np.nan))


def test_joint_poses_place_the_collision_primitives(frames: FrameKinematics) -> None:
    robot = frames.robot
    q = np.random.default_rng(6).uniform(robot.lower, robot.upper)
    joints = frames.joint_poses(q)
    assert joints.shape == (robot.model.njoints, 4, 4)
    np.testing.assert_allclose(joints[0], np.eye(4))
    model, collision = robot.model, robot.collision_model
    geometry = collision.createData()
    pin.updateGeometryPlacements(model, model.createData(), collision, geometry, robot.to_pin(q))
    for k, obj in enumerate(collision.geometryObjects):
        placed = joints[obj.parentJoint] @ obj.placement.homogeneous
        np.testing.assert_allclose(placed, geometry.oMg[k].homogeneous, atol=1e-12)
