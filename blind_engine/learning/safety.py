"""BLIND's segment likelihood: a critique labels each segment safe or not, and a segment is safe
unless the arm enters a cell holding a hidden obstacle (a noisy-OR over workspace cells).

Each cell j is occupied (o_j = 1) or free, a priori independently with probability pi_j, which is
higher near what the camera saw (`SafetyCfg.near_seen`). The reward of a segment with cell
activations phi (`blind_engine.task.cells`) is its log-probability of being good,
R(s, a) = w . phi(s, a) with w_j = -hit o_j, so P(good) = exp(R) and a path's reward
is the log-probability that every segment is good (given w). Likelihood, per labelled segment:
    good: w . phi;   bad: log(1 - exp(w . phi)).
Bad labels are never cancelled by good ones; the same motion, once bad, is bad again unless the
posterior finds another explanation.

Good labels enter linearly, so they fold into each cell's prior odds exactly: only cells touched
by a bad segment ("blamed") need sampling. Their posterior is sampled by Gibbs updates of one
cell at a time (in a random order) and moves that pass a bad segment's blame from one of its
cells to another, several chains side by side, each chain's blame first drawn on its own, and
warm-started from the last update. Every other cell enters path scores by its exact
expectation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.special import expit, logit


@dataclass(frozen=True)
class SafetyCfg:
    """Prior and sampler of the segment likelihood."""

    #: prior probability that the first candidate is accepted: sets pi (the first candidates of
    #: the paper-likelihood BLIND were accepted in 8 of 20 Box worlds and 10 of 20 Stove worlds)
    prior_success: float = 0.5
    #: -w of an occupied cell: a motion that fully enters it is bad with probability
    #: 1 - e^-hit (0.98), one that grazes it (activation 0.3) with 0.7
    hit: float = 4.0
    #: chains run side by side
    chains: int = 16
    #: sweeps (one Gibbs update per blamed cell and one blame move per bad segment, per chain)
    #: per update; each kept as one sample per chain
    sweeps: int = 4
    #: sweeps discarded at the first update (later ones start from the last update's states)
    burn_in: int = 4
    #: a cell is blamed when a bad segment activates it at least this much
    blame_floor: float = 0.1
    #: hidden obstacles lie near what the camera saw (a glass pane on a visible floor, a hot
    #: zone over a visible cooktop): a cell's prior log-odds of being occupied fall by its
    #: distance to the observed map (`support`) over this many metres (0: the same prior
    #: everywhere). Over development Box and Stove v0-19 x 5 with support 2, 0.05, 0.06, 0.07,
    #: 0.08, 0.1 and 0.15 gave the Box 1.41, 1.37, 1.43, 1.58, 1.62, 1.81 critiques and the
    #: Stove 1.40 (80 episodes), 1.14, 1.15, 1.13, 1.08 (0.15 not run); 0.06 has the least
    #: mean over both tasks (at the Euclidean distance, 0.1 had been the best)
    near_seen: float = 0.06
    #: hidden obstacles rest on what the camera saw (a glass pane stands on a floor, heat rises
    #: from a cooktop): near_seen's distance is the shortest way to an observed voxel that first
    #: drops straight down, the drop counted at 1 / support of its length
    #: (`segments.seen_distance`; 1: the Euclidean distance). Over development Box and Stove
    #: v0-19 x 5 at near_seen 0.1, 1, 2 and 3 gave the Box 1.70, 1.71, 1.88 critiques and the
    #: Stove 1.19, 1.08, 1.08
    support: float = 2.0

    def __post_init__(self) -> None:
        if not (0 < self.prior_success < 1 and self.hit > 0 and 0 < self.blame_floor <= 1):
            raise ValueError(f"need 0 < prior_success < 1, hit > 0, 0 < blame_floor <= 1: {self}")
        if not (self.near_seen >= 0 and self.support >= 1):
            raise ValueError(f"need near_seen >= 0 and support >= 1: {self}")
        if not (self.chains >= 1 and self.sweeps >= 1 and self.burn_in >= 0):
            raise ValueError(f"need chains, sweeps >= 1 and burn_in >= 0, got {self}")


#: cells whose log-odds of being occupied the good labels pushed below this are taken as free
#: (odds e^-15 = 3e-7) and not sampled
MIN_LOG_ODDS: float = -15.0


def log1mexp(x: np.ndarray) -> np.ndarray:
    """log(1 - exp(x)) for x <= 0, accurate near 0 and far below (-inf at 0)."""
    x = np.minimum(x, 0.0)
    with np.errstate(divide="ignore"):
        return np.where(x > -0.6931, np.log(-np.expm1(x)), np.log1p(-np.exp(x)))


def _bad_loglik(eta: np.ndarray) -> np.ndarray:
    """Summed log-likelihood (C,) of the bad segments with log-safety eta (C, B)."""
    return log1mexp(eta).sum(axis=1)


class SafetyPosterior:
    """The posterior over cell occupancy given labelled segments (activations and labels)."""

    def __init__(self, n_cells: int, occupied: float | np.ndarray, cfg: SafetyCfg) -> None:
        """n_cells cells, each occupied a priori with probability `occupied` (one for all, or
        one per cell)."""
        self.cfg, self.n = cfg, n_cells
        self.prior_logit = logit(np.broadcast_to(np.asarray(occupied, dtype=float), (n_cells,)))
        self.good = np.zeros(n_cells)
        self.bad_rows: list[sp.csr_matrix] = []
        self.bad = sp.csr_matrix((0, n_cells))
        self.blamed = np.zeros(0, dtype=np.int64)
        self.states = np.zeros((cfg.chains, 0), dtype=bool)
        self.samples = np.zeros((0, 0))
        self.updates = 0

    def odds(self) -> np.ndarray:
        """Each cell's log-odds of being occupied after the good labels alone, (n,)."""
        return self.prior_logit - self.cfg.hit * self.good

    def add(self, features: sp.csr_matrix, good: np.ndarray) -> None:
        """Take in labelled segments: activations (m, n) and labels (m,), True = good."""
        good = np.asarray(good, dtype=bool)
        self.good += np.asarray(features[good].sum(axis=0)).ravel()
        if (~good).any():
            self.bad_rows.append(features[~good])
            self.bad = sp.vstack(self.bad_rows).tocsr()

    def update(self, rng: np.random.Generator) -> None:
        """Sweeps over the blamed cells, warm-started where a cell was blamed before; a bad
        segment a chain does not yet explain first gets one occupied cell, drawn per chain by
        how likely each of its cells is to have made it bad."""
        hit, C = self.cfg.hit, self.cfg.chains
        suspect = (self.bad >= self.cfg.blame_floor).multiply(self.odds()[None] > MIN_LOG_ODDS)
        blamed = np.flatnonzero(np.asarray(suspect.sum(axis=0)).ravel())
        states = np.zeros((C, len(blamed)), dtype=bool)
        _, new, old = np.intersect1d(blamed, self.blamed, return_indices=True)
        states[:, new] = self.states[:, old]
        phi = self.bad[:, blamed].toarray()
        odds = self.odds()[blamed]
        with np.errstate(divide="ignore", over="ignore"):
            self._explain(states, phi, odds, rng)
            eta = -hit * (states @ phi.T)
            rows = [np.flatnonzero(phi[:, k] > 0) for k in range(len(blamed))]
            sweeps = self.cfg.sweeps + (self.cfg.burn_in if self.updates == 0 else 0)
            kept = []
            for sweep in range(sweeps):
                u = rng.random((len(blamed), C))
                for t, k in enumerate(rng.permutation(len(blamed))):
                    r, f = rows[k], phi[rows[k], k]
                    free = np.minimum(eta[:, r] + (hit * f) * states[:, k, None], 0.0)
                    gain = (np.log(-np.expm1(free - hit * f)) - np.log(-np.expm1(free))).sum(1)
                    on = u[t] * (1.0 + np.exp(-(odds[k] + gain))) < 1.0
                    states[:, k] = on
                    eta[:, r] = free - (hit * f) * on[:, None]
                eta = self._move_blame(states, eta, phi, odds, rng)
                if sweep >= sweeps - self.cfg.sweeps:
                    kept.append(-hit * states)
        self.blamed, self.states, self.updates = blamed, states, self.updates + 1
        self.samples = np.concatenate(kept).astype(float)

    def _explain(
        self, states: np.ndarray, phi: np.ndarray, odds: np.ndarray, rng: np.random.Generator
    ) -> None:
        """Give every bad segment a chain leaves unexplained one occupied cell, drawn per chain
        with probability ~ prior odds x P(bad | that cell occupied)."""
        weight = np.exp(odds - odds.max())[None] * -np.expm1(-self.cfg.hit * phi)
        for b in range(len(phi)):
            lonely = ~np.any(states & (phi[b] > 0), axis=1)
            if lonely.any() and weight[b].sum() > 0:
                cdf = np.cumsum(weight[b])
                pick = np.searchsorted(cdf, rng.random(int(lonely.sum())) * cdf[-1])
                states[np.flatnonzero(lonely), np.minimum(pick, len(cdf) - 1)] = True

    def _move_blame(
        self,
        states: np.ndarray,
        eta: np.ndarray,
        phi: np.ndarray,
        odds: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """For each bad segment in turn, per chain: move the occupancy of one of its occupied
        cells to one of its free cells (Metropolis-Hastings; the proposal is symmetric), so that
        chains pass between explanations that single-cell updates cannot cross."""
        hit, C = self.cfg.hit, len(states)
        chains = np.arange(C)
        for b in rng.permutation(len(phi)):
            touch = phi[b] > 0
            keys = rng.random(states.shape)
            src = np.argmax(np.where(states & touch, keys, -1.0), axis=1)
            dst = np.argmax(np.where(~states & touch, keys, -1.0), axis=1)
            possible = states[chains, src] & ~states[chains, dst] & touch[src] & touch[dst]
            moved = np.minimum(eta + hit * (phi[:, src].T - phi[:, dst].T), 0.0)
            with np.errstate(invalid="ignore"):
                ratio = _bad_loglik(moved) - _bad_loglik(eta) + odds[dst] - odds[src]
            take = possible & (np.log(rng.random(C)) < np.where(np.isnan(ratio), -np.inf, ratio))
            states[chains[take], src[take]] = False
            states[chains[take], dst[take]] = True
            eta = np.where(take[:, None], moved, eta)
        return eta

    def occupancy(self) -> np.ndarray:
        """Each unblamed cell's posterior probability of being occupied, (n,) (blamed: 0)."""
        p = expit(self.odds())
        p[self.blamed] = 0.0
        return p

    def marginal(self, totals: sp.csr_matrix) -> np.ndarray:
        """sum over unblamed cells j of log E[exp(w_j x_j)] for rows of activations x (m, n)."""
        x = totals.tocoo()
        p = self.occupancy()[x.col]
        terms = np.log1p(p * np.expm1(-self.cfg.hit * x.data))
        return np.bincount(x.row, weights=terms, minlength=totals.shape[0])

    def log_safe(self, totals: sp.csr_matrix) -> np.ndarray:
        """log P(safe) (m,) of motions whose segments' activations sum to the rows of totals:
        the blamed cells by their samples, the rest exactly."""
        out = self.marginal(totals)
        if len(self.blamed):
            blamed = totals[:, self.blamed].toarray() @ self.samples.T
            top = blamed.max(axis=1, keepdims=True)
            out += (top + np.log(np.exp(blamed - top).mean(axis=1, keepdims=True))).ravel()
        return out

    def sample_log_safe(self, features: sp.csr_matrix) -> np.ndarray:
        """Per-sample log P(safe) (S, m) of segments: blamed cells from each sample, the others by
        their exact expectation (the same in every sample)."""
        base = self.marginal(features)
        if not len(self.blamed):
            return base[None]
        return base[None] + self.samples @ features[:, self.blamed].toarray().T


def calibrate_occupancy(
    totals: sp.csr_matrix,
    cfg: SafetyCfg,
    known_free: np.ndarray | None = None,
    relative: np.ndarray | None = None,
) -> np.ndarray:
    """The prior occupancy of each cell (K,) under which the most probable of some candidate
    motions (rows of summed activations) is good with probability cfg.prior_success, given the
    good-label activations (K,) already known (`SafetyPosterior.good`) and each cell's log-odds
    relative to the others (K,; None: all alike); bisection on the common log-odds."""
    x = totals.tocoo()
    drop = np.expm1(-cfg.hit * x.data)
    offset = np.zeros(totals.shape[1]) if relative is None else np.asarray(relative, dtype=float)
    shift = offset[x.col]
    if known_free is not None:
        shift = shift - cfg.hit * np.asarray(known_free)[x.col]

    def best(log_odds: float) -> float:
        terms = np.log1p(expit(log_odds + shift) * drop)
        return float(np.bincount(x.row, weights=terms, minlength=totals.shape[0]).max())

    lo, hi = -40.0, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if best(mid) < np.log(cfg.prior_success) else (mid, hi)
    return expit(0.5 * (lo + hi) + offset)
