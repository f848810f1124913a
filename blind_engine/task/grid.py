"""The grid task model of the baselines ([9] extended to 3-D): cells of a workspace grid.

Cells are cubes of `resolution` over the end effector's start and goal positions widened by
`margin` (widened a cell at a time, up to `max_margin`, while the start cannot reach the goal
inside it), minus cells whose centre is within `clearance` of an observed obstacle. Cells are
26-connected, and an edge u -> v is kept only if it brings the goal nearer along the grid
(Dijkstra distance over the 26-connected free cells) by at least `progress` times its length,
so the model is a DAG in which every cell reaches the goal (its Dijkstra predecessor makes
full progress) and paths can still bend around observed obstacles.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from blind_engine.map.distance_field import DistanceField
from blind_engine.task.features import FeatureMap
from blind_engine.task.model import TaskModel


@dataclass(frozen=True)
class GridCfg:
    """Resolution and extent of the workspace grid."""

    #: cell edge, metres (0.1: ~900 cells around Box's start and goal)
    resolution: float = 0.1
    #: extent added on every side of the start/goal bounding box, metres
    margin: float = 0.3
    #: largest margin tried when the start cannot reach the goal within `margin`, metres; Stove
    #: (dishwasher to sink) connects only from 0.4 (none of variations 0-7 at 0.3; all 20 build,
    #: ~1000 cells), Box at 0.3
    max_margin: float = 1.0
    #: cells whose centre is closer than this to an observed obstacle are left out, metres
    clearance: float = 0.05
    #: an edge must bring the goal at least this share of its length nearer; 0.5 keeps paths
    #: within twice the grid distance (shorter chains: faster DP, fewer wandering paths)
    progress: float = 0.5

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and 0 <= self.margin <= self.max_margin):
            raise ValueError(f"need resolution > 0 and 0 <= margin <= max_margin, got {self}")


_OFFSETS = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)])


def grid_task_model(
    field: DistanceField,
    start: np.ndarray,
    goal: np.ndarray,
    start_pose: np.ndarray,
    goal_pose: np.ndarray,
    make_features: Callable[[np.ndarray], FeatureMap],
    length_weight: float,
    cfg: GridCfg,
) -> TaskModel:
    """The grid MDP between the end effector's start and goal (poses (4, 4); configs (8,)).

    Nodes: the free cells, then start, then goal. The start links to the cells within one cell
    diagonal of its position, those cells to the goal likewise; no edges enter the start.
    """
    p_start, p_goal = start_pose[:3, 3], goal_pose[:3, 3]
    margin = cfg.margin
    while True:
        cells = _grid_dag(field, p_start, p_goal, margin, cfg)
        if cells is not None:
            break
        if margin + cfg.resolution > cfg.max_margin + 1e-9:
            raise ValueError(
                f"the goal {p_goal} cannot be reached from the start {p_start} on the grid "
                f"within a margin of {cfg.max_margin} m"
            )
        margin += cfg.resolution
    src, dst, positions = cells
    n_live = len(positions)
    fmap = make_features(positions)
    configs = np.full((n_live, len(start)), np.nan)
    configs[-2], configs[-1] = start, goal
    return TaskModel(
        positions=positions,
        rotations=None,
        configs=configs,
        times=None,
        src=src,
        dst=dst,
        features=fmap(positions[src], positions[dst]),
        feature_names=fmap.names,
        edge_length=np.linalg.norm(positions[dst] - positions[src], axis=1),
        length_weight=length_weight,
        start=n_live - 2,
        goal=n_live - 1,
    )


def _grid_dag(
    field: DistanceField, p_start: np.ndarray, p_goal: np.ndarray, margin: float, cfg: GridCfg
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(src, dst, positions) of the goal-descending cell DAG in the box widened by margin, or
    None when the start cannot reach the goal in it."""
    res = cfg.resolution
    lo = np.minimum(p_start, p_goal) - margin
    n = np.maximum(np.ceil((np.maximum(p_start, p_goal) + margin - lo) / res).astype(int), 1)
    idx = np.indices(n).reshape(3, -1).T
    centres = lo + (idx + 0.5) * res
    keep = field.distance(centres) >= cfg.clearance
    cell_of = np.full(n, -1)
    cell_of[tuple(idx[keep].T)] = np.arange(keep.sum())
    cells, centres = idx[keep], centres[keep]
    m = len(cells)
    nb = cells[:, None, :] + _OFFSETS[None]
    inside = np.all((nb >= 0) & (nb < n), axis=2)
    u, o = np.nonzero(inside)
    v = cell_of[tuple(nb[u, o].T)]
    u, v = u[v >= 0], v[v >= 0]
    step = np.linalg.norm(centres[v] - centres[u], axis=1)
    reach = np.sqrt(3) * res
    near_goal = np.flatnonzero(np.linalg.norm(centres - p_goal, axis=1) <= reach)
    near_start = np.flatnonzero(np.linalg.norm(centres - p_start, axis=1) <= reach)
    if not (len(near_goal) and len(near_start)):
        raise ValueError(
            f"no free cell within {reach:.3f} m of the start {p_start} or goal {p_goal}"
        )
    # geodesic distance to the goal: Dijkstra from a virtual goal node m (the grid is symmetric)
    links = sp.csr_matrix(
        (
            np.concatenate([step, np.linalg.norm(centres[near_goal] - p_goal, axis=1) + 1e-9]),
            (np.concatenate([u, np.full(len(near_goal), m)]), np.concatenate([v, near_goal])),
        ),
        shape=(m + 1, m + 1),
    )
    dist = dijkstra(links, directed=True, indices=m)[:m]
    # cells that cannot reach the goal (isolated pockets of free space) are dropped
    live = np.append(np.isfinite(dist), [True, True])
    if not live[near_start].any():
        return None
    both = live[u] & live[v]
    u, v, step = u[both], v[both], step[both]
    down = dist[u] - dist[v] >= cfg.progress * step
    src = np.concatenate([u[down], near_goal, np.full(len(near_start), m)])
    dst = np.concatenate([v[down], np.full(len(near_goal), m + 1), near_start])
    positions = np.vstack([centres, p_start, p_goal])
    ok = live[src] & live[dst]
    src, dst = src[ok], dst[ok]
    renumber = np.cumsum(live) - 1
    return renumber[src], renumber[dst], positions[live]
