"""Forward kinematics of named frames: poses and Jacobians of a `RobotSpec`'s frames.

The one place that turns group configurations into frame poses with pinocchio; the end effector,
the head camera and the joint origins of pictures all come from here. An instance keeps its own
pinocchio data, so it is not shared between threads.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from blind_engine.robot.spec import RobotSpec


class FrameKinematics:
    """Poses (4, 4) and world-aligned Jacobians (6, dof) of the frames of a robot."""

    def __init__(self, robot: RobotSpec) -> None:
        self.robot = robot
        self._data = robot.model.createData()
        self._ee = robot.model.getFrameId(robot.ee_frame)

    def frame_id(self, frame: str | None) -> int:
        """Index of a frame by name (None: the end effector); ValueError if there is none."""
        if frame is None:
            return self._ee
        if not self.robot.model.existFrame(frame):
            raise ValueError(f"the robot has no frame {frame!r}")
        return self.robot.model.getFrameId(frame)

    def pose(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Pose (4, 4) in the base frame of a frame (default: the end effector) at q (dof,)."""
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, self.robot.to_pin(q))
        return data.oMf[self.frame_id(frame)].homogeneous.copy()

    def poses(self, qs: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Poses (n, 4, 4) of a frame at configurations (n, dof)."""
        return np.array([self.pose(q, frame) for q in np.atleast_2d(qs)]).reshape(-1, 4, 4)

    def pose_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End-effector position (3,), rotation (3, 3) and frame Jacobian (6, dof), linear rows
        first, in LOCAL_WORLD_ALIGNED axes (the velocity of the frame origin in base axes)."""
        model, data = self.robot.model, self._data
        pin.computeJointJacobians(model, data, self.robot.to_pin(q))
        pin.updateFramePlacements(model, data)
        jac = pin.getFrameJacobian(model, data, self._ee, pin.LOCAL_WORLD_ALIGNED)
        frame = data.oMf[self._ee]
        return frame.translation.copy(), frame.rotation.copy(), jac

    def local_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
        """End-effector Jacobian (6, dof) in its own (LOCAL) axes, angular rows last, and the
        placement it was computed at."""
        model, data = self.robot.model, self._data
        pin.computeJointJacobians(model, data, self.robot.to_pin(q))
        jac = pin.getFrameJacobian(model, data, self._ee, pin.ReferenceFrame.LOCAL)
        return jac, pin.SE3(data.oMf[self._ee])

    def joint_poses(self, q: np.ndarray) -> np.ndarray:
        """Poses (njoints, 4, 4) of the joint frames at q, the universe (identity) first: the
        frames the collision primitives are placed in (`GeometryObject.parentJoint`)."""
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, self.robot.to_pin(q))
        return np.array([data.oMi[j].homogeneous for j in range(model.njoints)])

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """Origins (njoints - 1, 3) of the joints, base to tip, and then the end effector (+1)."""
        joints = self.joint_poses(q)[1:, :3, 3]
        return np.array([*joints, self._data.oMf[self._ee].translation])
