"""Inverse kinematics for end-effector poses: damped least squares from several seeds.

Used to turn a task's start and goal gripper poses into configurations of `arm_with_torso`
that respect joint limits and are collision-free in a given world.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from blind_engine.robot_model import RobotSpec


@dataclass(frozen=True)
class IkCfg:
    """Settings of the damped-least-squares IK."""

    #: accepted position error, metres
    position_tolerance: float = 1e-3
    #: accepted rotation error (angle of the residual rotation), radians
    rotation_tolerance: float = 1e-2
    #: constrain the orientation too (False: position only)
    orientation: bool = True
    #: number of seeds tried: the given seeds first, then uniform random ones within the limits
    seeds: int = 40
    #: Gauss-Newton iterations per seed
    iterations: int = 200
    #: Levenberg damping (lambda^2) of the least-squares step
    damping: float = 1e-4
    #: largest joint step per iteration, rad or m
    max_step: float = 0.2


@dataclass(frozen=True, eq=False)
class IkResult:
    """An IK solution, or the closest attempt when `success` is false."""

    #: configuration of the group, shape (dof,)
    q: np.ndarray
    success: bool
    status: str
    #: metres
    position_error: float
    #: radians
    rotation_error: float


def _pose_error(
    spec: RobotSpec, data: pin.Data, frame: int, q: np.ndarray, target: pin.SE3
) -> np.ndarray:
    """Residual twist (6,) in the local frame taking the current end-effector pose to the target."""
    pin.framesForwardKinematics(spec.model, data, spec.to_pin(q))
    return pin.log6(data.oMf[frame].actInv(target)).vector


def solve_ik(
    spec: RobotSpec,
    target: np.ndarray,
    is_free: Callable[[np.ndarray], bool],
    rng: np.random.Generator,
    cfg: IkCfg = IkCfg(),
    initial: tuple[np.ndarray, ...] = (),
) -> IkResult:
    """Configuration putting `spec.ee_frame` at `target` (4x4, base frame) within the joint limits
    and accepted by `is_free`; seeds are `initial`, then random. On failure, the best attempt.
    """
    target = np.asarray(target, dtype=float)
    if target.shape != (4, 4) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be a finite 4x4 pose, got shape {target.shape}")
    goal = pin.SE3(target[:3, :3], target[:3, 3])
    frame = spec.model.getFrameId(spec.ee_frame)
    data = spec.model.createData()
    rows = slice(0, 6) if cfg.orientation else slice(0, 3)
    seeds = [np.clip(np.asarray(s, dtype=float), spec.lower, spec.upper) for s in initial]
    seeds += [rng.uniform(spec.lower, spec.upper) for _ in range(max(cfg.seeds - len(seeds), 0))]
    best: IkResult | None = None
    for seed in seeds:
        q = seed.copy()
        for _ in range(cfg.iterations):
            err = _pose_error(spec, data, frame, q, goal)
            pos_err, rot_err = np.linalg.norm(err[:3]), np.linalg.norm(err[3:])
            if pos_err < cfg.position_tolerance and (
                not cfg.orientation or rot_err < cfg.rotation_tolerance
            ):
                break
            pin.computeJointJacobians(spec.model, data, spec.to_pin(q))
            J = pin.getFrameJacobian(spec.model, data, frame, pin.ReferenceFrame.LOCAL)
            J = (pin.Jlog6(data.oMf[frame].actInv(goal)) @ J)[rows]
            e = err[rows]
            step = J.T @ np.linalg.solve(J @ J.T + cfg.damping * np.eye(len(e)), e)
            step *= min(1.0, cfg.max_step / max(np.abs(step).max(), 1e-12))
            q = np.clip(q + step, spec.lower, spec.upper)
        err = _pose_error(spec, data, frame, q, goal)
        pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        reached = pos_err < cfg.position_tolerance and (
            not cfg.orientation or rot_err < cfg.rotation_tolerance
        )
        if reached and is_free(q):
            return IkResult(q, True, "solved", pos_err, rot_err)
        status = "in collision" if reached else "pose not reached"
        score = pos_err + rot_err * cfg.orientation
        if best is None or score < best.position_error + best.rotation_error * cfg.orientation:
            best = IkResult(q, False, f"{status} after {len(seeds)} seeds", pos_err, rot_err)
    assert best is not None, "at least one seed is always tried"
    return best
