"""The collision constraints (1c) of TrajOpt over a whole trajectory, evaluated and linearised.

Each moving robot sphere keeps d_s from the observed map at every waypoint and at interpolated
configurations between waypoints, with a margin of half its motion to the neighbouring ones
(swept spheres, so that nothing tunnels through a thin wall). Segments along which a sphere moves
far get more interpolated configurations, so that the margin stays small however long the step
(a margin fixed while linearising would otherwise demand clearance a long step cannot have,
measured on Stove: 0.094 m in a 0.044 m slot); links that may collide keep
`self_distance` at every waypoint. All configurations are handled at once: one batched
kinematics call, one distance-field query, one self-collision query per evaluation.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.robot.kinematics import KinematicsBatch
from blind_engine.robot.self_collision import SelfContacts
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.qp import PenaltyRows
from blind_engine.trajopt.result import Stopwatch


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Kinematics and constraint values at one trajectory."""

    batch: KinematicsBatch
    #: configuration m interpolates waypoints seg[m] and seg[m] + 1 with weight alpha[m], (M,)
    seg: np.ndarray
    alpha: np.ndarray
    #: signed distance of each moving sphere to the map at each checked configuration, (M, S')
    env: np.ndarray
    env_grad: np.ndarray
    #: distance each moving sphere must keep at each configuration, (M, S')
    env_req: np.ndarray
    #: self-collision contacts at the waypoints, and their required distances
    contacts: SelfContacts
    self_req: np.ndarray
    #: violation sums (collision m, steps rad) and the largest violation
    collision_sum: float
    step_sum: float
    worst: float


def _fields(record: KinematicsBatch | SelfContacts) -> tuple[np.ndarray, ...]:
    """The arrays of a batch record, in field order, without copying them."""
    return tuple(getattr(record, f.name) for f in dataclasses.fields(record))


