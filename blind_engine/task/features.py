"""Edge features phi(s, a) of the task model and the linear reward R(s, a) = w . phi(s, a) (V-B).

An edge is judged by the end-effector's straight path between its two nodes, sampled at a few
points. Two sets: the paper's (end-effector position, plus, where the task's map has unknown
space, the share of the segment in it) and a richer one (the paper's position, radial-basis
functions over end-effector positions, the unknown share along and around the segment) that can
mark a region bad without condemning a whole half-space, so it needs fewer critiques.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from blind_engine.map.occupancy import UNKNOWN, OccupancyGrid

#: points sampled along an edge's end-effector segment (midpoints of equal sub-intervals)
SEGMENT_SAMPLES: int = 5

#: radius of the neighbourhood whose unknown share the rich set measures, metres (about the
#: forearm's length: the fetch_ros arm links are 0.12-0.22 m apart)
NEIGHBOURHOOD_RADIUS: float = 0.15


class FeatureMap(Protocol):
    """Features of edges given by their end-effector endpoints."""

    #: one name per feature, in column order
    names: tuple[str, ...]

    def __call__(self, ee_from: np.ndarray, ee_to: np.ndarray) -> np.ndarray:
        """Features (E, k) of edges whose end effector moves from ee_from (E, 3) to ee_to (E, 3)."""
        ...


def segment_points(ee_from: np.ndarray, ee_to: np.ndarray, n: int = SEGMENT_SAMPLES) -> np.ndarray:
    """Points (E, n, 3) at the midpoints of n equal parts of each segment."""
    s = (np.arange(n) + 0.5) / n
    a = np.asarray(ee_from, dtype=float)[:, None, :]
    b = np.asarray(ee_to, dtype=float)[:, None, :]
    return a + s[None, :, None] * (b - a)


def unknown_share(grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """Share (E,) of the points (E, n, 3) of each segment that lie in unknown space."""
    return (grid.state_at(points) == UNKNOWN).mean(axis=-1)


def linear_reward(weights: np.ndarray, features: np.ndarray) -> np.ndarray:
    """R(s, a) = w . phi(s, a) for every edge: features (E, k), weights (k,) -> (E,)."""
    weights = np.asarray(weights, dtype=float)
    if weights.shape != (features.shape[1],):
        raise ValueError(f"weights must have shape ({features.shape[1]},), got {weights.shape}")
    return features @ weights


@dataclass(frozen=True, eq=False)
class PaperFeatures:
    """The paper's set: end-effector position scaled to [0, 1] over the task model's nodes,
    plus (where the map has unknown space) the share of the segment in unobserved space."""

    #: lower corner of the box the positions are scaled over, metres, shape (3,)
    lower: np.ndarray
    #: upper corner, metres, shape (3,)
    upper: np.ndarray
    #: the observed map for the unknown-space feature, or None to leave it out
    grid: OccupancyGrid | None

    @property
    def names(self) -> tuple[str, ...]:
        """x, y, z and, with a map, unknown."""
        return ("x", "y", "z") + (("unknown",) if self.grid is not None else ())

    def __call__(self, ee_from: np.ndarray, ee_to: np.ndarray) -> np.ndarray:
        """Mean scaled position along the segment (E, 3), then the unknown share (E, 1)."""
        points = segment_points(ee_from, ee_to)
        scaled = (points.mean(axis=1) - self.lower) / (self.upper - self.lower)
        if self.grid is None:
            return scaled
        return np.column_stack([scaled, unknown_share(self.grid, points)])


@dataclass(frozen=True, eq=False)
class RbfFeatures:
    """The paper's scaled position, Gaussian bumps at centres spread over the nodes' end-effector
    positions, and the unknown share along the segment and within NEIGHBOURHOOD_RADIUS of it."""

    #: the paper's scaled mean position (x, y, z), so this set holds the paper's as a subset
    position: PaperFeatures
    #: bump centres, metres, shape (c, 3)
    centres: np.ndarray
    #: bump standard deviation, metres
    width: float
    #: the observed map for the unknown-space features
    grid: OccupancyGrid

    @property
    def names(self) -> tuple[str, ...]:
        """x, y, z, rbf0..rbf{c-1}, unknown, unknown_near."""
        rbf = (f"rbf{i}" for i in range(len(self.centres)))
        return (*self.position.names, *rbf, "unknown", "unknown_near")

    def __call__(self, ee_from: np.ndarray, ee_to: np.ndarray) -> np.ndarray:
        """Scaled position (E, 3), mean bump activation along the segment (E, c), unknown share,
        unknown share nearby."""
        points = segment_points(ee_from, ee_to)
        d2 = ((points[:, :, None, :] - self.centres[None, None]) ** 2).sum(axis=-1)
        rbf = np.exp(-0.5 * d2 / self.width**2).mean(axis=1)
        offsets = NEIGHBOURHOOD_RADIUS * np.vstack([np.eye(3), -np.eye(3)])
        around = (points[:, :, None, :] + offsets[None, None]).reshape(len(points), -1, 3)
        return np.column_stack(
            [
                self.position(ee_from, ee_to),
                rbf,
                unknown_share(self.grid, points),
                unknown_share(self.grid, around),
            ]
        )


def farthest_points(points: np.ndarray, n: int) -> np.ndarray:
    """n of the points (m, 3) spread out by farthest-point sampling from their centroid."""
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        raise ValueError("cannot place centres among zero points")
    chosen = [int(np.argmin(((points - points.mean(axis=0)) ** 2).sum(axis=1)))]
    dist = ((points - points[chosen[0]]) ** 2).sum(axis=1)
    for _ in range(min(n, len(points)) - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, ((points - points[chosen[-1]]) ** 2).sum(axis=1))
    return points[chosen]


def _scaled_position(points: np.ndarray, grid: OccupancyGrid | None) -> PaperFeatures:
    """The paper's set over the box of the nodes' positions (and the unknown share with a map)."""
    lower, upper = points.min(axis=0), points.max(axis=0)
    upper = np.maximum(upper, lower + 1e-3)
    return PaperFeatures(lower=lower, upper=upper, grid=grid)


def _paper(
    grid: OccupancyGrid, points: np.ndarray, n_centres: int, unknown_space: bool
) -> FeatureMap:
    return _scaled_position(points, grid if unknown_space else None)


def _rbf(
    grid: OccupancyGrid, points: np.ndarray, n_centres: int, unknown_space: bool
) -> FeatureMap:
    centres = farthest_points(points, n_centres)
    if len(centres) > 1:
        d = np.sqrt(((centres[:, None] - centres[None]) ** 2).sum(axis=-1))
        np.fill_diagonal(d, np.inf)
        width = float(np.median(d.min(axis=1)))
    else:
        width = 0.1
    position = _scaled_position(points, None)
    return RbfFeatures(position=position, centres=centres, width=max(width, 0.02), grid=grid)


FEATURE_SETS: dict[str, Callable[[OccupancyGrid, np.ndarray, int, bool], FeatureMap]] = {
    "paper": _paper,
    "rbf": _rbf,
}

#: the set `blind eval` uses unless told otherwise
DEFAULT_FEATURES: str = "rbf"


def make_features(
    name: str,
    grid: OccupancyGrid,
    points: np.ndarray,
    n_centres: int = 12,
    unknown_space: bool = True,
) -> FeatureMap:
    """Feature set `name` fitted to a task model whose nodes have end-effector positions points;
    `unknown_space` says whether the paper's set holds the unknown share (the rbf set always
    does)."""
    if name not in FEATURE_SETS:
        raise ValueError(f"unknown feature set {name!r}; choose one of {sorted(FEATURE_SETS)}")
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points must be a non-empty (n, 3) array, got {points.shape}")
    return FEATURE_SETS[name](grid, points, n_centres, unknown_space)
