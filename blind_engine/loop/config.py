"""Settings of Algorithm 1 shared by BLIND and the baselines built on its loop."""

from __future__ import annotations

from dataclasses import dataclass, field

from blind_engine.learning.birl import BirlCfg
from blind_engine.learning.safety import SafetyCfg
from blind_engine.task.cells import CellCfg
from blind_engine.task.experience import ExperienceCfg
from blind_engine.task.features import DEFAULT_FEATURES

#: the critique likelihoods of BLIND's learner: "segment" (a segment is bad where the arm enters
#: a hidden obstacle's cell, `blind_engine.learning.safety`) or "paper" (Sec. V-B's softmax over
#: the actions of the segment's start state, `blind_engine.learning.likelihood`)
LIKELIHOODS: tuple[str, ...] = ("segment", "paper")


@dataclass(frozen=True)
class BlindCfg:
    """Settings of Algorithm 1 shared by BLIND and the baselines built on its loop."""

    #: query budget N_q: failure when this many candidates were critiqued (paper: 20)
    budget: int = 20
    #: PolicyWalk settings (alpha, chain length, step, burn-in, thinning)
    birl: BirlCfg = field(default_factory=BirlCfg)
    #: "mean" (posterior mean, the default) or "map": which BIRL estimate guides the search
    estimate: str = "mean"
    #: feature set name of blind_engine.features.FEATURE_SETS
    features: str = DEFAULT_FEATURES
    #: radial-basis centres of the "rbf" set
    n_centres: int = 24
    #: how G_exp's trajectories become nodes (M is the task's)
    experience: ExperienceCfg = field(default_factory=ExperienceCfg)
    #: reward per unit edge length subtracted in every method (ties go to short paths)
    length_weight: float = 0.05
    #: reward subtracted per switch between two trajectories of G_exp in every method: a path
    #: that hops between trajectories asks Guided TrajOpt for motions nobody planned (of the
    #: paper-likelihood BLIND's Box candidates, those with 4 or more switches were approved 5.5%
    #: of the time, PBLIND's with 0-1 switches 29%)
    switch_cost: float = 0.5
    #: constant subtracted from an edge's reward each time it is critiqued bad (PBLIND)
    penalty: float = 1.0
    #: BLIND's guidance subtracts this from an edge's reward for every bad label it got, never
    #: cancelled by good ones (the paper is silent): a node whose every way on was labelled bad
    #: gets a low value, so the search leaves such dead ends instead of repeating the path (the
    #: segment likelihood's unit is log-probability: 100 makes a known-bad edge a last resort)
    bad_edge_penalty: float = 100.0
    #: weight of the guidance targets' orientation in Guided TrajOpt, relative to position (rad
    #: against m); 0 constrains position only. With 1, Box motions pass within ~0.03 rad of the
    #: guidance nodes' configurations, with 0 up to 0.4 rad away (so a segment's label would be
    #: about a motion the graph never held)
    orientation_weight: float = 1.0
    #: BLIND's critique likelihood, one of LIKELIHOODS (methods on a grid task model, whose
    #: cells hold no configurations, keep the paper's)
    likelihood: str = "segment"
    #: prior and sampler of the segment likelihood
    safety: SafetyCfg = field(default_factory=SafetyCfg)
    #: the workspace cells of the segment likelihood
    cells: CellCfg = field(default_factory=CellCfg)
    #: segment likelihood: paths planned per candidate at most; the next-ranked path is tried
    #: when a planned motion is less likely good than its path promised by verify_ratio
    tries: int = 1
    verify_ratio: float = 0.5
    #: segment likelihood: new trajectories are planned into G_exp when every path the
    #: posterior ranks has been shown (Stove variation 8, run 1: a G_exp of one trajectory, its
    #: rejected motion shown 20 times), or when the best path's probability that every segment
    #: is good falls below grow_below (0: only the first). In the development records (v0-19 x
    #: 5), 0.1 or 0.05 would grow where the next ranked path was to be accepted (Box v11 r0, r2,
    #: r3, v18 r3; run at 0.1, the Box needed 1.76 instead of 1.70); 0.03 grows only in Box v18
    #: r2, whose G_exp holds no safe trajectory (20 critiques, a failure, -> 11)
    grow_below: float = 0.03
    #: trajectories planned per growth, and growths per episode at most (0: G_exp never grows)
    grow_trajectories: int = 3
    max_growths: int = 6

    def __post_init__(self) -> None:
        if self.budget < 1:
            raise ValueError(f"budget must be at least 1, got {self.budget}")
        if self.estimate not in ("mean", "map"):
            raise ValueError(f"estimate must be 'mean' or 'map', got {self.estimate!r}")
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {self.likelihood!r}")
        if self.tries < 1 or not 0 <= self.grow_below < 1:
            raise ValueError(f"need tries >= 1 and 0 <= grow_below < 1, got {self}")
        if self.grow_trajectories < 1 or self.max_growths < 0:
            raise ValueError(f"need grow_trajectories >= 1 and max_growths >= 0, got {self}")