class TrajectoryConstraints:
    """Collision, self-collision and step constraints of one robot, map and discretisation."""

    def __init__(self, geometry: RobotGeometry, field: DistanceField, cfg: TrajOptCfg) -> None:
        if geometry.spheres != cfg.spheres:
            raise ValueError(
                f"the robot's geometry was built for {geometry.spheres}, the settings ask for "
                f"{cfg.spheres}"
            )
        self.robot, self.field, self.cfg = geometry.robot, field, cfg
        self.kinematics, self.self_collision = geometry.kinematics, geometry.self_collision
        #: spheres that move with the group (the base's cannot avoid anything)
        self._moving = np.flatnonzero(self.kinematics.spheres.joint > 0)
        self._moving_links, self._moving_link_of = np.unique(
            self.kinematics.spheres.link[self._moving], return_inverse=True
        )

    def _layout(self, waypoints: KinematicsBatch) -> tuple[np.ndarray, np.ndarray]:
        """Segment and interpolation weight (M,) of the checked configurations, in order along the
        motion: at least `substeps` between waypoints, more where a moving sphere's chord is longer
        than `sweep_step` (at most `max_substeps`), and the goal last."""
        c = self.cfg
        ends = waypoints.centres[:, self._moving]
        chord = np.linalg.norm(np.diff(ends, axis=0), axis=2).max(axis=1)
        n = np.clip(np.ceil(chord / c.sweep_step).astype(int) - 1, c.substeps, c.max_substeps) + 1
        seg = np.append(np.repeat(np.arange(c.n_steps), n), c.n_steps - 1)
        first = np.cumsum(n) - n
        alpha = (np.arange(len(seg) - 1) - np.repeat(first, n)) / np.repeat(n, n)
        return seg, np.append(alpha, 1.0)

    @staticmethod
    def configs(traj: np.ndarray, seg: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """Configurations (M, dof) interpolating waypoints seg and seg + 1 with weights alpha."""
        a = alpha[:, None]
        return (1 - a) * traj[seg] + a * traj[seg + 1]

    def _env(self, batch: KinematicsBatch, near: float) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M, S') of the moving spheres to the map, and its gradient.

        Values at least `near` may be lower bounds: links whose bounding sphere is that far from
        the map are not looked at sphere by sphere (their gradient is left zero).
        """
        s = self.kinematics.spheres
        links, radius = self._moving_links, s.link_radius[self._moving_links]
        hub = self.field.query(batch.link_centres[:, links], near + radius.max())[0] - radius
        value = hub[:, self._moving_link_of]
        grad = np.zeros((*value.shape, 3))
        m, k = np.nonzero(value < near)
        if len(m):
            sphere = self._moving[k]
            v, g = self.field.query(batch.centres[m, sphere], near + s.radius[sphere].max())
            value[m, k], grad[m, k] = v - s.radius[sphere], g
        return value, grad

    def prepare(self, start: np.ndarray, goal: np.ndarray) -> None:
        """Required distances of this problem: d_s, relaxed near an endpoint that is closer.

        A start or goal closer than d_s to the map cannot be moved; the required distance stays
        at the endpoint's own distance for `endpoint_hold_steps`, then rises to d_s over
        `endpoint_relax_steps`. Self contacts: see `_self_required`.
        """
        c, tol = self.cfg, 0.5 * self.cfg.constraint_tol
        batch = self.kinematics.evaluate(np.array([start, goal]))
        # exact up to d_s + margin, so that the cap never binds a sphere far from the map
        env, _ = self._env(batch, c.safe_distance + c.margin)
        self._end_env = env - tol
        ends = self.self_collision.contacts(batch, np.inf)
        self._self_end = np.full((2, self.self_collision.n_keys), np.inf)
        self._self_end[ends.config, ends.key] = ends.value - tol

    def _relaxed(self, wanted: float, end: np.ndarray, from_start: np.ndarray) -> np.ndarray:
        """A required distance `wanted`, capped near the start and the goal by their own
        distances `end` (2, ...) held for `endpoint_hold_steps`, then rising to `wanted` over
        `endpoint_relax_steps`: what an endpoint already closer than `wanted` must reach along
        the motion. The hold lets the first and last step slide along a surface (Stove: a torso
        sphere 2 cm from the kitchen, which only moves up and down, could not rise).
        `from_start` (steps) broadcasts against end[0]."""
        c = self.cfg
        rate = wanted / c.endpoint_relax_steps
        away = np.maximum(from_start - c.endpoint_hold_steps, 0.0)
        back = np.maximum(c.n_steps - from_start - c.endpoint_hold_steps, 0.0)
        return np.minimum(np.minimum(wanted, end[0] + rate * away), end[1] + rate * back)

    def _env_required(self, batch: KinematicsBatch, from_start: np.ndarray) -> np.ndarray:
        """Required map distance per configuration and moving sphere, (M, S'): d_s grown by half
        the sphere's displacement to its neighbouring configurations, so that by the field's
        1-Lipschitz bound the sphere keeps d_s along the whole motion between checked
        configurations, not only at them (continuous collision checking with swept spheres);
        capped near an endpoint by the line rising from that endpoint's own distance."""
        c = self.cfg
        centres = batch.centres[:, self._moving]
        step = np.linalg.norm(np.diff(centres, axis=0), axis=2)
        moved = np.maximum(np.pad(step, ((1, 0), (0, 0))), np.pad(step, ((0, 1), (0, 0))))
        moved[[0, -1]] = 0.0  # start and goal are fixed; their neighbours cover the motion
        swept = c.safe_distance + 0.5 * moved
        return np.minimum(swept, self._relaxed(c.safe_distance, self._end_env, from_start[:, None]))

    def _self_required(self, key: np.ndarray, from_start: np.ndarray) -> np.ndarray:
        """Required distance of self contacts (K,) at `from_start` steps along the motion:
        self_distance, relaxed like the map's near an endpoint where the pair is closer (the
        spheres overlap conservatively at some rest poses; the Stove start has an upper arm 3 mm
        from the torso, which a flat allowance of self_distance let the motion cut into)."""
        return self._relaxed(self.cfg.self_distance, self._self_end[:, key], from_start)

    def evaluate(self, traj: np.ndarray, watch: Stopwatch | None = None) -> Evaluation:
        """Distances, required distances and violations at a trajectory (T+1, dof); the time it
        takes is added to `watch`."""
        watch = watch or Stopwatch()
        c = self.cfg
        t0 = time.perf_counter()
        waypoints = self.kinematics.evaluate(traj)
        seg, alpha = self._layout(waypoints)
        inner = np.flatnonzero(alpha > 0)
        between = self.kinematics.evaluate(self.configs(traj, seg[inner], alpha[inner]))
        at_waypoint = np.flatnonzero(alpha == 0)
        at_waypoint = np.append(at_waypoint, len(seg) - 1)
        batch = KinematicsBatch(*(np.empty((len(seg), *w.shape[1:])) for w in _fields(waypoints)))
        for whole, w, b in zip(_fields(batch), _fields(waypoints), _fields(between), strict=True):
            whole[at_waypoint], whole[inner] = w, b
        t1 = time.perf_counter()
        from_start = seg + alpha
        env_req = self._env_required(batch, from_start)
        env, grad = self._env(batch, float(env_req.max()) + c.margin)
        # self contacts at every checked configuration, as the map's: a finger swept 2.5 cm
        # through the base between two waypoints that each kept self_distance (Stove)
        contacts = self.self_collision.contacts(batch, c.self_distance + c.margin)
        self_req = self._self_required(contacts.key, from_start[contacts.config])
        t2 = time.perf_counter()
        watch.fk += t1 - t0
        watch.distance += t2 - t1
        # l1 over (segment, link) groups of the largest violation in each: one slack per group
        groups = len(self._moving_links) + 1
        per_group = np.zeros((c.n_steps, groups))
        np.maximum.at(
            per_group,
            (seg[:, None], self._moving_link_of[None, :]),
            np.maximum(env_req - env, 0.0),
        )
        slf = np.maximum(self_req - contacts.value, 0.0)
        np.maximum.at(per_group, (seg[contacts.config], groups - 1), slf)
        step = np.maximum(np.abs(np.diff(traj, axis=0)).max(axis=1) - c.max_step, 0.0)
        # self contacts count as held within self_tolerance: the spheres are conservative by
        # 1-4 cm, and the body fields' gradients jump at voxel faces
        allowance = max(c.self_tolerance - c.constraint_tol, 0.0)
        worst = max(per_group[:, :-1].max(), step.max(), slf.max(initial=0.0) - allowance)
        return Evaluation(
            batch,
            seg,
            alpha,
            env,
            grad,
            env_req,
            contacts,
            self_req,
            float(per_group.sum()),
            float(step.sum()),
            worst,
        )

    def rows(
        self, traj: np.ndarray, ev: Evaluation, mu: float, watch: Stopwatch
    ) -> list[PenaltyRows]:
        """Collision, self-collision and step rows linearised at a trajectory."""
        kin = self.kinematics
        configs = self.configs(traj, ev.seg, ev.alpha)
        t0 = time.perf_counter()
        inner = np.zeros(len(configs), dtype=bool)
        inner[1:-1] = True
        m, k = self._closest_rows(ev, inner)
        normal = ev.env_grad[m, k]
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        env_rows = kin.normal_rows(ev.batch, m, self._moving[k], normal)
        keep = self._closest_self_rows(ev, inner)
        sc = SelfContacts(*(a[keep] for a in _fields(ev.contacts)))
        self_rows = self.self_collision.rows(ev.batch, sc)
        watch.fk += time.perf_counter() - t0
        groups = len(self._moving_links) + 1
        rows = self._distance_rows(
            np.concatenate([m, sc.config]),
            np.concatenate([self._moving_link_of[k], np.full(len(sc.config), groups - 1)]),
            groups,
            np.concatenate([env_rows, self_rows]),
            np.concatenate([ev.env[m, k], sc.value]),
            np.concatenate([ev.env_req[m, k], ev.self_req[keep]]),
            configs,
            ev,
            mu,
        )
        return [rows, self._step_rows(mu)]

    def _closest_rows(self, ev: Evaluation, inner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(configuration, moving sphere) pairs to linearise: within the margin of their required
        distance, and among the `rows_per_link` with the least slack of their link there."""
        slack = ev.env - ev.env_req
        m, k = np.nonzero((slack < self.cfg.margin) & inner[:, None])
        keep = _least_slack(slack[m, k], (m, self._moving_link_of[k]), self.cfg.rows_per_link)
        return m[keep], k[keep]

    def _closest_self_rows(self, ev: Evaluation, inner: np.ndarray) -> np.ndarray:
        """Indices of the self contacts to linearise: within the margin of their required
        distance, and per segment and link pair the one with the least slack (all checked
        configurations' rows made the Box QPs ~60% slower; a segment's pair shares one slack)."""
        sc = ev.contacts
        slack = sc.value - ev.self_req
        (index,) = np.nonzero(inner[sc.config] & (slack < self.cfg.margin))
        return index[_least_slack(slack[index], (ev.seg[sc.config[index]], sc.key[index]), 1)]

    def _distance_rows(
        self,
        m: np.ndarray,
        group: np.ndarray,
        groups: int,
        grad: np.ndarray,
        value: np.ndarray,
        required: np.ndarray,
        configs: np.ndarray,
        ev: Evaluation,
        mu: float,
    ) -> PenaltyRows:
        """value + grad . (q(m) - q0(m)) + s >= required, one row per contact; the rows of one
        segment and link (self contacts: one segment) share a slack, which keeps PIQP's
        multistage blocks small (one slack per row is ~3x slower)."""
        seg, alpha = ev.seg[m], ev.alpha[m][:, None]
        coef = np.stack([(1 - alpha) * grad, alpha * grad], axis=1)
        n = len(m)
        # aim half the tolerance inside, so that linearisation error does not leave a result
        # violating by a hair (the body fields' gradients jump at voxel faces)
        target = required + 0.5 * self.cfg.constraint_tol
        lower = target - value + np.einsum("kd,kd->k", grad, configs[m])
        return PenaltyRows(
            waypoint=np.stack([seg, seg + 1], axis=1),
            coef=coef,
            lower=lower,
            upper=np.full(n, np.inf),
            slack=seg * groups + group,
            sign=np.ones(n),
            weight=np.full(self.cfg.n_steps * groups, mu),
        )

    def _step_rows(self, mu: float) -> PenaltyRows:
        """-max_step <= q_{t+1} - q_t <= max_step per joint, one shared slack per step."""
        T, dof, ms = self.cfg.n_steps, self.robot.dof, self.cfg.max_step
        t = np.repeat(np.arange(T), dof)
        eye = np.tile(np.eye(dof), (T, 1))
        coef = np.stack([-eye, eye], axis=1)
        both = np.concatenate
        n = T * dof
        return PenaltyRows(
            waypoint=both([np.stack([t, t + 1], 1)] * 2),
            coef=both([coef, coef]),
            lower=both([np.full(n, -np.inf), np.full(n, -ms)]),
            upper=both([np.full(n, ms), np.full(n, np.inf)]),
            slack=both([t, t]),
            sign=both([-np.ones(n), np.ones(n)]),
            weight=np.full(T, mu),
        )


def _least_slack(slack: np.ndarray, group: tuple[np.ndarray, np.ndarray], count: int) -> np.ndarray:
    """Indices of the `count` entries with the least slack in each group (given by two integer
    keys per entry), ordered by group and then slack."""
    order = np.lexsort((slack, group[1], group[0]))
    a, b = group[0][order], group[1][order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    start = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
    return order[np.arange(len(order)) - start < count]
