"""Damped-least-squares inverse kinematics of the end effector: one pose error, one step rule.

The error is the twist e = log6(T^-1 T*) in the end effector's own frame that takes its pose T to
the target T* (translation rows first), with its Jacobian Jlog6(T^-1 T*) J_local; a position-only
target keeps the current rotation, so only the translation rows remain; an orientation weight w
scales the rotation rows. A step is dq = J^T (J J^T + lambda^2 I)^-1 e, scaled down to
`max_step` and clipped to the joint limits, plus an optional secondary joint velocity projected
into the null space of the pose task (a posture to be near, obstacles to keep clear of). Scenes
find their start and goal with it, Guided TrajOpt seeds its trajectory with it, and the Cartesian
planner follows guidance with it. The rotation part of e is the rotation error of
`rotation_error` (log3(R*^T R)) seen from the end effector, with the opposite sign.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.spec import RobotSpec

#: optional secondary task of the IK: at q (dof,), a joint velocity for the null space of the
#: pose task (or None) and whether q is admissible as an answer (e.g. keeps clear of obstacles)
Secondary = Callable[[np.ndarray], tuple[np.ndarray | None, bool]]


@dataclass(frozen=True)
class IkCfg:
    """Tolerances and step settings of the damped-least-squares IK."""

    #: accepted translation error (norm of the twist's translation), metres
    position_tol: float = 1e-3
    #: accepted rotation error (angle), rad, for targets with a rotation
    rotation_tol: float = 1e-2
    #: steps from one seed
    iterations: int = 200
    #: Levenberg damping lambda^2 added to J J^T, squared error units
    damping: float = 1e-4
    #: largest joint change per step (the step is scaled down to it), rad or m
    max_step: float = 0.2

    def __post_init__(self) -> None:
        if not (self.iterations >= 1 and self.damping >= 0 and self.max_step > 0):
            raise ValueError(f"need iterations >= 1, damping >= 0 and max_step > 0, got {self}")


@dataclass(frozen=True, eq=False)
class IkResult:
    """The configuration that reached the target, or the closest admissible attempt."""

    #: configuration of the group, shape (dof,)
    q: np.ndarray
    success: bool
    status: str
    #: norm of the twist's translation, metres
    position_error: float
    #: angle of the remaining rotation, rad (0 for a position-only target)
    rotation_error: float


def rotation_error(target_rotation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """log3(R*^T R) (3,): the rotation vector from the wanted rotation R* to R, rad."""
    return pin.log3(target_rotation.T @ rotation)


def solve_ik(
    frames: FrameKinematics,
    position: np.ndarray,
    rotation: np.ndarray | None,
    q0: np.ndarray,
    cfg: IkCfg,
    orientation_weight: float = 1.0,
    secondary: Secondary | None = None,
) -> IkResult:
    """Configuration from q0 putting the end effector at position (and rotation, if given and
    weighted) within the joint limits: steps until the tolerances hold at an admissible
    configuration, else the admissible iterate of least position error (or the last one)."""
    robot = frames.robot
    full = rotation is not None and orientation_weight > 0
    rows = 6 if full else 3
    q = np.clip(np.asarray(q0, dtype=float), robot.lower, robot.upper)
    best: IkResult | None = None
    for iteration in range(cfg.iterations + 1):
        # one forward pass gives both the placement and its Jacobian
        jac, here = frames.local_jacobian(q)
        goal = pin.SE3(rotation if full else here.rotation, np.asarray(position, dtype=float))
        relative = here.actInv(goal)
        err = pin.log6(relative).vector
        pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        reached = pos_err < cfg.position_tol and (not full or rot_err < cfg.rotation_tol)
        push, admissible = (None, True) if secondary is None else secondary(q)
        if admissible and (best is None or pos_err < best.position_error):
            best = IkResult(q.copy(), False, "pose not reached", pos_err, rot_err)
        if reached and admissible:
            return IkResult(q, True, f"reached in {iteration} steps", pos_err, rot_err)
        if iteration == cfg.iterations:
            break
        J = (pin.Jlog6(relative) @ jac)[:rows]
        e = err[:rows]
        if full and orientation_weight != 1.0:
            weights = np.array([1.0, 1.0, 1.0, *(3 * [orientation_weight])])
            e, J = e * weights, J * weights[:, None]
        damped = J @ J.T + cfg.damping * np.eye(rows)
        step = J.T @ np.linalg.solve(damped, e)
        if push is not None:
            step += push - J.T @ np.linalg.solve(damped, J @ push)
        step *= min(1.0, cfg.max_step / max(np.abs(step).max(), 1e-12))
        q = np.clip(q + step, robot.lower, robot.upper)
    if best is None:
        return IkResult(q, False, "no admissible configuration", pos_err, rot_err)
    return best


def roll_twins(robot: RobotSpec, q: np.ndarray) -> list[np.ndarray]:
    """The configurations with q's end-effector pose that a roll-pitch-roll wrist or elbow gives
    for free: for a pitch joint about y between two continuous rolls about x, set along x, the
    pitch negated and both rolls turned by pi (R_x(a) R_y(b) R_x(c) = R_x(a+pi) R_y(-b) R_x(c+pi)).

    Local IK from one seed stays on one side of such a pitch; a twin on the other side can be
    far nearer in joint space to another configuration (the start of a motion). Only twins within
    the joint limits are returned, q itself first.
    """
    joints = list(robot.model.joints)[1:]
    placements = robot.model.jointPlacements
    flips = [
        i
        for i in range(1, len(joints) - 1)
        if joints[i].shortname() == "JointModelRY"
        and joints[i - 1].shortname() == joints[i + 1].shortname() == "JointModelRUBX"
        and all(np.allclose(placements[joints[k].id].translation[1:], 0.0) for k in (i, i + 1))
        and all(np.allclose(placements[joints[k].id].rotation, np.eye(3)) for k in (i, i + 1))
    ]
    twins = [np.asarray(q, dtype=float).copy()]
    for i in flips:
        for twin in list(twins):
            flipped = twin.copy()
            flipped[i] = -flipped[i]
            for roll in (i - 1, i + 1):
                flipped[roll] = (flipped[roll] + 2 * np.pi) % (2 * np.pi) - np.pi
            twins.append(flipped)
    return [t for t in twins if np.all(t >= robot.lower) and np.all(t <= robot.upper)]
