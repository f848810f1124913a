"""What a TrajOpt solve returns: the trajectory, why the optimiser stopped, and where time went."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class Stop(StrEnum):
    """Why the optimiser stopped; `TrajOptResult.success` says whether the constraints hold."""

    #: a linearisation no longer improved the merit (or the pose terms stopped improving)
    CONVERGED = "converged"
    #: max_iterations linearisations were spent
    ITERATION_LIMIT = "iteration limit"
    #: the penalty reached penalty_max with constraints still violated
    PENALTY_LIMIT = "penalty limit"
    #: PIQP could not solve a subproblem and its answer did not improve the model
    QP_FAILED = "QP failed"


@dataclass
class Stopwatch:
    """Seconds spent per part of one solve, added to while it runs."""

    #: kinematics: sphere centres and Jacobian rows
    fk: float = 0.0
    #: distance-field and sphere-pair distance queries
    distance: float = 0.0


@dataclass(frozen=True)
class Profile:
    """Where the solve time went, seconds."""

    #: kinematics: sphere centres and Jacobian rows
    fk: float
    #: distance-field and sphere-pair distance queries
    distance: float
    #: QP assembly, PIQP set-up and solves
    qp: float
    #: the rest (bookkeeping, pose terms, IK seeds)
    other: float
    #: the sampling-based planner of a sampled initial trajectory
    sampling: float = 0.0


@dataclass(frozen=True, eq=False)
class TrajOptResult:
    """Outcome of one TrajOpt solve."""

    #: waypoints q_0..q_T, shape (T+1, dof)
    trajectory: np.ndarray
    #: constraints hold within constraint_tol (pose targets may still be unmet)
    success: bool
    #: why the optimisation stopped, as a code
    stop: Stop
    #: why the optimisation stopped, in words (the code, the constraints' verdict, dropped targets)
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
    #: where the optimisation started: "given", "straight" or "sampled" (see `TrajOpt.solve`)
    init: str = "given"
