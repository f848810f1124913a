"""Learning the reward from critiques (Sec. V-B): Q* by exact DP on the task DAG, the critique
likelihood in log space, and BIRL's PolicyWalk sampler (Ramachandran & Amir 2007)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.experience_graph import TaskModel


@dataclass(frozen=True)
class BirlCfg:
    """PolicyWalk on a grid of weights; REFERENCE.md: [9]'s line used alpha 100, 10^4 steps of
    0.05 on [-1, 1] with an exact oracle. Our chains are shorter: DP is exact and cheap, and
    each BLIND iteration warm-starts from the previous MAP."""

    #: rationality alpha of the critic in p_i ~ exp(alpha Q(s_i, a_i))
    alpha: float = 20.0
    #: proposals per run of the chain
    chain_length: int = 2000
    #: grid step delta of the weights
    step: float = 0.05
    #: proposals discarded before samples are kept
    burn_in: int = 400
    #: keep every thin-th state after burn-in
    thin: int = 4
    #: weights live in [-bound, bound]^k
    bound: float = 1.0

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and self.step > 0 and self.bound > 0):
            raise ValueError(f"alpha, step and bound must be positive, got {self}")
        if not (0 <= self.burn_in < self.chain_length and self.thin >= 1):
            raise ValueError(
                f"need 0 <= burn_in ({self.burn_in}) < chain_length ({self.chain_length}), "
                f"thin >= 1 ({self.thin})"
            )


@dataclass(frozen=True, eq=False)
class BirlResult:
    """Posterior summary of one PolicyWalk run."""

    success: bool
    status: str
    #: posterior mean of the weights, shape (k,) (the reward used for guidance)
    mean: np.ndarray
    #: highest-posterior weights visited, shape (k,)
    map: np.ndarray
    #: kept samples, shape (s, k)
    samples: np.ndarray
    #: share of proposals accepted
    acceptance_rate: float


class QSolver:
    """Exact Q* of a TaskModel (deterministic, undiscounted, V(goal) = 0), one pass per height."""

    def __init__(self, model: TaskModel) -> None:
        self.model = model
        src = model.src
        first = np.concatenate([[True], src[1:] != src[:-1]])
        self._passes = []
        for sl in model.height_slices():
            local_first = np.flatnonzero(first[sl])
            self._passes.append((sl, local_first, src[sl][local_first]))
        group = np.cumsum(first) - 1
        starts = np.flatnonzero(first)
        self.group_start = starts[group]
        self.group_end = np.append(starts[1:], len(src))[group]

    def solve(self, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q (E,) of every edge and V (n,) of every node under edge rewards (E,)."""
        dst = self.model.dst
        V = np.zeros(self.model.n_nodes)
        Q = np.empty(len(reward))
        for sl, local_first, nodes in self._passes:
            Q[sl] = reward[sl] + V[dst[sl]]
            V[nodes] = np.maximum.reduceat(Q[sl], local_first)
        return Q, V


class CritiqueLikelihood:
    """log Pr(C+, C- | R) of labelled edges (a = edge, s = its source), in log space.

    Good: alpha Q(s,a) - logsumexp_b alpha Q(s,b). Bad: logsumexp_{b != a} alpha Q(s,b) -
    logsumexp_b alpha Q(s,b). Edges whose source has a single action say nothing about the
    reward (p = 1 whatever R is) and are dropped.
    """

    def __init__(self, solver: QSolver, edges: np.ndarray, good: np.ndarray, alpha: float) -> None:
        edges, good = np.asarray(edges, dtype=np.int64), np.asarray(good, dtype=bool)
        if edges.shape != good.shape or edges.ndim != 1:
            raise ValueError(f"edges {edges.shape} and good {good.shape} must be equal 1-D shapes")
        if len(edges) and (edges.min() < 0 or edges.max() >= solver.model.n_edges):
            raise ValueError(f"edge ids must lie in 0..{solver.model.n_edges - 1}, got {edges}")
        lo, hi = solver.group_start[edges], solver.group_end[edges]
        keep = hi - lo > 1
        self.solver, self.alpha = solver, alpha
        self.edges, self.good, lo, hi = edges[keep], good[keep], lo[keep], hi[keep]
        width = int((hi - lo).max()) if len(lo) else 1
        cols = lo[:, None] + np.arange(width)[None, :]
        self.valid = cols < hi[:, None]
        self.alternatives = np.where(self.valid, cols, 0)
        self.others = self.valid & (cols != self.edges[:, None])

    def __call__(self, reward: np.ndarray) -> float:
        """Log-likelihood of the critiques under edge rewards (E,)."""
        if not len(self.edges):
            return 0.0
        Q, _ = self.solver.solve(reward)
        scores = self.alpha * Q[self.alternatives]
        total = _masked_logsumexp(scores, self.valid)
        good = self.alpha * Q[self.edges]
        bad = _masked_logsumexp(scores, self.others)
        return float(np.where(self.good, good, bad).sum() - total.sum())


def _masked_logsumexp(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """log sum_j exp(x_ij) over the j where mask_ij, per row (scipy's is 10x slower here)."""
    x = np.where(mask, x, -np.inf)
    top = x.max(axis=1)
    return top + np.log(np.exp(x - top[:, None]).sum(axis=1))


def policy_walk(
    model: TaskModel,
    edges: np.ndarray,
    good: np.ndarray,
    cfg: BirlCfg,
    rng: np.random.Generator,
    init: np.ndarray | None = None,
) -> BirlResult:
    """BIRL by PolicyWalk with a uniform prior on the grid delta * Z^k within [-bound, bound]^k.

    Each proposal moves one coordinate by +-delta and is accepted with probability
    min(1, exp(logpost' - logpost)); outside the box the prior is zero, so it is rejected.
    init (snapped to the grid) defaults to all zeros.
    """
    k = model.features.shape[1]
    solver = QSolver(model)
    loglik = CritiqueLikelihood(solver, edges, good, cfg.alpha)
    limit = int(np.floor(cfg.bound / cfg.step + 1e-9))
    m = np.zeros(k, dtype=np.int64) if init is None else np.rint(np.asarray(init) / cfg.step)
    m = np.clip(m.astype(np.int64), -limit, limit)
    reward = model.reward(m * cfg.step)
    lp = loglik(reward)
    best_m, best_lp = m.copy(), lp
    coords = rng.integers(k, size=cfg.chain_length)
    signs = rng.choice(np.array([-1, 1]), size=cfg.chain_length)
    log_u = np.log(rng.random(cfg.chain_length))
    samples, accepted = [], 0
    for t in range(cfg.chain_length):
        i, sgn = coords[t], signs[t]
        if abs(m[i] + sgn) <= limit:
            proposal = reward + (sgn * cfg.step) * model.features[:, i]
            lp_new = loglik(proposal)
            if log_u[t] < lp_new - lp:
                m[i] += sgn
                reward, lp = proposal, lp_new
                accepted += 1
                if lp > best_lp:
                    best_m, best_lp = m.copy(), lp
        if t >= cfg.burn_in and (t - cfg.burn_in) % cfg.thin == 0:
            samples.append(m * cfg.step)
    samples_arr = np.array(samples)
    return BirlResult(
        success=True,
        status=f"{len(samples_arr)} samples, {len(loglik.edges)} informative critiques",
        mean=samples_arr.mean(axis=0),
        map=best_m * cfg.step,
        samples=samples_arr,
        acceptance_rate=accepted / cfg.chain_length,
    )
