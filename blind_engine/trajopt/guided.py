"""Guided TrajOpt, formulation (1) of the paper: TrajOpt plus end-effector pose targets (1d).

The trajectory is seeded through IK solutions of the targets. When the solve ends in collision,
the targets it did not meet are dropped and the problem is solved again (all of them if every
target was met): a target that cannot be reached without collision is reported unmet and never
makes the solve fail. Where the solve without them misses the constraints too, the guided one is
kept if it misses them by no more than d_s (`kept_run`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.robot.ik import solve_ik
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.poses import GuidanceCfg, PoseTarget, PoseTerm
from blind_engine.trajopt.result import Profile, TrajOptResult
from blind_engine.trajopt.solver import TrajOpt


def kept_run(runs: Sequence[TrajOptResult], near_miss: float) -> TrajOptResult:
    """The solve Guided TrajOpt returns of its runs (each with fewer targets than the one before):
    the one that meets the constraints; else the first that misses them by at most near_miss
    (d_s: it still keeps out of the map's voxels), since dropping targets that buys no safety
    only loses the guidance (a world whose start or goal touch the map's voxels misses them
    with or without targets); else the one that misses them least."""
    for run in runs:
        if run.success:
            return run
    for run in runs:
        if run.max_violation <= near_miss:
            return run
    return min(runs, key=lambda run: run.max_violation)


class GuidedTrajOpt(TrajOpt):
    """TrajOpt with end-effector pose targets along the trajectory (Guided TrajOpt, (1))."""

    def __init__(
        self,
        geometry: RobotGeometry,
        field: DistanceField,
        cfg: TrajOptCfg | None = None,
        guidance: GuidanceCfg | None = None,
    ) -> None:
        super().__init__(geometry, field, cfg)
        self.guidance = guidance or GuidanceCfg()

    def solve(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        targets: Sequence[PoseTarget] = (),
        init: np.ndarray | str | None = None,
    ) -> TrajOptResult:
        """Optimise a trajectory that passes the targets where it can while staying safe; `init`
        as TrajOpt's, by default (with targets) through IK solutions of the targets (`seed`)."""
        for target in targets:
            if not 0 <= target.step <= self.cfg.n_steps:
                raise ValueError(f"target step {target.step} is outside 0..{self.cfg.n_steps}")
        targets = tuple(targets)
        active = targets
        runs = []
        seeding = 0.0
        budget = self.guidance.max_iterations or self.cfg.max_iterations
        while True:
            terms = (PoseTerm(self.frames, active, self.guidance),) if active else ()
            t0 = time.perf_counter()
            seed = init if init is not None or not active else self.seed(start, goal, active)
            seeding += time.perf_counter() - t0
            runs.append(self._optimise(start, goal, seed, terms, budget))
            budget -= runs[-1].iterations
            if runs[-1].success or not active or budget <= 0:
                break
            # targets that hold at a colliding result are kept; the others are dropped, and
            # if all hold, every target goes: collision avoidance wins over guidance
            met = terms[0].met(runs[-1].trajectory)
            active = tuple(t for t, ok in zip(active, met, strict=True) if ok and not all(met))
        final = kept_run(runs, self.cfg.safe_distance)
        status = final.status
        if final is not runs[0]:
            status += " after dropping targets"
        elif len(runs) > 1:
            status += ", targets kept (without them the constraints were missed too)"
        return dataclasses.replace(
            final,
            status=status,
            targets_met=PoseTerm(self.frames, targets, self.guidance).met(final.trajectory)
            if targets
            else (),
            iterations=sum(r.iterations for r in runs),
            qp_solves=sum(r.qp_solves for r in runs),
            solve_time=sum(r.solve_time for r in runs) + seeding,
            profile=Profile(
                *(sum(getattr(r.profile, f) for r in runs) for f in ("fk", "distance", "qp")),
                sum(r.profile.other for r in runs) + seeding,
                sum(r.profile.sampling for r in runs),
            ),
        )

    def seed(
        self, start: np.ndarray, goal: np.ndarray, targets: Sequence[PoseTarget]
    ) -> np.ndarray:
        """Initial trajectory (T+1, dof): straight in joint space between start, an IK solution
        of each target (damped least squares from the straight line, within the joint limits,
        ignoring collisions) and goal, so that the optimiser starts near the guidance."""
        n, robot = self.cfg.n_steps, self.robot
        straight = np.linspace(start, goal, n + 1)
        steps, knots = [0], [start]
        for target in sorted(targets, key=lambda t: t.step):
            if not 0 < target.step < n or target.step == steps[-1]:
                continue
            weight = target.orientation_weight
            solved = solve_ik(
                self.frames,
                target.position,
                target.rotation,
                straight[target.step],
                self.guidance.seed_ik,
                weight,
            )
            steps.append(target.step)
            knots.append(solved.q)
        steps.append(n)
        knots.append(goal)
        grid = np.arange(n + 1)
        return np.stack(
            [np.interp(grid, steps, np.array(knots)[:, d]) for d in range(robot.dof)], 1
        )
