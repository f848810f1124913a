"""The discrete task model of Sec. V-A: a deterministic MDP on a DAG of end-effector states.

Transitions are deterministic: an edge is an action. Built on the experience graph
(`blind_engine.task.experience`) or on a workspace grid (`blind_engine.task.grid`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from blind_engine.task.features import linear_reward


@dataclass(frozen=True, eq=False)
class TaskModel:
    """A deterministic MDP on a DAG: nodes with end-effector poses, edges (actions) with features.

    Edges are stored sorted by the source's height (longest edge count to the goal), then by
    source, so the exact DP of Q* is one pass in edge order: every node's edges out come before
    any edge into it.
    """

    #: end-effector position of each node, metres, shape (n, 3)
    positions: np.ndarray
    #: end-effector rotation of each node, shape (n, 3, 3), or None (grid cells)
    rotations: np.ndarray | None
    #: joint configuration of each node, shape (n, 8); NaN where a node has none (grid cells)
    configs: np.ndarray
    #: normalised time in [0, 1] of each node, shape (n,), or None (times follow path order)
    times: np.ndarray | None
    #: source node of each edge, shape (E,)
    src: np.ndarray
    #: destination node of each edge, shape (E,)
    dst: np.ndarray
    #: phi(s, a) of each edge, shape (E, k)
    features: np.ndarray
    #: names of the feature columns
    feature_names: tuple[str, ...]
    #: distance moved along each edge (joint space rad for the graph, metres for the grid), (E,)
    edge_length: np.ndarray
    #: fixed reward per unit of edge_length, subtracted so equal-valued paths prefer short ones
    length_weight: float
    #: index of the start node
    start: int
    #: index of the goal node
    goal: int
    #: source trajectory of each node of G_exp, shape (n,), -1 for the start, the goal and grid
    #: cells; None: no node belongs to a trajectory
    trajectory_ids: np.ndarray | None = None
    #: fixed reward subtracted per edge between two trajectories' waypoints (a switch)
    switch_cost: float = 0.0
    #: activations of the workspace cells by each edge's motion (`blind_engine.task.cells`),
    #: shape (E, K), or None (only the segment likelihood needs them)
    cells: sp.csr_matrix | None = None
    #: the G_exp trajectories the nodes come from, uniformly timed, shape (M, T+1, 8), or None
    #: (grid; or a model that does not keep them)
    trajectories: np.ndarray | None = None
    #: whether each edge switches trajectory, shape (E,) (derived)
    switches: np.ndarray = field(init=False, repr=False)
    #: src * n + dst of the edges, sorted, and the edge index of each (derived, for lookups)
    edge_keys: np.ndarray = field(init=False, repr=False)
    edge_order: np.ndarray = field(init=False, repr=False)
    #: longest edge count from each node to the goal, shape (n,) (derived)
    height: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n, E = len(self.positions), len(self.src)
        if self.features.shape != (E, len(self.feature_names)) or self.dst.shape != (E,):
            raise ValueError(
                f"{E} edges need dst ({E},) and features ({E}, {len(self.feature_names)}), "
                f"got {self.dst.shape} and {self.features.shape}"
            )
        if not (0 <= self.start < n and 0 <= self.goal < n):
            raise ValueError(f"start {self.start} and goal {self.goal} must be nodes of 0..{n - 1}")
        pairs = self.src.astype(np.int64) * n + self.dst
        if len(np.unique(pairs)) != E:
            raise ValueError("edges must be unique (src, dst) pairs")
        if self.cells is not None and self.cells.shape[0] != E:
            raise ValueError(f"{E} edges need cells with {E} rows, got {self.cells.shape}")
        height = _heights(n, self.src, self.dst, self.goal)
        order = np.lexsort((self.src, height[self.src]))
        for name in ("src", "dst", "features", "edge_length"):
            object.__setattr__(self, name, np.asarray(getattr(self, name))[order])
        if self.cells is not None:
            object.__setattr__(self, "cells", sp.csr_matrix(self.cells)[order])
        ids = self.trajectory_ids
        switches = np.zeros(E)
        if ids is not None:
            a, b = ids[self.src], ids[self.dst]
            switches = ((a >= 0) & (b >= 0) & (a != b)).astype(float)
        object.__setattr__(self, "switches", switches)
        keys = self.src.astype(np.int64) * n + self.dst
        object.__setattr__(self, "edge_order", np.argsort(keys))
        object.__setattr__(self, "edge_keys", keys[self.edge_order])
        object.__setattr__(self, "height", height)

    @property
    def n_nodes(self) -> int:
        """Number of states."""
        return len(self.positions)

    @property
    def n_edges(self) -> int:
        """Number of actions over all states."""
        return len(self.src)

    def reward(self, weights: np.ndarray) -> np.ndarray:
        """Edge rewards (E,): w . phi(s, a) minus the fixed costs (`fixed_reward`)."""
        linear = linear_reward(weights, self.features) - self.length_weight * self.edge_length
        return linear - self.switch_cost * self.switches

    @property
    def fixed_reward(self) -> np.ndarray:
        """The reward every edge has whatever is learned (E,): minus length_weight per unit of its
        length and switch_cost if it switches trajectory, so that among paths a learner cannot
        tell apart the short ones that stay on one planned trajectory win."""
        return -self.length_weight * self.edge_length - self.switch_cost * self.switches

    def trajectory_paths(self) -> list[tuple[int, ...]]:
        """Each G_exp trajectory's own path: start, its waypoints in time order, goal (none
        without trajectory_ids)."""
        ids = self.trajectory_ids
        if ids is None or self.times is None:
            return []
        paths = []
        for j in np.unique(ids[ids >= 0]):
            nodes = np.flatnonzero(ids == j)
            nodes = nodes[np.argsort(self.times[nodes], kind="stable")]
            paths.append((self.start, *(int(v) for v in nodes), self.goal))
        return paths

    def edge_ids(self, path: tuple[int, ...]) -> np.ndarray:
        """Indices of the edges along a node path."""
        nodes = np.asarray(path, dtype=np.int64)
        return self.edge_index(nodes[:-1], nodes[1:])

    def edge_index(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Indices of the edges src -> dst (arrays of node ids); ValueError if one is missing."""
        src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
        keys = src * self.n_nodes + dst
        at = np.minimum(np.searchsorted(self.edge_keys, keys), self.n_edges - 1)
        found = self.edge_keys[at] == keys
        if not np.all(found):
            a, b = int(src[~found][0]), int(dst[~found][0])
            raise ValueError(f"the task model has no edge {(a, b)}")
        return self.edge_order[at]


def _heights(n: int, src: np.ndarray, dst: np.ndarray, goal: int) -> np.ndarray:
    """Longest edge count from each node to the goal; raises if not a DAG or goal unreachable."""
    out_deg = np.bincount(src, minlength=n)
    order = np.argsort(dst, kind="stable")
    starts = np.searchsorted(dst[order], np.arange(n + 1))
    height = np.full(n, -1, dtype=np.int64)
    remaining = out_deg.copy()
    height[goal] = 0
    if out_deg[goal]:
        raise ValueError(f"the goal {goal} must have no out-edges, it has {out_deg[goal]}")
    frontier, done = [goal], 0
    while frontier:
        v = frontier.pop()
        done += 1
        for e in order[starts[v] : starts[v + 1]]:
            u = src[e]
            height[u] = max(height[u], height[v] + 1)
            remaining[u] -= 1
            if remaining[u] == 0:
                frontier.append(int(u))
    if done != n:
        stuck = np.flatnonzero(remaining > 0)[:10]
        raise ValueError(f"not a DAG whose every node reaches the goal: e.g. nodes {stuck}")
    return height
