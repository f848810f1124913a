"""TrajOpt on PIQP: sequential convex optimisation of a joint-space trajectory (Schulman et al.).

Formulation (1) of the paper without the pose terms: smoothness cost (1a), fixed start and goal
(1b), signed distance of every robot sphere to the observed occupied voxels at least d_s (1c) at
every waypoint and at interpolated configurations between waypoints (so that nothing tunnels
through a thin wall), self-collision of non-adjacent links, joint limits and a bound on each
joint's step. Nonconvex constraints enter each QP linearised, as l1 penalties with slacks; a
trust region follows the ratio of true to model improvement, and the penalty grows until the
constraints hold.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from blind_engine.distance_field import DistanceField
from blind_engine.kinematics import KinematicsBatch, SphereCfg, SphereKinematics
from blind_engine.qp import PenaltyRows, TrajectoryQP, smoothness
from blind_engine.robot_model import RobotSpec
from blind_engine.self_collision import SelfCollision, SelfContacts


@dataclass(frozen=True)
class TrajOptCfg:
    """Discretisation, constraint and SQP settings of TrajOpt."""

    #: number of steps T; the trajectory has T + 1 waypoints
    n_steps: int = 40
    #: safe distance d_s to observed obstacles, metres
    safe_distance: float = 0.03
    #: distance kept between links that may collide, metres (their spheres are conservative)
    self_distance: float = 0.01
    #: pairs closer than the required distance plus this margin are linearised, metres
    margin: float = 0.05
    #: interpolated configurations checked between consecutive waypoints
    substeps: int = 2
    #: largest step of any joint between consecutive waypoints, rad (m for the torso)
    max_step: float = 0.25
    #: initial, smallest and largest half-width of the trust region, rad (m for the torso)
    trust_init: float = 0.3
    trust_min: float = 1e-4
    trust_max: float = 1.0
    #: trust-region factors after a rejected and an accepted step
    trust_shrink: float = 0.3
    trust_expand: float = 1.5
    #: a step is accepted when true / model improvement of the merit exceeds this
    improve_ratio: float = 0.2
    #: initial l1 penalty weight, its growth factor and its cap (per metre or radian)
    penalty_init: float = 10.0
    penalty_factor: float = 10.0
    penalty_max: float = 1e4
    #: cap on linearisations (SQP iterations) over all penalty rounds
    max_iterations: int = 60
    #: a linearisation has converged when the model improves the merit by less than this
    min_improvement: float = 1e-5
    #: violation of d_s (m) or of the step bound (rad) still counted as satisfied
    constraint_tol: float = 1e-3
    #: PIQP's absolute and relative tolerances; looser ones (1e-6) save a few PIQP iterations
    #: but make the SQP wander (measured on the wall test: no convergence)
    qp_tolerance: float = 1e-8
    #: how the robot's primitives are covered by spheres
    spheres: SphereCfg = field(default_factory=SphereCfg)

    def __post_init__(self) -> None:
        if self.n_steps < 2 or self.substeps < 0:
            raise ValueError(
                f"need n_steps >= 2, substeps >= 0; got {self.n_steps}, {self.substeps}"
            )
        if not 0 < self.trust_min <= self.trust_init <= self.trust_max:
            raise ValueError(
                f"need 0 < trust_min <= trust_init <= trust_max, got "
                f"{self.trust_min}, {self.trust_init}, {self.trust_max}"
            )


@dataclass(frozen=True)
class Profile:
    """Where the solve time went, seconds."""

    #: kinematics: sphere centres and Jacobian rows
    fk: float
    #: distance-field and sphere-pair distance queries
    distance: float
    #: QP assembly, PIQP set-up and solves
    qp: float
    #: the rest (bookkeeping, pose terms)
    other: float


@dataclass(frozen=True, eq=False)
class TrajOptResult:
    """Outcome of one TrajOpt solve."""

    #: waypoints q_0..q_T, shape (T+1, dof)
    trajectory: np.ndarray
    #: constraints hold within constraint_tol (pose targets may still be unmet)
    success: bool
    #: why the optimisation stopped
    status: str
    #: SQP iterations (linearisations)
    iterations: int
    #: wall time, seconds
    solve_time: float
    #: largest violation of d_s (m) or of the step bound (rad); 0 when all hold
    max_violation: float
    #: per pose target, whether it was met within tolerance (empty for plain TrajOpt)
    targets_met: tuple[bool, ...]
    #: joint-space path length: sum of the norms of the steps, rad
    path_length: float
    #: smoothness cost (1a)
    cost: float
    #: PIQP solves, including those of rejected trust-region steps
    qp_solves: int
    #: time spent per part
    profile: Profile


class Term(Protocol):
    """An extra penalised term of the merit, e.g. the pose constraints (1d) of Guided TrajOpt."""

    def penalty(self, trajectory: np.ndarray, mu: float) -> float:
        """Weighted l1 violation of the term at a trajectory, given the collision penalty mu."""

    def rows(self, trajectory: np.ndarray, mu: float) -> PenaltyRows:
        """The term linearised at a trajectory."""

    def satisfied(self, trajectory: np.ndarray) -> bool:
        """Whether the term holds within its tolerance (if not, the penalty keeps growing)."""


@dataclass(frozen=True, eq=False)
class _Evaluation:
    """Kinematics and constraint values at one trajectory."""

    batch: KinematicsBatch
    #: signed distance of each moving sphere to the map at each checked configuration, (M, S')
    env: np.ndarray
    env_grad: np.ndarray
    #: distance each moving sphere must keep at each configuration, (M, S')
    env_req: np.ndarray
    #: self-collision contacts at the waypoints, and their required distances
    contacts: SelfContacts
    self_req: np.ndarray
    #: violation sums (collision m, steps rad), largest violation, penalty of extra terms
    collision_sum: float
    step_sum: float
    worst: float
    extra: float


@functools.lru_cache(maxsize=8)
def robot_geometry(robot: RobotSpec, spheres: SphereCfg) -> tuple[SphereKinematics, SelfCollision]:
    """Sphere kinematics and self-collision model of a robot, built once per robot and covering."""
    kinematics = SphereKinematics(robot, spheres)
    return kinematics, SelfCollision(kinematics)


def _fields(record: KinematicsBatch | SelfContacts) -> tuple[np.ndarray, ...]:
    """The arrays of a batch record, in field order, without copying them."""
    return tuple(getattr(record, f.name) for f in dataclasses.fields(record))


def random_initial_trajectory(
    start: np.ndarray,
    goal: np.ndarray,
    n_steps: int,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Start to a uniform random via-point at the middle step to goal, straight in joint space."""
    via = rng.uniform(lower, upper)
    half = n_steps // 2
    first = np.linspace(start, via, half + 1)
    second = np.linspace(via, goal, n_steps - half + 1)
    return np.vstack([first, second[1:]])


