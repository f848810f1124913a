"""The collision constraints (1c) of TrajOpt over a whole trajectory, evaluated and linearised.

Each moving robot sphere keeps d_s from the observed map at every waypoint and at interpolated
configurations between waypoints, and at least half its motion to the neighbouring ones (swept
spheres, so that nothing tunnels through a thin wall). Segments along which a sphere moves far
get more interpolated configurations (up to `max_substeps`), so that d_s is what binds (a
margin fixed while linearising would otherwise demand clearance a long step cannot have, on
Stove 0.094 m in a 0.044 m slot). Links that may collide keep `self_distance` along each
segment, bounded from its two waypoints alone: a contact distance f is 1-Lipschitz in the
relative position of its two points, so along a segment over which that position moves by L it
stays above (f_a + f_b - L) / 2, the segment's clearance bound (its linearisation includes L's).
All configurations are handled at once: one batched kinematics call, one distance-field query,
one self-collision query per evaluation; distances come from the fields' tables except within
`exact_band` of their requirement.

The linearised rows have a fixed pattern, so that one QP serves a whole solve: per segment the
`map_rows` closest of its moving links (one row each: its closest sphere), per waypoint the
`self_rows` closest link pairs, and the step bounds as hard rows. The l1 penalty takes the
largest map violation of each segment and the largest self violation of each waypoint (one slack
each: more slacks make PIQP's stages larger, fewer rows make it faster, measured in the
benchmark notes).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.robot.kinematics import KinematicsBatch
from blind_engine.robot.self_collision import SelfContacts
from blind_engine.robot.vectors import norms
from blind_engine.trajopt.clearance import ClearanceCheck
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.qp import PenaltyRows
from blind_engine.trajopt.result import Stopwatch
from blind_engine.trajopt.rows import (
    Evaluation,
    batch_fields,
    group_rank,
    largest,
    least_slack,
    step_rows,
)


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
        #: the moving spheres grouped by link, and where each link's group starts
        self._by_link = np.argsort(self._moving_link_of, kind="stable")
        self._link_starts = np.searchsorted(
            self._moving_link_of[self._by_link], np.arange(len(self._moving_links))
        )
        self._pair_groups = int(self.self_collision.key_group.max(initial=0)) + 1
        #: the sampled initialisation's validity check
        self.clearance = ClearanceCheck(geometry, self._moving, field)

    def _layout(self, waypoints: KinematicsBatch) -> tuple[np.ndarray, np.ndarray]:
        """Segment and interpolation weight (M,) of the checked configurations, in order along the
        motion: at least `substeps` between waypoints, more where a moving sphere's chord is longer
        than `sweep_step` (at most `max_substeps`), and the goal last."""
        c = self.cfg
        ends = waypoints.centres[:, self._moving]
        chord = norms(np.diff(ends, axis=0)).max(axis=1)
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

    def _env(
        self, batch: KinematicsBatch, near: float, refine: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M, S') of the moving spheres to the map, and its gradient.

        Values at least `near` may be lower bounds: links whose bounding sphere is that far from
        the map (by the field's lower bound) are not looked at sphere by sphere (their gradient
        is left zero). Sphere distances below `refine` (M, S') are exact, the others may be read
        from the field's table (default: all exact).
        """
        s, links = self.kinematics.spheres, self._moving_links
        return self.field.sphere_query(
            batch.link_centres[:, links],
            s.link_radius[links],
            self._moving_link_of,
            batch.centres[:, self._moving],
            s.radius[self._moving],
            near,
            refine,
        )

    def prepare(self, start: np.ndarray, goal: np.ndarray) -> None:
        """Required distances of this problem: d_s, relaxed near an endpoint that is closer.

        A start or goal closer than d_s to the map cannot be moved; the required distance stays
        at the endpoint's own distance for `endpoint_hold_steps`, then rises to d_s over
        `endpoint_relax_steps`. Self contacts: see `_self_segments`.
        """
        c, tol = self.cfg, 0.5 * self.cfg.constraint_tol
        batch = self.kinematics.evaluate(np.array([start, goal]))
        # exact up to d_s + margin, so that the cap never binds a sphere far from the map
        env, _ = self._env(batch, c.safe_distance + c.margin)
        self._end_env = env - tol
        ends = self.self_collision.contacts(batch, np.inf)
        self._self_end = np.full((2, self.self_collision.n_keys), np.inf)
        self._self_end[ends.config, ends.key] = ends.value - tol
        self.clearance.relax(self._end_env, self._self_end)

    def _relaxed(
        self, required: np.ndarray, wanted: float, end: np.ndarray, from_start: np.ndarray
    ) -> np.ndarray:
        """Required distances capped near the start and the goal by their own distances `end`
        (2, ...), held for `endpoint_hold_steps` and then rising by `wanted` over
        `endpoint_relax_steps`: what an endpoint already closer than `wanted` must reach along
        the motion. The hold lets the first and last step slide along a surface (Stove: a torso
        sphere 2 cm from the kitchen, which only moves up and down, could not rise).
        `from_start` (steps) broadcasts against end[0] and `required`."""
        c = self.cfg
        rate = wanted / c.endpoint_relax_steps
        away = np.maximum(from_start - c.endpoint_hold_steps, 0.0)
        back = np.maximum(c.n_steps - from_start - c.endpoint_hold_steps, 0.0)
        return np.minimum(np.minimum(required, end[0] + rate * away), end[1] + rate * back)

    def _env_required(self, batch: KinematicsBatch, from_start: np.ndarray) -> np.ndarray:
        """Required map distance per configuration and moving sphere, (M, S'): d_s, or half the
        sphere's displacement to its neighbouring configurations where that is more, so that by
        the field's 1-Lipschitz bound no sphere touches the map between checked configurations
        (continuous collision checking with swept spheres); capped near an endpoint by the line
        rising from that endpoint's own distance. Demanding d_s plus the half displacement
        (d_s along the whole motion) left 6 of 20 full-world Stove problems unsolved, against
        2 of 20 this way."""
        c = self.cfg
        centres = batch.centres[:, self._moving]
        step = norms(np.diff(centres, axis=0))
        # start and goal are fixed (0); their neighbours cover the motion
        moved = np.zeros((len(step) + 1, step.shape[1]))
        np.maximum(step[:-1], step[1:], out=moved[1:-1])
        swept = np.maximum(c.safe_distance, 0.5 * moved)
        return self._relaxed(swept, c.safe_distance, self._end_env, from_start[:, None])

    def _self_segments(
        self, waypoints: KinematicsBatch
    ) -> tuple[SelfContacts, SelfContacts, np.ndarray, np.ndarray, np.ndarray]:
        """Self contacts along the segments: the keys whose bound may fall within the margin, at
        both ends; their clearance bounds (f_a + f_b - L) / 2 and requirements: self_distance,
        relaxed near an endpoint where the pair is closer (the spheres overlap conservatively at
        some rest poses; the Stove start has an upper arm 3 mm from the torso, which a flat
        allowance of self_distance let the motion cut into), where the bound is the mean of
        f_a and f_b instead (the motion may slide along at the endpoint's distance)."""
        c, sc = self.cfg, self.self_collision
        a, b = sc.sweep(waypoints, c.self_distance + c.margin, c.self_distance + c.exact_band)
        segment, key = a.config, a.key
        moved = norms(b.relative - a.relative)
        required = self._relaxed(
            np.full(len(key), c.self_distance),
            c.self_distance,
            self._self_end[:, key],
            segment + 0.5,
        )
        swept = required >= c.self_distance
        clear = 0.5 * (a.value + b.value - np.where(swept, moved, 0.0))
        return a, b, clear, required, swept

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
        batch = KinematicsBatch(
            *(np.empty((len(seg), *w.shape[1:])) for w in batch_fields(waypoints))
        )
        for whole, w, b in zip(
            batch_fields(batch), batch_fields(waypoints), batch_fields(between), strict=True
        ):
            whole[at_waypoint], whole[inner] = w, b
        t1 = time.perf_counter()
        env_req = self._env_required(batch, seg + alpha)
        env, grad = self._env(batch, float(env_req.max()) + c.margin, env_req + c.exact_band)
        self_a, self_b, self_clear, self_req, self_swept = self._self_segments(waypoints)
        t2 = time.perf_counter()
        watch.fk += t1 - t0
        watch.distance += t2 - t1
        # per segment, the sum of its map_rows largest link violations and of its self_rows
        # largest pair violations (a norm of the violations, so an exact penalty as l1 is, and
        # what the QP's rows model)
        # (maxima over each segment's configurations, then each link's spheres: seg is sorted
        # and holds every segment; 0 where nothing is violated)
        per_segment = np.maximum.reduceat(env_req - env, np.searchsorted(seg, np.arange(c.n_steps)))
        per_link = np.maximum.reduceat(per_segment[:, self._by_link], self._link_starts, axis=1)
        np.maximum(0.0, per_link, out=per_link)
        slf = np.maximum(self_req - self_clear, 0.0)
        per_pair = np.zeros((c.n_steps, self._pair_groups))
        np.maximum.at(per_pair, (self_a.config, self.self_collision.key_group[self_a.key]), slf)
        per_group = np.stack(
            [
                largest(per_link, c.map_rows).sum(axis=1),
                largest(per_pair, c.self_rows).sum(axis=1),
            ],
            axis=1,
        )
        step = np.maximum(np.abs(np.diff(traj, axis=0)).max(axis=1) - c.max_step, 0.0)
        # self contacts count as held within self_tolerance: the spheres are conservative by
        # 1-4 cm, and the body fields' gradients jump at voxel faces
        allowance = max(c.self_tolerance - c.constraint_tol, 0.0)
        worst = max(per_link.max(), step.max(), slf.max(initial=0.0) - allowance)
        return Evaluation(
            batch,
            waypoints,
            seg,
            alpha,
            env,
            grad,
            env_req,
            self_a,
            self_b,
            self_clear,
            self_req,
            self_swept,
            float(per_group.sum()),
            float(step.sum()),
            worst,
        )

    def slots(self, ev: Evaluation) -> tuple[int, int]:
        """Links per segment and self-contact link pairs per segment that have a contact within
        the margin, at most `map_rows` and `self_rows` (at least 1): the pattern the rows of an
        evaluation need."""
        c = self.cfg
        inner = np.zeros(len(ev.seg), dtype=bool)
        inner[1:-1] = True
        m, k = np.nonzero((ev.env - ev.env_req < c.margin) & inner[:, None])
        link = np.unique(ev.seg[m] * len(self._moving_links) + self._moving_link_of[k])
        links = np.bincount(link // len(self._moving_links), minlength=1).max()
        close = ev.self_clear - ev.self_req < c.margin
        group = self.self_collision.key_group[ev.self_a.key[close]]
        pair = np.unique(ev.self_a.config[close] * self._pair_groups + group)
        pairs = np.bincount(pair // self._pair_groups, minlength=1).max()
        return int(np.clip(links, 1, c.map_rows)), int(np.clip(pairs, 1, c.self_rows))

    def rows(
        self,
        traj: np.ndarray,
        ev: Evaluation,
        mu: float,
        watch: Stopwatch,
        slots: tuple[int, int],
    ) -> list[PenaltyRows]:
        """Map, self-collision and step rows linearised at a trajectory, with `slots` links and
        self-contact pairs per segment (see `slots`)."""
        t0 = time.perf_counter()
        env_rows = self._env_rows(traj, ev, mu, slots[0])
        self_rows = self._self_rows(traj, ev, mu, slots[1])
        watch.fk += time.perf_counter() - t0
        return [env_rows, self_rows, step_rows(self.cfg.n_steps, self.robot.dof, self.cfg.max_step)]

    def _env_rows(self, traj: np.ndarray, ev: Evaluation, mu: float, links: int) -> PenaltyRows:
        """value + grad . (q(m) - q0(m)) + s >= required for the `rows_per_link` (configuration,
        sphere) pairs of least slack within the margin of each moving link, for the `links` links
        of least slack of each segment; a link's rows share its slack."""
        c, kin = self.cfg, self.kinematics
        per = c.rows_per_link
        slack = ev.env - ev.env_req
        inner = np.zeros(len(ev.seg), dtype=bool)
        inner[1:-1] = True
        m, k = np.nonzero((slack < c.margin) & inner[:, None])
        link = ev.seg[m] * len(self._moving_links) + self._moving_link_of[k]
        keep = least_slack(slack[m, k], link, per)
        m, k, link = m[keep], k[keep], link[keep]
        rank = group_rank(link)
        best = np.flatnonzero(rank == 0)
        chosen = best[least_slack(slack[m[best], k[best]], ev.seg[m[best]], links)]
        slot = np.full(link.max(initial=-1) + 1, -1)
        slot[link[chosen]] = group_rank(ev.seg[m[chosen]])
        keep = slot[link] >= 0
        m, k, link, rank = m[keep], k[keep], link[keep], rank[keep]
        normal = ev.env_grad[m, k]
        normal /= np.maximum(norms(normal), 1e-12)[:, None]
        grad = kin.normal_rows(ev.batch, m, self._moving[k], normal)
        segment = ev.seg[m]
        row = ((segment * links + slot[link]) * per) + rank
        n, dof = c.n_steps * links * per, self.robot.dof
        alpha = ev.alpha[m][:, None]
        coef = np.zeros((n, 2, dof))
        coef[row, 0], coef[row, 1] = (1 - alpha) * grad, alpha * grad
        lower = np.full(n, -np.inf)
        lower[row] = self._target(ev.env_req[m, k]) - ev.env[m, k]
        lower[row] += np.einsum("kd,kd->k", grad, self.configs(traj, segment, ev.alpha[m]))
        segments = np.repeat(np.arange(c.n_steps), links * per)
        return PenaltyRows(
            waypoint=np.stack([segments, segments + 1], axis=1),
            coef=coef,
            lower=lower,
            upper=np.full(n, np.inf),
            slack=np.arange(n) // per,
            sign=np.ones(n),
            weight=np.full(n // per, mu),
        )

    def _self_rows(self, traj: np.ndarray, ev: Evaluation, mu: float, per: int) -> PenaltyRows:
        """bound + grad_a . (q_t - q0_t) + grad_b . (q_t+1 - q0_t+1) + s >= required for the
        self contact of least slack of each link pair (or arm link and body field) within the
        margin, for the `per` pairs of least slack along each segment t."""
        c, sc = self.cfg, self.self_collision
        slack = ev.self_clear - ev.self_req
        (index,) = np.nonzero(slack < c.margin)
        t = ev.self_a.config[index]
        index = index[
            least_slack(slack[index], t * self._pair_groups + sc.key_group[ev.self_a.key[index]], 1)
        ]
        index = index[least_slack(slack[index], ev.self_a.config[index], per)]
        a = SelfContacts(*(x[index] for x in batch_fields(ev.self_a)))
        b = SelfContacts(*(x[index] for x in batch_fields(ev.self_b)))
        step = b.relative - a.relative
        length = norms(step)[:, None]
        direction = np.where(ev.self_swept[index, None], step / np.maximum(length, 1e-12), 0.0)
        # d|r_b - r_a| / dq: the contacts' rows along the relative motion instead of the normal
        along_a = sc.rows(
            ev.waypoints, dataclasses.replace(a, normal=np.einsum("kab,kb->ka", a.axes, direction))
        )
        along_b = sc.rows(
            ev.waypoints, dataclasses.replace(b, normal=np.einsum("kab,kb->ka", b.axes, direction))
        )
        grad_a = 0.5 * (sc.rows(ev.waypoints, a) + along_a)
        grad_b = 0.5 * (sc.rows(ev.waypoints, b) - along_b)
        t = a.config
        row = t * per + group_rank(t)
        n, dof = c.n_steps * per, self.robot.dof
        coef = np.zeros((n, 2, dof))
        coef[row, 0], coef[row, 1] = grad_a, grad_b
        lower = np.full(n, -np.inf)
        lower[row] = self._target(ev.self_req[index]) - ev.self_clear[index]
        lower[row] += np.einsum("kd,kd->k", grad_a, traj[t]) + np.einsum(
            "kd,kd->k", grad_b, traj[t + 1]
        )
        segments = np.repeat(np.arange(c.n_steps), per)
        return PenaltyRows(
            waypoint=np.stack([segments, segments + 1], axis=1),
            coef=coef,
            lower=lower,
            upper=np.full(n, np.inf),
            slack=np.arange(n),
            sign=np.ones(n),
            weight=np.full(n, mu),
        )

    def _target(self, required: np.ndarray) -> np.ndarray:
        """What a row aims for: half the tolerance inside the required distance, so that
        linearisation error does not leave a result violating by a hair (the body fields'
        gradients jump at voxel faces)."""
        return required + 0.5 * self.cfg.constraint_tol
