"""The Cartesian planner of the [9]-extension baselines: a guidance path followed by sequential
collision-aware IK from waypoint to waypoint on the observed map, densely interpolated.

IK is the damped least squares of `blind_engine.robot.ik` on the end-effector position (and
orientation when the node has one and a weight is given), with the robot's spheres pushed out of
the observed obstacles and pulled towards the node's posture in the null space of the pose task.
Unknown space is free to this planner, as to TrajOpt.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from blind_engine.loop.episode import Motion
from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import IkCfg, IkResult, solve_ik
from blind_engine.robot.kinematics import SphereKinematics
from blind_engine.task.model import TaskModel


@dataclass(frozen=True)
class CartesianCfg:
    """IK and interpolation settings of the Cartesian planner."""

    #: the damped-least-squares IK of each hop (tolerance: a waypoint counts as reached within
    #: 1 cm)
    ik: IkCfg = field(
        default_factory=lambda: IkCfg(position_tol=0.01, iterations=60, damping=0.05**2)
    )
    #: clearance the null-space push keeps from observed obstacles, metres; an IK answer must
    #: keep it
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
        frames: FrameKinematics,
        field: DistanceField,
        cfg: CartesianCfg | None = None,
    ) -> None:
        self.kin, self.frames, self.field = kinematics, frames, field
        self.cfg = cfg or CartesianCfg()

    def ik(
        self, q0: np.ndarray, position: np.ndarray, rotation: np.ndarray | None, posture: np.ndarray
    ) -> IkResult:
        """IK from q0 to the position (rotation) with, in the pose task's null space, a pull
        towards posture (8,) and a push of the robot's spheres away from observed obstacles."""
        c = self.cfg
        radius = self.kin.spheres.radius
        # farther than this, the field's lower bound decides every comparison below
        near = c.safe_distance + float(radius.max())

        def secondary(q: np.ndarray) -> tuple[np.ndarray, bool]:
            batch = self.kin.evaluate(q[None])
            sd, grad = self.field.query(batch.centres[0], near)
            gap = sd - radius
            push = c.posture_gain * (posture - q)
            close = np.flatnonzero(gap < c.safe_distance)
            if len(close):
                jp = self.kin.point_jacobians(batch, np.zeros(len(close), dtype=int), close)
                missing = c.safe_distance - gap[close]
                push = push + np.einsum("k,ka,kad->d", c.push_gain * missing, grad[close], jp)
            return push, bool(gap.min() >= c.safe_distance)

        return solve_ik(self.frames, position, rotation, q0, c.ik, c.orientation_weight, secondary)

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """IK hop to each interior node of the path in turn, then to the goal configuration."""
        q_start, q_goal = model.configs[model.start], model.configs[model.goal]
        q = q_start.copy()
        hops, met = [q[None]], []
        for k, node in enumerate(path[1:-1], start=1):
            rotation = None if model.rotations is None else model.rotations[node]
            posture = model.configs[node]
            if not np.all(np.isfinite(posture)):
                s = k / (len(path) - 1)
                posture = (1 - s) * q_start + s * q_goal
            result = self.ik(q, model.positions[node], rotation, posture)
            met.append(result.position_error <= self.cfg.ik.position_tol)
            hops.append(self._interpolate(q, result.q))
            q = result.q
        hops.append(self._interpolate(q, q_goal))
        lengths = [len(h) for h in hops[1:]]
        ends = np.cumsum(lengths)
        steps = tuple(
            (int(a), int(b)) for a, b in zip(np.concatenate([[0], ends[:-1]]), ends, strict=True)
        )
        trajectory = np.vstack(hops)
        positions = self.frames.poses(trajectory)[:, :3, 3]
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
