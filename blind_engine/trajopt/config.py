"""Settings of TrajOpt: discretisation, constraints, sequential convex optimisation, PIQP."""

from __future__ import annotations

from dataclasses import dataclass, field

from blind_engine.robot.spheres import SphereCfg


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
    #: QP rows per segment and chosen link (its closest configurations and spheres)
    rows_per_link: int = 1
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
    #: a linearisation has converged when the model improves the merit by less than this
    min_improvement: float = 1e-5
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

    def __post_init__(self) -> None:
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
