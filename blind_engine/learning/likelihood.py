"""Q* by exact DP on the task DAG and the critique likelihood of Sec. V-B, in log space."""

from __future__ import annotations

import numpy as np

from blind_engine.task.model import TaskModel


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
