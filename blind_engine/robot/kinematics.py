"""Batched kinematics of the planning group: sphere centres and their Jacobians, all at once.

The kinematic chain is replayed in compiled code from pinocchio's joint placements and axes for
all waypoints at once (checked against pinocchio in the tests); sphere centres and their positional
Jacobians follow from it without a loop over waypoints (frame poses and the end effector's
Jacobian at a few waypoints come from pinocchio, `blind_engine.robot.frames`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from blind_engine.robot._kinematics import Chain
from blind_engine.robot.spec import RobotSpec
from blind_engine.robot.spheres import SphereCfg, cover_robot
from blind_engine.robot.vectors import cross


@dataclass(frozen=True, eq=False)
class KinematicsBatch:
    """Sphere centres and world-frame joint Jacobians at M configurations."""

    #: sphere centres, metres, shape (M, S, 3)
    centres: np.ndarray
    #: centres of the links' bounding spheres, (M, L, 3)
    link_centres: np.ndarray
    #: placements of the joints: rotations (M, J, 3, 3) and positions (M, J, 3)
    joint_rot: np.ndarray
    joint_pos: np.ndarray
    #: linear part of pinocchio's WORLD Jacobian (velocity of the point at the origin), (M, 3, dof)
    jv: np.ndarray
    #: angular part of that Jacobian, (M, 3, dof)
    jw: np.ndarray


class SphereKinematics:
    """Sphere centres and positional Jacobians of a `RobotSpec`, batched over configurations."""

    def __init__(self, robot: RobotSpec, cfg: SphereCfg | None = None) -> None:
        self.robot = robot
        self.spheres = cover_robot(robot, cfg)
        model = robot.model
        #: support[s, k]: joint velocity k moves sphere s
        support = np.zeros((model.njoints, model.nv), dtype=bool)
        for j in range(1, model.njoints):
            for k in model.supports[j][1:]:
                support[j, model.joints[k].idx_v] = True
        #: joint_support[j, k]: joint velocity k moves joint j's frame
        self.joint_support = support
        self.support = support[self.spheres.joint]
        self._axes = _joint_axes(model, model.createData())
        #: the chain below the base, joint by joint (1..J-1): parent, placement rotation (3, 3) and
        #: translation (3,), velocity index, axis (3,), whether prismatic
        joints = range(1, model.njoints)
        self.chain = (
            np.array([model.parents[j] for j in joints], dtype=np.int64),
            np.array([model.jointPlacements[j].rotation for j in joints]).reshape(-1, 3, 3),
            np.array([model.jointPlacements[j].translation for j in joints]).reshape(-1, 3),
            np.array([model.joints[j].idx_v for j in joints], dtype=np.int64),
            np.array([self._axes[j][0] for j in joints]).reshape(-1, 3),
            np.array([self._axes[j][1] for j in joints], dtype=bool),
        )
        self._kernel = Chain(*self.chain)
        spheres = self.spheres
        self._points = (spheres.joint, spheres.local, spheres.link_joint, spheres.link_local)

    def evaluate(self, qs: np.ndarray) -> KinematicsBatch:
        """Sphere centres and joint Jacobians at configurations (M, dof), all at once.

        The chain is replayed in compiled code (`_kinematics.cpp`, `chain.hpp`) from pinocchio's
        joint placements and axes: reading pinocchio's per-joint placements from Python costs
        ~25 us a configuration, and numpy's passes ~1-3 ms a trajectory; tests check the result
        against `pin.computeJointJacobians`.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        return KinematicsBatch(*self._kernel.evaluate(qs, *self._points))

    def normal_rows(
        self, batch: KinematicsBatch, config: np.ndarray, sphere: np.ndarray, normal: np.ndarray
    ) -> np.ndarray:
        """Rows (K, dof): derivative of normal . centre for (config, sphere) index pairs (K,)."""
        c = batch.centres[config, sphere]
        return self.point_rows(batch, config, c, self.support[sphere], normal)

    @staticmethod
    def point_rows(
        batch: KinematicsBatch,
        config: np.ndarray,
        points: np.ndarray,
        support: np.ndarray,
        normal: np.ndarray,
    ) -> np.ndarray:
        """Rows (K, dof): derivative of normal . p for points (K, 3) moved by the joints in
        support (K, dof) at configurations config (K,)."""
        rows = np.einsum("ka,kad->kd", normal, batch.jv[config])
        rows += np.einsum("ka,kad->kd", cross(points, normal), batch.jw[config])
        return rows * support

    def point_jacobians(
        self, batch: KinematicsBatch, config: np.ndarray, sphere: np.ndarray
    ) -> np.ndarray:
        """Positional Jacobians (K, 3, dof) of sphere centres at (config, sphere) index pairs."""
        c = batch.centres[config, sphere]
        jw = batch.jw[config]
        return (batch.jv[config] + cross(jw, c[:, :, None])) * self.support[sphere][:, None, :]


def _joint_axes(model: pin.Model, data: pin.Data) -> dict[int, tuple[np.ndarray, bool]]:
    """Unit axis in its own frame and whether it is prismatic, for every 1-DOF joint."""
    pin.computeJointJacobians(model, data, pin.neutral(model))
    axes = {}
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nv != 1:
            raise ValueError(f"joint {model.names[j]!r} has nv={joint.nv}; only 1-DOF joints")
        column = pin.getJointJacobian(model, data, j, pin.LOCAL)[:, joint.idx_v]
        prismatic = bool(np.linalg.norm(column[3:]) < 1e-9)
        axes[j] = (column[:3] if prismatic else column[3:], prismatic)
    return axes