class TrajOpt:
    """Plain TrajOpt on the observed map: formulation (1) without the pose terms (1d)."""

    def __init__(self, robot: RobotSpec, field: DistanceField, cfg: TrajOptCfg | None = None):
        self.robot, self.field = robot, field
        self.cfg = cfg or TrajOptCfg()
        self.kinematics, self.self_collision = robot_geometry(robot, self.cfg.spheres)
        c = self.cfg
        alpha = np.arange(c.substeps + 1) / (c.substeps + 1)
        #: configuration m interpolates waypoints seg[m] and seg[m] + 1 with weight alpha[m]
        self._seg = np.append(np.repeat(np.arange(c.n_steps), c.substeps + 1), c.n_steps - 1)
        self._alpha = np.append(np.tile(alpha, c.n_steps), 1.0)
        #: time of each configuration in steps from the start and from the goal
        self._from_start = self._seg + self._alpha
        self._from_goal = c.n_steps - self._from_start
        #: spheres that move with the group (the base's cannot avoid anything)
        self._moving = np.flatnonzero(self.kinematics.spheres.joint > 0)
        self._moving_links, self._moving_link_of = np.unique(
            self.kinematics.spheres.link[self._moving], return_inverse=True
        )
        self._times = {"fk": 0.0, "distance": 0.0, "qp": 0.0}
        eps = c.qp_tolerance
        self._qp_settings = {
            "eps_abs": eps,
            "eps_rel": eps,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": eps,
        }

    def solve(
        self, start: np.ndarray, goal: np.ndarray, init: np.ndarray | None = None
    ) -> TrajOptResult:
        """Optimise from a straight joint-space line (or `init`, (T+1, dof)) to a trajectory."""
        return self._optimise(start, goal, init, ())

    def _configs(self, traj: np.ndarray) -> np.ndarray:
        """Waypoints and interpolated configurations (M, dof), in order along the motion."""
        a = self._alpha[:, None]
        return (1 - a) * traj[self._seg] + a * traj[self._seg + 1]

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

    def _prepare(self, start: np.ndarray, goal: np.ndarray) -> None:
        """Required distances of this problem: d_s, relaxed near an endpoint that is closer.

        A start or goal closer than d_s to the map cannot be moved; the required distance rises
        from the endpoint's own distance by d_s per step away from it. Self contacts: see
        `_self_required`.
        """
        c, tol = self.cfg, 0.5 * self.cfg.constraint_tol
        batch = self.kinematics.evaluate(np.array([start, goal]))
        env, _ = self._env(batch, c.safe_distance + tol)
        ramp_s, ramp_g = self._from_start[:, None], self._from_goal[:, None]
        self._env_req = np.minimum.reduce(
            [
                np.full((len(self._seg), len(self._moving)), c.safe_distance),
                env[0] - tol + c.safe_distance * ramp_s,
                env[1] - tol + c.safe_distance * ramp_g,
            ]
        )
        ends = self.self_collision.contacts(batch, np.inf)
        self._self_end = np.full((2, self.self_collision.n_keys), np.inf)
        self._self_end[ends.config, ends.key] = ends.value - tol

    def _swept_required(self, batch: KinematicsBatch) -> np.ndarray:
        """Required map distance per configuration and moving sphere, (M, S'), grown by half the
        sphere's displacement to its neighbouring configurations: by the field's 1-Lipschitz
        bound the sphere then keeps d_s along the whole motion between checked configurations,
        not only at them (continuous collision checking with swept spheres)."""
        centres = batch.centres[:, self._moving]
        step = np.linalg.norm(np.diff(centres, axis=0), axis=2)
        moved = np.maximum(np.pad(step, ((1, 0), (0, 0))), np.pad(step, ((0, 1), (0, 0))))
        relaxed = self._env_req < self.cfg.safe_distance
        return self._env_req + np.where(relaxed, 0.0, 0.5 * moved)

    def _self_required(self, key: np.ndarray) -> np.ndarray:
        """Required distance of self contacts: self_distance, or less for a pair that is closer
        at the start or goal (the spheres overlap conservatively at some rest poses), which
        must then not get closer anywhere along the motion."""
        return np.minimum(self._self_end[:, key].min(axis=0), self.cfg.self_distance)

    def _evaluate(self, traj: np.ndarray, terms: Sequence[Term], mu: float) -> _Evaluation:
        c = self.cfg
        t0 = time.perf_counter()
        batch = self.kinematics.evaluate(self._configs(traj))
        t1 = time.perf_counter()
        env_req = self._swept_required(batch)
        env, grad = self._env(batch, float(env_req.max()) + c.margin)
        every = c.substeps + 1
        waypoints = KinematicsBatch(*(a[::every] for a in _fields(batch)))
        contacts = self.self_collision.contacts(waypoints, c.self_distance + c.margin)
        contacts = dataclasses.replace(contacts, config=contacts.config * every)
        self_req = self._self_required(contacts.key)
        t2 = time.perf_counter()
        self._times["fk"] += t1 - t0
        self._times["distance"] += t2 - t1
        # l1 over segments of the largest violation in each (one slack per segment in the QP)
        per_segment = np.zeros(c.n_steps)
        np.maximum.at(per_segment, self._seg, np.maximum(env_req - env, 0.0).max(axis=1))
        slf = np.maximum(self_req - contacts.value, 0.0)
        np.maximum.at(per_segment, self._seg[contacts.config], slf)
        step = np.maximum(np.abs(np.diff(traj, axis=0)).max(axis=1) - c.max_step, 0.0)
        worst = max(per_segment.max(), step.max())
        extra = sum(term.penalty(traj, mu) for term in terms)
        return _Evaluation(
            batch,
            env,
            grad,
            env_req,
            contacts,
            self_req,
            float(per_segment.sum()),
            float(step.sum()),
            worst,
            extra,
        )

    def _merit(self, traj: np.ndarray, ev: _Evaluation, mu: float) -> float:
        return smoothness(traj) + mu * (ev.collision_sum + ev.step_sum) + ev.extra

    def _rows(self, traj: np.ndarray, ev: _Evaluation, mu: float) -> list[PenaltyRows]:
        """Collision, self-collision and step rows linearised at a trajectory."""
        c, kin = self.cfg, self.kinematics
        configs = self._configs(traj)
        t0 = time.perf_counter()
        inner = np.zeros(len(configs), dtype=bool)
        inner[1:-1] = True
        m, k = np.nonzero((ev.env < ev.env_req + c.margin) & inner[:, None])
        normal = ev.env_grad[m, k]
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        env_rows = kin.normal_rows(ev.batch, m, self._moving[k], normal)
        sc = ev.contacts
        keep = inner[sc.config] & (sc.value < ev.self_req + c.margin)
        sc = SelfContacts(*(a[keep] for a in _fields(sc)))
        self_rows = self.self_collision.rows(ev.batch, sc)
        self._times["fk"] += time.perf_counter() - t0
        rows = self._distance_rows(
            np.concatenate([m, sc.config]),
            np.concatenate([env_rows, self_rows]),
            np.concatenate([ev.env[m, k], sc.value]),
            np.concatenate([ev.env_req[m, k], ev.self_req[keep]]),
            configs,
            mu,
        )
        return [rows, self._step_rows(mu)]

    def _distance_rows(
        self,
        m: np.ndarray,
        grad: np.ndarray,
        value: np.ndarray,
        required: np.ndarray,
        configs: np.ndarray,
        mu: float,
    ) -> PenaltyRows:
        """value + grad . (q(m) - q0(m)) + s_seg(m) >= required, one row per (configuration m)
        pair; the rows of a segment share one slack, which keeps the multistage blocks small."""
        seg, alpha = self._seg[m], self._alpha[m][:, None]
        coef = np.stack([(1 - alpha) * grad, alpha * grad], axis=1)
        n = len(m)
        lower = required - value + np.einsum("kd,kd->k", grad, configs[m])
        return PenaltyRows(
            waypoint=np.stack([seg, seg + 1], axis=1),
            coef=coef,
            lower=lower,
            upper=np.full(n, np.inf),
            slack=seg,
            sign=np.ones(n),
            weight=np.full(self.cfg.n_steps, mu),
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

    def _optimise(
        self, start: np.ndarray, goal: np.ndarray, init: np.ndarray | None, terms: Sequence[Term]
    ) -> TrajOptResult:
        c, robot = self.cfg, self.robot
        t_begin = time.perf_counter()
        self._times = {"fk": 0.0, "distance": 0.0, "qp": 0.0}
        start, goal = self._check_endpoint(start, "start"), self._check_endpoint(goal, "goal")
        self._prepare(start, goal)
        if init is None:
            traj = np.linspace(start, goal, c.n_steps + 1)
        else:
            traj = np.array(init, dtype=float)
            if traj.shape != (c.n_steps + 1, robot.dof):
                raise ValueError(
                    f"init must have shape {(c.n_steps + 1, robot.dof)}, got {traj.shape}"
                )
            traj = np.clip(traj, robot.lower, robot.upper)
            traj[0], traj[-1] = start, goal
        mu, trust = c.penalty_init, c.trust_init
        ev = self._evaluate(traj, terms, mu)
        iterations = qp_solves = 0
        status = ""
        while not status:
            converged = False
            while not converged and iterations < c.max_iterations:
                iterations += 1
                merit = self._merit(traj, ev, mu)
                groups = self._rows(traj, ev, mu) + [term.rows(traj, mu) for term in terms]
                t1 = time.perf_counter()
                qp = TrajectoryQP(start, goal, c.n_steps, groups, self._qp_settings)
                self._times["qp"] += time.perf_counter() - t1
                while True:
                    lo = np.maximum(traj[1:-1] - trust, robot.lower)
                    hi = np.minimum(traj[1:-1] + trust, robot.upper)
                    t1 = time.perf_counter()
                    sol = qp.solve(lo, hi)
                    self._times["qp"] += time.perf_counter() - t1
                    qp_solves += 1
                    model_gain = merit - sol.model_merit
                    if sol.status != "PIQP_SOLVED" and model_gain <= 0:
                        converged, status = True, f"QP failed ({sol.status})"
                        break
                    if model_gain < c.min_improvement:
                        converged = True
                        break
                    new_ev = self._evaluate(sol.trajectory, terms, mu)
                    true_gain = merit - self._merit(sol.trajectory, new_ev, mu)
                    if true_gain > c.improve_ratio * model_gain:
                        traj, ev = sol.trajectory, new_ev
                        trust = min(trust * c.trust_expand, c.trust_max)
                        break
                    trust *= c.trust_shrink
                    if trust < c.trust_min:
                        converged = True
                        break
            if status:
                break
            hold = ev.worst <= c.constraint_tol
            met = all(term.satisfied(traj) for term in terms)
            verdict = "constraints hold" if hold else "constraints violated"
            if hold and not met:
                verdict += ", targets unmet"
            if hold and met:
                status = "converged" if converged else "iteration limit, constraints hold"
            elif iterations >= c.max_iterations:
                status = f"iteration limit, {verdict}"
            elif mu * c.penalty_factor > c.penalty_max:
                status = f"penalty limit, {verdict}"
            else:
                mu *= c.penalty_factor
                trust = max(trust, c.trust_init)
                ev = self._evaluate(traj, terms, mu)
        elapsed = time.perf_counter() - t_begin
        times = self._times
        profile = Profile(
            fk=times["fk"],
            distance=times["distance"],
            qp=times["qp"],
            other=max(elapsed - times["fk"] - times["distance"] - times["qp"], 0.0),
        )
        result = TrajOptResult(
            trajectory=traj,
            success=ev.worst <= c.constraint_tol,
            status=status,
            iterations=iterations,
            solve_time=elapsed,
            max_violation=float(ev.worst),
            targets_met=(),
            path_length=float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()),
            cost=smoothness(traj),
            qp_solves=qp_solves,
            profile=profile,
        )
        return result

    def _check_endpoint(self, q: np.ndarray, name: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        robot = self.robot
        if q.shape != (robot.dof,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{name} must be {robot.dof} finite numbers, got {q!r}")
        tol = 1e-9
        if np.any(q < robot.lower - tol) or np.any(q > robot.upper + tol):
            raise ValueError(f"{name} {q.round(4)} is outside the joint limits")
        return np.clip(q, robot.lower, robot.upper)
