"""End-effector pose targets (1d) of Guided TrajOpt: their settings and their l1-penalised rows.

Each target asks the gripper frame at one waypoint to reach a position (and optionally a
rotation). Targets enter as l1 penalties linearised with pinocchio's frame Jacobian, with a
weight that grows with (and stays below) the collision penalty. Position targets count as met
within 1 mm per coordinate, rotations within 0.01 rad (`GuidanceCfg`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import IkCfg, rotation_error
from blind_engine.trajopt.qp import PenaltyRows


@dataclass(frozen=True, eq=False)
class PoseTarget:
    """The gripper pose wanted at one waypoint: F_k at step tau in (1d)."""

    #: waypoint index tau, 0..T
    step: int
    #: wanted gripper position in the base frame, metres, shape (3,)
    position: np.ndarray
    #: wanted gripper rotation (3, 3), or None for position only
    rotation: np.ndarray | None = None
    #: weight of the rotation error (rad) relative to the position error (m)
    orientation_weight: float = 0.1

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers, got {self.position!r}")
        object.__setattr__(self, "position", position)
        if self.rotation is not None:
            rotation = np.asarray(self.rotation, dtype=float)
            if rotation.shape != (3, 3) or not np.allclose(
                rotation.T @ rotation, np.eye(3), atol=1e-6
            ):
                raise ValueError(f"rotation must be a 3x3 rotation matrix, got {self.rotation!r}")
            object.__setattr__(self, "rotation", rotation)
        if self.orientation_weight < 0:
            raise ValueError(f"orientation_weight must be >= 0, got {self.orientation_weight}")


@dataclass(frozen=True)
class GuidanceCfg:
    """How pose targets are weighted, when they count as met, and how long a solve may take."""

    #: l1 weight of a target's largest position error (per metre) relative to the collision
    #: penalty; below 1 so that collision avoidance wins over an unreachable target
    target_ratio: float = 0.1
    #: a target is met when every position coordinate is within this, metres
    position_tol: float = 1e-3
    #: and, if it has a rotation, the rotation error (angle of R_target^T R) is within this, rad
    orientation_tol: float = 0.01
    #: the IK that seeds the trajectory through each target (from the straight line)
    seed_ik: IkCfg = field(default_factory=lambda: IkCfg(iterations=30, damping=0.05**2))
    #: cap on SQP iterations of one solve with targets, over its target-dropping rounds, so
    #: that a person does not wait on a candidate (BLIND's calls); 0: TrajOpt's max_iterations
    max_iterations: int = 20

    def __post_init__(self) -> None:
        if self.max_iterations < 0:
            raise ValueError(f"max_iterations must be >= 0, got {self.max_iterations}")


class PoseTerm:
    """Penalised pose targets: one slack for each target's position, one for its rotation."""

    def __init__(
        self, frames: FrameKinematics, targets: Sequence[PoseTarget], cfg: GuidanceCfg
    ) -> None:
        self.frames, self.targets, self.cfg = frames, tuple(targets), cfg

    def errors(self, trajectory: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per target, position error (3,) and rotation error log3(R_target^T R) (3,)."""
        out = []
        for target in self.targets:
            p, R, _ = self.frames.pose_jacobian(trajectory[target.step])
            r = np.zeros(3) if target.rotation is None else rotation_error(target.rotation, R)
            out.append((p - target.position, r))
        return out

    def penalty(self, trajectory: np.ndarray, mu: float) -> float:
        """Weighted largest position and rotation errors, summed over targets."""
        w = self.cfg.target_ratio * mu
        total = 0.0
        for target, (dp, dr) in zip(self.targets, self.errors(trajectory), strict=True):
            total += w * np.abs(dp).max() + w * target.orientation_weight * np.abs(dr).max()
        return float(total)

    def rows(self, trajectory: np.ndarray, mu: float) -> PenaltyRows:
        """|e0 + J (q_tau - q0_tau)| <= s per coordinate, position and rotation separately."""
        dof = trajectory.shape[1]
        coefs, rhs, slack, weights, steps = [], [], [], [], []
        for target in self.targets:
            q0 = trajectory[target.step]
            p, R, jac = self.frames.pose_jacobian(q0)
            blocks = [(jac[:3], p - target.position, 1.0)]
            if target.rotation is not None:
                local = target.rotation.T @ R
                jr = pin.Jlog3(local) @ R.T @ jac[3:]
                blocks.append((jr, rotation_error(target.rotation, R), target.orientation_weight))
            for J, e, w in blocks:
                coefs.append(J)
                rhs.append(J @ q0 - e)
                slack.append(np.full(3, len(weights)))
                steps.append(np.full(3, target.step))
                weights.append(w * self.cfg.target_ratio * mu)
        coef = np.concatenate(coefs)
        b = np.concatenate(rhs)
        n = len(b)
        step = np.concatenate(steps)
        both = np.concatenate
        pad = np.zeros((n, dof))
        return PenaltyRows(
            waypoint=both([np.stack([step, np.full(n, -1)], 1)] * 2),
            coef=both([np.stack([coef, pad], 1)] * 2),
            lower=both([np.full(n, -np.inf), b]),
            upper=both([b, np.full(n, np.inf)]),
            slack=both([np.concatenate(slack)] * 2),
            sign=both([-np.ones(n), np.ones(n)]),
            weight=np.array(weights),
        )

    def satisfied(self, trajectory: np.ndarray) -> bool:
        """Whether every target is met."""
        return all(self.met(trajectory))

    def met(self, trajectory: np.ndarray) -> tuple[bool, ...]:
        """Whether each target is met within the tolerances."""
        cfg = self.cfg
        return tuple(
            bool(np.abs(dp).max() <= cfg.position_tol)
            and (t.rotation is None or bool(np.linalg.norm(dr) <= cfg.orientation_tol))
            for t, (dp, dr) in zip(self.targets, self.errors(trajectory), strict=True)
        )
