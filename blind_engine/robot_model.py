"""What the planner knows of the robot: a pinocchio model of the planning group and its limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """Kinematics and collision primitives of a planning group; joints outside it are locked."""

    #: pinocchio model reduced to the group joints (nv == len(joint_names))
    model: pin.Model
    #: collision primitives (boxes, cylinders, spheres) attached to the reduced model's frames
    collision_model: pin.GeometryModel
    #: group joint names, in the order of configuration vectors
    joint_names: tuple[str, ...]
    #: lower position limits, rad or m (continuous joints get -pi), shape (dof,)
    lower: np.ndarray
    #: upper position limits, rad or m (continuous joints get +pi), shape (dof,)
    upper: np.ndarray
    #: velocity limits, rad/s or m/s, shape (dof,)
    max_velocity: np.ndarray
    #: frame whose pose guidance targets constrain
    ee_frame: str
    #: link-name pairs checked for self-collision (non-adjacent, not known never to collide)
    self_collision_pairs: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        dof = len(self.joint_names)
        if self.model.nv != dof:
            raise ValueError(f"model has nv={self.model.nv} but {dof} joint names were given")
        for name in ("lower", "upper", "max_velocity"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (dof,):
                raise ValueError(f"{name} must have shape ({dof},), got {value.shape}")
            object.__setattr__(self, name, value)
        if not self.model.existFrame(self.ee_frame):
            raise ValueError(f"end-effector frame {self.ee_frame!r} is not in the model")

    @property
    def dof(self) -> int:
        """Number of joints in the group."""
        return len(self.joint_names)

    def to_pin(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configuration (nq,) of a group configuration (dof,); continuous: cos, sin."""
        q = np.asarray(q, dtype=float)
        out = np.empty(self.model.nq)
        for joint in self.model.joints[1:]:
            iq, iv = joint.idx_q, joint.idx_v
            if joint.nq == 2:
                out[iq], out[iq + 1] = np.cos(q[iv]), np.sin(q[iv])
            else:
                out[iq] = q[iv]
        return out
