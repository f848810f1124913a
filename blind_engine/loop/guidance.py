"""GuidanceSearch (Algorithm 1, line 5): the best start-to-goal path of the task model under the
learned reward, and its translation into timed end-effector targets for the motion planner."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import bellman_ford

from blind_engine.learning.likelihood import QSolver
from blind_engine.task.model import TaskModel


class PosteriorLearner(Protocol):
    """A reward learner with posterior samples, whose paths are ranked by their probability that
    every segment is good (BLIND under the segment likelihood)."""

    def sample_rewards(self) -> np.ndarray:
        """Edge rewards (S, E) under each posterior sample."""
        ...

    def path_scores(self, paths: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
        """Per path: log P(every segment good) under the posterior, and its fixed reward."""
        ...


@dataclass(frozen=True)
class RankedPath:
    """A candidate guidance path with its posterior score."""

    path: tuple[int, ...]
    #: log P(every segment good) under the posterior
    log_safe: float
    #: fixed reward along it (lengths, switches, known-bad edges)
    fixed: float

    @property
    def score(self) -> float:
        """What the guidance maximises: log P(all good) plus the fixed reward."""
        return self.log_safe + self.fixed


@dataclass(frozen=True, eq=False)
class Guidance:
    """A guidance path P with the waypoint index each of its nodes is pinned to."""

    #: node indices from start to goal
    path: tuple[int, ...]
    #: edge index of each step of the path, shape (len(path) - 1,)
    edges: np.ndarray
    #: waypoint index of each node, strictly increasing from 0 to n_steps, shape (len(path),)
    steps: np.ndarray
    #: end-effector position of each node, metres, shape (len(path), 3)
    positions: np.ndarray
    #: end-effector rotation of each node, shape (len(path), 3, 3), or None
    rotations: np.ndarray | None

    @property
    def segment_steps(self) -> tuple[tuple[int, int], ...]:
        """(start_step, end_step) of each segment, i.e. of each edge of P."""
        return tuple((int(a), int(b)) for a, b in zip(self.steps[:-1], self.steps[1:], strict=True))


def bellman_ford_path(model: TaskModel, reward: np.ndarray) -> tuple[int, ...]:
    """Highest-reward node path start -> goal by Bellman-Ford on costs -reward (Sec. V-C)."""
    n = model.n_nodes
    costs = sp.csr_matrix((-np.asarray(reward, dtype=float), (model.src, model.dst)), shape=(n, n))
    dist, pred = bellman_ford(costs, directed=True, indices=model.start, return_predecessors=True)
    if not np.isfinite(dist[model.goal]):
        raise ValueError(f"goal {model.goal} is unreachable from start {model.start}")
    path = [model.goal]
    while path[-1] != model.start:
        path.append(int(pred[path[-1]]))
    return tuple(reversed(path))


def best_paths(model: TaskModel, rewards: np.ndarray) -> list[tuple[int, ...]]:
    """The highest-reward start -> goal path under each row of rewards (S, E), by one batched
    exact DP (the same optimum Bellman-Ford finds, Sec. V-C) and a greedy walk along argmax Q."""
    solver = QSolver(model)
    Q, _ = solver.solve(np.atleast_2d(rewards))
    first = np.zeros(model.n_nodes, dtype=np.int64)
    count = np.zeros(model.n_nodes, dtype=np.int64)
    first[model.src] = solver.group_start
    count[model.src] = solver.group_end - solver.group_start
    width = int(count.max())
    rows = np.arange(len(Q))
    at = np.full(len(Q), model.start)
    paths = [at]
    while np.any(at != model.goal):
        cols = first[at][:, None] + np.arange(width)[None]
        valid = np.arange(width)[None] < count[at][:, None]
        q = np.where(valid, Q[rows[:, None], np.minimum(cols, model.n_edges - 1)], -np.inf)
        edge = cols[rows, np.argmax(q, axis=1)]
        at = np.where(at == model.goal, at, model.dst[np.minimum(edge, model.n_edges - 1)])
        paths.append(at)
    stacked = np.stack(paths, axis=1)
    return [_trim(row, model.goal) for row in stacked]


def _trim(row: np.ndarray, goal: int) -> tuple[int, ...]:
    """A node sequence up to its first arrival at the goal."""
    end = int(np.argmax(row == goal))
    return tuple(int(v) for v in row[: end + 1])


def ranked_paths(model: TaskModel, learner: PosteriorLearner) -> list[RankedPath]:
    """GuidanceSearch on the posterior: the best path of each posterior sample and of their mean
    reward, and every G_exp trajectory's own path, ranked by their probability that every
    segment is good (plus their fixed reward); ties go to the shorter fixed cost, then to the
    smaller node indices.

    The per-sample search sums each edge's log P(good), which counts the cells of a shared node
    in both of its edges, so its optimum need not be the likeliest path; the trajectories
    themselves are scored exactly as well (before any critique the search finds one path)."""
    rewards = learner.sample_rewards()
    candidates = best_paths(model, np.vstack([rewards, rewards.mean(axis=0)]))
    unique = sorted(set(candidates) | set(model.trajectory_paths()))
    log_safe, fixed = learner.path_scores(unique)
    ranked = [
        RankedPath(p, float(s), float(f)) for p, s, f in zip(unique, log_safe, fixed, strict=True)
    ]
    return sorted(ranked, key=lambda r: (-round(r.score, 9), -round(r.fixed, 9), r.path))


def pin_steps(times: np.ndarray, n_steps: int) -> np.ndarray:
    """Waypoint indices (m,) proportional to times in [0, 1], strictly increasing, 0 and n_steps
    at the ends; raises if n_steps < m - 1."""
    m = len(times)
    if n_steps < m - 1:
        raise ValueError(f"{m} guidance nodes need at least {m - 1} steps, got {n_steps}")
    steps = np.rint(np.asarray(times, dtype=float) * n_steps).astype(np.int64)
    steps[0], steps[-1] = 0, n_steps
    for k in range(1, m - 1):
        steps[k] = max(steps[k], steps[k - 1] + 1)
    for k in range(m - 2, 0, -1):
        steps[k] = min(steps[k], steps[k + 1] - 1)
    return steps


def make_guidance(model: TaskModel, path: tuple[int, ...], n_steps: int) -> Guidance:
    """Guidance for a trajectory of n_steps + 1 waypoints: each node of the path is pinned to the
    waypoint proportional to its time (grid cells: to its position along the path)."""
    idx = np.asarray(path)
    times = model.times[idx] if model.times is not None else np.linspace(0.0, 1.0, len(idx))
    return Guidance(
        path=tuple(int(v) for v in path),
        edges=model.edge_ids(path),
        steps=pin_steps(times, n_steps),
        positions=model.positions[idx],
        rotations=None if model.rotations is None else model.rotations[idx],
    )
