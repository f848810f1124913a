"""TrajOpt on PIQP: sequential convex optimisation of a joint-space trajectory (Schulman et al.).

Formulation (1) of the paper without the pose terms: smoothness cost (1a), fixed start and goal
(1b), signed distance of every robot sphere to the observed occupied voxels at least d_s (1c) at
every waypoint and at interpolated configurations between waypoints (so that nothing tunnels
through a thin wall), self-collision of non-adjacent links, joint limits and a bound on each
joint's step (the constraints live in `blind_engine.collision_constraints`). Nonconvex
constraints enter each QP linearised, as l1 penalties with slacks; a trust region follows the
ratio of true to model improvement, and the penalty grows until the constraints hold.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.trajopt.config import INITS, TrajOptCfg
from blind_engine.trajopt.constraints import TrajectoryConstraints
from blind_engine.trajopt.qp import PenaltyRows, TrajectoryQP, smoothness
from blind_engine.trajopt.result import Profile, Stop, Stopwatch, TrajOptResult
from blind_engine.trajopt.rows import Evaluation
from blind_engine.trajopt.sampled import along_path, sampled_path


class Term(Protocol):
    """An extra penalised term of the merit, e.g. the pose constraints (1d) of Guided TrajOpt."""

    def penalty(self, trajectory: np.ndarray, mu: float) -> float:
        """Weighted l1 violation of the term at a trajectory, given the collision penalty mu."""

    def rows(self, trajectory: np.ndarray, mu: float) -> PenaltyRows:
        """The term linearised at a trajectory."""

    def satisfied(self, trajectory: np.ndarray) -> bool:
        """Whether the term holds within its tolerance (if not, the penalty keeps growing)."""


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


def within_step_bound(trajectory: np.ndarray, max_step: float) -> np.ndarray:
    """The trajectory (T+1, dof) with every joint's steps within +-max_step, its endpoints kept:
    each step is clipped and what the clipping removed is spread over the steps with room left,
    in proportion to it (the step bounds are hard rows of every QP, which the trajectory the
    trust region surrounds must meet). ValueError if the endpoints are too far apart."""
    steps = np.diff(trajectory, axis=0)
    if np.abs(steps).max(initial=0.0) <= max_step + 1e-9:
        return trajectory
    total = steps.sum(axis=0)
    if np.any(np.abs(total) > len(steps) * max_step):
        raise ValueError(
            f"start and goal are {np.abs(total).max():.3f} apart in one joint, more than "
            f"{len(steps)} steps of {max_step} allow"
        )
    clipped = np.clip(steps, -max_step, max_step)
    missing = total - clipped.sum(axis=0)
    room = np.where(missing > 0, max_step - clipped, max_step + clipped)
    share = room / np.maximum(room.sum(axis=0), 1e-300)
    out = np.vstack([trajectory[:1], trajectory[0] + np.cumsum(clipped + share * missing, axis=0)])
    out[-1] = trajectory[-1]
    return out


class TrajOpt:
    """Plain TrajOpt on the observed map: formulation (1) without the pose terms (1d)."""

    def __init__(
        self, geometry: RobotGeometry, field: DistanceField, cfg: TrajOptCfg | None = None
    ) -> None:
        self.robot, self.field = geometry.robot, field
        self.cfg = cfg or TrajOptCfg()
        self.constraints = TrajectoryConstraints(geometry, field, self.cfg)
        self.kinematics = geometry.kinematics
        self.frames = FrameKinematics(geometry.robot)
        eps = self.cfg.qp_tolerance
        self._qp_settings = {
            "eps_abs": eps,
            "eps_rel": eps,
            "eps_duality_gap_abs": eps,
            "eps_duality_gap_rel": eps,
        }

    def solve(
        self, start: np.ndarray, goal: np.ndarray, init: np.ndarray | str | None = None
    ) -> TrajOptResult:
        """Optimise a trajectory from start to goal. `init` is a trajectory (T+1, dof) or one of
        `INITS`: "straight" (the joint-space line), "sampled" (`sampled_trajectory` with the
        configured seed, or the line if it finds none) or "auto" (the line unless it violates a
        distance by more than `cfg.auto_depth`, else sampled); default `cfg.init`."""
        return self._optimise(start, goal, init, ())

    def sampled_trajectory(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """A collision-free initial trajectory (T+1, dof): RRT-Connect's simplified path on this
        planner's map (`blind_engine.trajopt.sampled`) from OMPL seed `cfg.sampling.seed`, laid
        onto the waypoints within the step bound; None if none was found in time."""
        c = self.cfg
        start, goal = self._check_endpoint(start, "start"), self._check_endpoint(goal, "goal")
        self.constraints.prepare(start, goal)
        path = sampled_path(self.constraints, start, goal, c.sampling)
        if path is None:
            return None
        return within_step_bound(along_path(path, c.n_steps), c.max_step)

    def _measure(
        self, traj: np.ndarray, terms: Sequence[Term], mu: float, watch: Stopwatch
    ) -> tuple[Evaluation, float]:
        """Constraint values at a trajectory and its merit: cost plus weighted violations."""
        ev = self.constraints.evaluate(traj, watch)
        return ev, self._merit(traj, ev, terms, mu)

    @staticmethod
    def _merit(traj: np.ndarray, ev: Evaluation, terms: Sequence[Term], mu: float) -> float:
        """The l1 merit of an evaluated trajectory under penalty weight mu."""
        extra = sum(term.penalty(traj, mu) for term in terms)
        return smoothness(traj) + mu * (ev.collision_sum + ev.step_sum) + extra

    def _optimise(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        init: np.ndarray | str | None,
        terms: Sequence[Term],
        max_iterations: int | None = None,
    ) -> TrajOptResult:
        """Sequential convex optimisation from an initialisation, with extra terms, for at most
        `max_iterations` linearisations (default `cfg.max_iterations`)."""
        c, robot = self.cfg, self.robot
        limit = c.max_iterations if max_iterations is None else max_iterations
        t_begin = time.perf_counter()
        constraints = self.constraints
        watch = Stopwatch()
        qp_time = 0.0
        start, goal = self._check_endpoint(start, "start"), self._check_endpoint(goal, "goal")
        mu, trust = c.penalty_init, c.trust_init
        kind = c.init if init is None else init
        if isinstance(kind, str):
            if kind not in INITS:
                raise ValueError(f"init must be a trajectory or one of {INITS}, got {kind!r}")
            traj = within_step_bound(np.linspace(start, goal, c.n_steps + 1), c.max_step)
        else:
            traj = np.array(kind, dtype=float)
            if traj.shape != (c.n_steps + 1, robot.dof):
                raise ValueError(
                    f"init must have shape {(c.n_steps + 1, robot.dof)}, got {traj.shape}"
                )
            traj = np.clip(traj, robot.lower, robot.upper)
            traj[0], traj[-1] = start, goal
            traj, kind = within_step_bound(traj, c.max_step), "given"
        constraints.prepare(start, goal)
        ev, merit = None, 0.0
        if kind in ("straight", "auto", "given"):
            ev, merit = self._measure(traj, terms, mu, watch)
        sampling = 0.0
        if kind == "sampled" or (kind == "auto" and ev.worst > c.auto_depth):
            t0 = time.perf_counter()
            sampled = self.sampled_trajectory(start, goal)
            sampling = time.perf_counter() - t0
            kind = "straight" if sampled is None else "sampled"
            if sampled is not None or ev is None:
                traj = traj if sampled is None else sampled
                ev, merit = self._measure(traj, terms, mu, watch)
        elif kind == "auto":
            kind = "straight"
        iterations = qp_solves = 0
        # the QP's pattern grows when a linearisation needs more rows per segment than it has
        qp, slots = None, (0, 0)
        last_error = np.inf
        status, stop = "", Stop.CONVERGED
        while not status:
            converged = False
            while not converged and iterations < limit:
                iterations += 1
                need = constraints.slots(ev)
                grow = any(n > s for n, s in zip(need, slots, strict=True))
                slots = tuple(max(n, s) for n, s in zip(need, slots, strict=True))
                groups = constraints.rows(traj, ev, mu, watch, slots)
                groups += [t.rows(traj, mu) for t in terms]
                t1 = time.perf_counter()
                if qp is None or grow:
                    qp = TrajectoryQP(start, goal, c.n_steps, groups, self._qp_settings)
                else:
                    qp.update(groups)
                qp_time += time.perf_counter() - t1
                while True:
                    lo = np.maximum(traj[1:-1] - trust, robot.lower)
                    hi = np.minimum(traj[1:-1] + trust, robot.upper)
                    t1 = time.perf_counter()
                    sol = qp.solve(lo, hi)
                    qp_time += time.perf_counter() - t1
                    qp_solves += 1
                    model_gain = merit - sol.model_merit
                    if sol.status != "PIQP_SOLVED" and model_gain <= 0:
                        converged, stop = True, Stop.QP_FAILED
                        status = f"{stop} ({sol.status})"
                        break
                    if model_gain < max(c.min_improvement, c.min_improvement_frac * merit):
                        converged = True
                        break
                    new_ev, new_merit = self._measure(sol.trajectory, terms, mu, watch)
                    if merit - new_merit > c.improve_ratio * model_gain:
                        traj, ev, merit = sol.trajectory, new_ev, new_merit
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
            # terms' raw error (penalty at unit weight): a larger penalty only helps while it falls
            error = sum(term.penalty(traj, 1.0) for term in terms)
            stalled = hold and error > (1 - c.min_term_progress) * last_error
            last_error = error
            if hold and met and converged:
                stop, status = Stop.CONVERGED, str(Stop.CONVERGED)
                break
            if hold and met:
                stop = Stop.ITERATION_LIMIT
            elif stalled:
                stop = Stop.CONVERGED
            elif iterations >= limit:
                stop = Stop.ITERATION_LIMIT
            elif mu * c.penalty_factor > c.penalty_max:
                stop = Stop.PENALTY_LIMIT
            else:
                mu *= c.penalty_factor
                trust = max(trust, c.trust_init)
                merit = self._merit(traj, ev, terms, mu)
                continue
            status = f"{stop}, {verdict}"
        elapsed = time.perf_counter() - t_begin
        fk, distance = watch.fk, watch.distance
        other = max(elapsed - fk - distance - qp_time - sampling, 0.0)
        profile = Profile(fk, distance, qp_time, other, sampling)
        result = TrajOptResult(
            trajectory=traj,
            success=ev.worst <= c.constraint_tol,
            stop=stop,
            status=status,
            iterations=iterations,
            solve_time=elapsed,
            max_violation=float(ev.worst),
            targets_met=(),
            path_length=float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()),
            cost=smoothness(traj),
            qp_solves=qp_solves,
            profile=profile,
            init=kind,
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
