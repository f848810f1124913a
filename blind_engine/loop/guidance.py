"""GuidanceSearch (Algorithm 1, line 5): the best start-to-goal path of the task model under the
learned reward, and its translation into timed end-effector targets for the motion planner."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import bellman_ford

from blind_engine.task.model import TaskModel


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
