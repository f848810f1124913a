"""Settings of TrajOpt: discretisation, constraints, sequential convex optimisation, PIQP."""

from __future__ import annotations

from dataclasses import dataclass, field

from blind_engine.robot.spheres import SphereCfg

#: initialisations `TrajOpt.solve` knows by name
INITS: tuple[str, ...] = ("straight", "sampled", "auto")


@dataclass(frozen=True)
class SamplingCfg:
    """Settings of the sampled initial trajectory."""

    #: CPU seconds (of the calling thread) RRT-Connect may search before the path counts as
    #: not found, and the simplification may take
    time_limit: float = 1.0
    simplify_time: float = 0.3
    #: longest edge RRT-Connect adds, rad (joint-space distance); 0: OMPL's default (a fifth of
    #: the space's extent, ~2.6 rad for the Fetch's arm and torso)
    max_edge: float = 1.0
    #: states along an edge are checked at most this far apart in every joint, rad (m torso)
    edge_step: float = 0.05
    #: distance a sampled state keeps from the map and between links, metres (or, near an
    #: endpoint, that endpoint's own): less than d_s, which TrajOpt then reaches, since d_s
    #: narrows the dishwasher's passages for the sampler
    clearance: float = 0.0
    self_clearance: float = 0.0
    #: seed of OMPL's samples for `TrajOpt.solve(init="sampled")`
    seed: int = 1

    def __post_init__(self) -> None:
        if self.time_limit <= 0 or self.simplify_time < 0 or self.max_edge < 0:
            raise ValueError(
                f"need time_limit > 0, simplify_time >= 0 and max_edge >= 0, got "
                f"{self.time_limit}, {self.simplify_time}, {self.max_edge}"
            )
        if self.edge_step <= 0 or self.seed < 1:
            raise ValueError(f"need edge_step > 0 and seed >= 1, got {self.edge_step}, {self.seed}")


@dataclass(frozen=True)
class TrajOptCfg:
    """Discretisation, constraint and SQP settings of TrajOpt."""

    #: number of steps T; the trajectory has T + 1 waypoints
    n_steps: int = 40
    #: safe distance d_s to observed obstacles, metres
    safe_distance: float = 0.03
    #: distance kept between links that may collide, metres (their spheres are conservative)
    self_distance: float = 0.01
    #: near a start or goal closer than safe_distance to the map, the required distance rises
    #: from the endpoint's own to safe_distance over this many steps (one step demanded 3 cm of
    #: a shoulder that only the torso can lift: Stove, penalty limit 4-7 mm short)
    endpoint_relax_steps: float = 5.0
    #: ... after keeping no more than the endpoint's own distance for this many steps (the
    #: motion may slide along a surface there: a Stove torso sphere 2 cm from the kitchen, which
    #: only moves up and down, left every solve 2-5 mm short)
    endpoint_hold_steps: float = 1.0
    #: self_distance still counts as kept when missed by at most this, metres
    self_tolerance: float = 0.005
    #: pairs closer than the required distance plus this margin are linearised, metres
    margin: float = 0.05
    #: QP rows per segment (its closest moving links, one row each) and per waypoint (its
    #: closest self-contact link pairs, one row each): the QP's fixed pattern
    map_rows: int = 6
    self_rows: int = 4
    #: QP rows per segment and chosen link (its closest configurations and spheres): from random
    #: initialisations on the full-world Stove (8 variations x 4) 1, 2 and 3 rows solved 0.13-0.22,
    #: 0.28 and 0.38 of the solves (0.31 with every configuration's rows, before the pattern)
    rows_per_link: int = 3
    #: distances within this of their requirement (by the fields' lower bounds) are computed
    #: exactly, the others read from the fields' float32 tables, metres
    exact_band: float = 0.01
    #: interpolated configurations checked between consecutive waypoints: at least substeps,
    #: more where a sphere moves more than sweep_step (m) between them, at most max_substeps
    substeps: int = 2
    sweep_step: float = 0.02
    max_substeps: int = 24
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
    #: a linearisation has converged when the model improves the merit by less than this, or by
    #: less than min_improvement_frac of it (from a sampled Stove path, feasible after 4 of 14
    #: iterations, the last 10 gained 2.7% of the cost, most of their steps rejected)
    min_improvement: float = 1e-5
    min_improvement_frac: float = 1e-3
    #: with constraints holding, the penalty grows for unmet terms (pose targets) only while
    #: their error falls by this fraction per round
    min_term_progress: float = 0.1
    #: violation of d_s (m) or of the step bound (rad) still counted as satisfied
    constraint_tol: float = 1e-3
    #: PIQP's absolute and relative tolerances; looser ones (1e-6) save a few PIQP iterations
    #: but make the SQP wander (measured on the wall test: no convergence)
    qp_tolerance: float = 1e-8
    #: how the robot's primitives are covered by spheres
    spheres: SphereCfg = field(default_factory=SphereCfg)
    #: initialisation when a solve is given none: "straight" (the joint-space line), "sampled"
    #: (a path of RRT-Connect on the map, laid onto the waypoints) or "auto" (the line unless it
    #: violates a distance by more than auto_depth, then the sampled path)
    init: str = "auto"
    #: metres: on the 20 variations the straight line violates at most 0.04 (Box, observed) and
    #: 0.15 (Box, full world), which TrajOpt resolves from the line, and 0.18-0.38 (Stove, through
    #: the kitchen), where it ended at the penalty limit in 4 of 5 solves
    auto_depth: float = 0.16
    #: the sampled initialisation's planner
    sampling: SamplingCfg = field(default_factory=SamplingCfg)

    def __post_init__(self) -> None:
        if self.init not in INITS or self.auto_depth < 0:
            raise ValueError(
                f"init must be one of {INITS} and auto_depth >= 0, got {self.init!r}, "
                f"{self.auto_depth}"
            )
        if self.n_steps < 2 or not 0 <= self.substeps <= self.max_substeps:
            raise ValueError(
                f"need n_steps >= 2, 0 <= substeps <= max_substeps; got {self.n_steps}, "
                f"{self.substeps}, {self.max_substeps}"
            )
        if self.map_rows < 1 or self.self_rows < 1 or self.exact_band < 0:
            raise ValueError(
                f"need map_rows >= 1, self_rows >= 1 and exact_band >= 0, got "
                f"{self.map_rows}, {self.self_rows}, {self.exact_band}"
            )
        if self.sweep_step <= 0 or self.endpoint_relax_steps <= 0 or self.endpoint_hold_steps < 0:
            raise ValueError(
                f"need sweep_step > 0, endpoint_relax_steps > 0 and endpoint_hold_steps >= 0, got "
                f"{self.sweep_step}, {self.endpoint_relax_steps}, {self.endpoint_hold_steps}"
            )
        if not 0 < self.trust_min <= self.trust_init <= self.trust_max:
            raise ValueError(
                f"need 0 < trust_min <= trust_init <= trust_max, got "
                f"{self.trust_min}, {self.trust_init}, {self.trust_max}"
            )
