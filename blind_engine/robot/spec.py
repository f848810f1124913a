"""What the planner knows of the robot: a pinocchio model of the planning group and its limits."""

from __future__ import annotations

import functools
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
        """Pinocchio configuration(s) (..., nq) of group configuration(s) (..., dof); continuous
        joints become (cos, sin).

        Raises ValueError unless q holds dof finite values per configuration (the entry of the
        checkers and planners).
        """
        q = np.asarray(q, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.dof or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be {self.dof} finite joint values per row, got {q!r:.200}")
        linear, circular = self._layout
        out = np.empty((*q.shape[:-1], self.model.nq))
        out[..., linear[:, 0]] = q[..., linear[:, 1]]
        angles = q[..., circular[:, 1]]
        out[..., circular[:, 0]], out[..., circular[:, 0] + 1] = np.cos(angles), np.sin(angles)
        return out

    @functools.cached_property
    def _layout(self) -> tuple[np.ndarray, np.ndarray]:
        """(idx_q, idx_v) rows of one-coordinate joints and of continuous (cos, sin) joints."""
        joints = list(self.model.joints)[1:]
        linear = [(j.idx_q, j.idx_v) for j in joints if j.nq == 1]
        circular = [(j.idx_q, j.idx_v) for j in joints if j.nq == 2]
        return np.array(linear).reshape(-1, 2), np.array(circular).reshape(-1, 2)
