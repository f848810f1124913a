"""The Cartesian planner of the [9]-extension baselines: a guidance path followed by sequential
collision-aware IK from waypoint to waypoint on the observed map, densely interpolated.

IK is damped least squares on the end-effector position (and orientation when the node has
one and a weight is given), with the robot's spheres pushed out of the observed obstacles in the
null space of the pose task. Unknown space is free to this planner, as to TrajOpt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.blind import Motion
from blind_engine.distance_field import DistanceField
from blind_engine.experience_graph import TaskModel
from blind_engine.kinematics import SphereKinematics


@dataclass(frozen=True)
class CartesianCfg:
    """Damped-least-squares IK and interpolation settings."""

    #: damping lambda of (J J^T + lambda^2 I)^-1, metres
    damping: float = 0.05
    #: largest joint change per IK iteration, rad (m for the torso)
    max_step: float = 0.2
    #: IK iterations per waypoint
    iterations: int = 60
    #: position error counted as reaching the waypoint, metres
    tolerance: float = 0.01
    #: clearance the null-space push keeps from observed obstacles, metres
    safe_distance: float = 0.03
    #: gain of the null-space push, rad per metre of missing clearance
    push_gain: float = 5.0
    #: gain of the null-space pull towards a reference posture (the node's configuration on the
    #: graph, the start-to-goal blend on the grid), per iteration
    posture_gain: float = 0.2
    #: weight of the orientation error against the position error (0: position only)
    orientation_weight: float = 0.0
    #: largest joint change between consecutive waypoints of the output, rad (m for the torso)
    interpolation_step: float = 0.05


class CartesianPlanner:
    """Follows guidance paths by IK hops; the last hop goes to the goal configuration itself."""

    def __init__(
        self,
        kinematics: SphereKinematics,
        field: DistanceField,
        lower: np.ndarray,
        upper: np.ndarray,
        cfg: CartesianCfg | None = None,
    ) -> None:
        self.kin, self.field, self.lower, self.upper = kinematics, field, lower, upper
        self.cfg = cfg or CartesianCfg()

    def ik(
        self,
        q0: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray | None,
        posture: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """Configuration from q0 putting the end effector at position (rotation), drawn towards
        posture (8,) in the null space when given: (q, position error m)."""
        c = self.cfg
        q = q0.copy()
        radius = self.kin.spheres.radius
        best_q, best_err = q.copy(), np.inf
        # farther than this, the field's lower bound decides every comparison below
        near = c.safe_distance + float(radius.max())
        for _ in range(c.iterations):
            batch = self.kin.evaluate(q[None])
            sd, grad = self.field.query(batch.centres[0], near)
            gap = sd - radius
            clear = float(gap.min())
            p, R, jac = self.kin.ee_pose(q)
            e = position - p
            J = jac[:3]
            if rotation is not None and c.orientation_weight > 0:
                w = 0.5 * (
                    np.cross(R[:, 0], rotation[:, 0])
                    + np.cross(R[:, 1], rotation[:, 1])
                    + np.cross(R[:, 2], rotation[:, 2])
                )
                e = np.concatenate([e, c.orientation_weight * w])
                J = np.vstack([J, c.orientation_weight * jac[3:]])
            err = float(np.linalg.norm(e[:3]))
            if err < best_err and clear >= 0:
                best_q, best_err = q.copy(), err
            if err < c.tolerance and clear >= c.safe_distance:
                break
            pinv = J.T @ np.linalg.inv(J @ J.T + c.damping**2 * np.eye(len(e)))
            dq = pinv @ e
            null = np.eye(len(q)) - pinv @ J
            if posture is not None:
                dq += null @ (c.posture_gain * (posture - q))
            close = np.flatnonzero(gap < c.safe_distance)
            if len(close):
                jp = self.kin.point_jacobians(batch, np.zeros(len(close), dtype=int), close)
                missing = c.safe_distance - gap[close]
                push = np.einsum("k,ka,kad->d", c.push_gain * missing, grad[close], jp)
                dq += null @ push
            scale = max(1.0, np.abs(dq).max() / c.max_step)
            q = np.clip(q + dq / scale, self.lower, self.upper)
        if not np.isfinite(best_err):
            best_q = q
            best_err = float(np.linalg.norm(position - self.kin.ee_pose(q)[0]))
        return best_q, best_err

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """IK hop to each interior node of the path in turn, then to the goal configuration."""
        if model.configs is None:
            raise ValueError(
                "the Cartesian planner needs the model's start and goal configurations"
            )
        q_start, q_goal = model.configs[model.start], model.configs[model.goal]
        q = q_start.copy()
        hops, met = [q[None]], []
        for k, node in enumerate(path[1:-1], start=1):
            rotation = None if model.rotations is None else model.rotations[node]
            posture = model.configs[node]
            if not np.all(np.isfinite(posture)):
                s = k / (len(path) - 1)
                posture = (1 - s) * q_start + s * q_goal
            q_next, err = self.ik(q, model.positions[node], rotation, posture)
            met.append(err <= self.cfg.tolerance)
            hops.append(self._interpolate(q, q_next))
            q = q_next
        hops.append(self._interpolate(q, q_goal))
        lengths = [len(h) for h in hops[1:]]
        ends = np.cumsum(lengths)
        steps = tuple(
            (int(a), int(b)) for a, b in zip(np.concatenate([[0], ends[:-1]]), ends, strict=True)
        )
        trajectory = np.vstack(hops)
        positions = np.array([self.kin.ee_pose(qt)[0] for qt in trajectory])
        n_met = sum(met)
        return Motion(
            success=all(met),
            status=f"IK reached {n_met} of {len(met)} waypoints",
            trajectory=trajectory,
            segment_steps=steps,
            ee_positions=positions,
            targets_met=tuple(bool(m) for m in met),
        )

    def _interpolate(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Waypoints after a up to and including b, no joint moving more than the step."""
        n = max(1, int(np.ceil(np.abs(b - a).max() / self.cfg.interpolation_step)))
        s = np.arange(1, n + 1)[:, None] / n
        return a + s * (b - a)
