"""Q* by exact DP on the task DAG and the critique likelihood of Sec. V-B, in log space, for one
reward vector or a batch of them (one per chain of PolicyWalk, or per posterior sample)."""

from __future__ import annotations

import numpy as np

from blind_engine.learning._dp import q_values
from blind_engine.task.model import TaskModel


class QSolver:
    """Exact Q* of a TaskModel (deterministic, undiscounted, V(goal) = 0) in one compiled pass
    over its edges, which the model keeps in DP order (`_dp.q_values`), for one reward vector or
    a batch laid out edge-major."""

    def __init__(self, model: TaskModel) -> None:
        self.model = model
        src = model.src
        first = np.concatenate([[True], src[1:] != src[:-1]])
        group = np.cumsum(first) - 1
        starts = np.flatnonzero(first)
        self.group_start = starts[group]
        self.group_end = np.append(starts[1:], len(src))[group]

    def solve(self, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q (E,) of every edge and V (n,) of every node under edge rewards (E,), or Q (C, E) and
        V (C, n) under a batch of rewards (C, E)."""
        reward = np.asarray(reward, dtype=float)
        if reward.ndim == 1:
            Q, V = self.solve_edge_major(reward[:, None])
            return Q[:, 0], V[:, 0]
        Q, V = self.solve_edge_major(np.ascontiguousarray(reward.T))
        return np.ascontiguousarray(Q.T), np.ascontiguousarray(V.T)

    def solve_edge_major(self, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q (E, C) and V (n, C) under a batch of rewards laid out edge-major, (E, C)."""
        return q_values(reward, self.model.src, self.model.dst, self.model.n_nodes)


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

    def __call__(self, reward: np.ndarray) -> float | np.ndarray:
        """Log-likelihood of the critiques under edge rewards (E,), or (C,) of a batch of rewards
        laid out edge-major, (E, C)."""
        reward = np.asarray(reward, dtype=float)
        if reward.ndim == 1:
            if not len(self.edges):
                return 0.0
            Q, _ = self.solver.solve(reward)
            axis, valid, others = -1, self.valid, self.others
        else:
            if not len(self.edges):
                return np.zeros(reward.shape[1])
            Q, _ = self.solver.solve_edge_major(reward)
            axis, valid, others = 1, self.valid[:, :, None], self.others[:, :, None]
        scores = self.alpha * Q[self.alternatives]
        total = _masked_logsumexp(scores, valid, axis)
        good = self.alpha * Q[self.edges]
        bad = _masked_logsumexp(scores, others, axis)
        good_mask = self.good if reward.ndim == 1 else self.good[:, None]
        value = np.where(good_mask, good, bad).sum(axis=0) - total.sum(axis=0)
        return float(value) if reward.ndim == 1 else value


def _masked_logsumexp(x: np.ndarray, mask: np.ndarray, axis: int) -> np.ndarray:
    """log sum_j exp(x) over the j of `axis` where mask (scipy's is 10x slower here)."""
    x = np.where(mask, x, -np.inf)
    top = x.max(axis=axis, keepdims=True)
    return (top + np.log(np.exp(x - top).sum(axis=axis, keepdims=True))).squeeze(axis)
