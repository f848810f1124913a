"""Workspace cells of BLIND's safety reward: how far the robot's body reaches into each cell of a
lattice along a motion (the paper's position features, Sec. V-B, taken over the whole arm).

A hidden obstacle occupies some cells; a segment is unsafe when any part of the arm enters one.
The cells are a regular lattice over the space the experience graph's configurations occupy,
widened by a margin. A body point (a sphere centre of a moving link) activates the eight cells
around it with trilinear weights, and a motion activates each cell with the largest weight any
of its points gives it, so a cell the arm passes through has activation ~1 and one it stays a
cell's width away from has 0.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: configurations (m, dof) -> body points (m, P, 3), metres
BodyPoints = Callable[[np.ndarray], np.ndarray]

_CORNERS = np.array(list(itertools.product((0, 1), repeat=3)))


@dataclass(frozen=True)
class CellCfg:
    """The lattice and how motions are sampled on it."""

    #: lattice spacing, metres (the Box's glass walls are 4 cm thick; its lid-to-wall gap above
    #: the start ~0.2 m)
    spacing: float = 0.1
    #: the lattice extends this far beyond the graph's body points, metres
    margin: float = 0.3
    #: configurations sampled along a motion (a graph edge or a candidate's segment), ends included
    samples: int = 5
    #: activations below this are dropped (the matrices stay sparse)
    floor: float = 0.05

    def __post_init__(self) -> None:
        if not (self.spacing > 0 and self.margin >= 0 and self.samples >= 2):
            raise ValueError(f"need spacing > 0, margin >= 0 and samples >= 2, got {self}")


@dataclass(frozen=True, eq=False)
class BodyCells:
    """A lattice of cells and the body points whose motion activates them."""

    #: centre of cell (0, 0, 0), metres, shape (3,)
    origin: np.ndarray
    #: cells along x, y, z
    shape: tuple[int, int, int]
    spacing: float
    #: configurations -> body points
    body: BodyPoints
    #: samples per motion and activation floor
    cfg: CellCfg

    @property
    def n_features(self) -> int:
        """Number of cells K."""
        return int(np.prod(self.shape))

    def centres(self) -> np.ndarray:
        """Cell centres, metres, (K, 3), in column order."""
        index = np.stack(np.unravel_index(np.arange(self.n_features), self.shape), axis=1)
        return self.origin + index * self.spacing

    def activate(self, points: np.ndarray) -> sp.csr_matrix:
        """Activations (m, K) of the cells by m motions with body points (m, p, 3)."""
        m, p = points.shape[:2]
        u = (points.reshape(-1, 3) - self.origin) / self.spacing
        base = np.floor(u).astype(np.int64)
        frac = u - base
        corner = base[:, None, :] + _CORNERS[None]
        weight = np.prod(np.where(_CORNERS[None] == 1, frac[:, None], 1 - frac[:, None]), axis=-1)
        inside = np.all((corner >= 0) & (corner < np.array(self.shape)), axis=-1)
        keep = inside & (weight >= self.cfg.floor)
        rows = np.repeat(np.arange(m), p * 8).reshape(-1, 8)[keep]
        cols = np.ravel_multi_index(tuple(corner[keep].T), self.shape)
        values = weight[keep]
        K = self.n_features
        key = rows * K + cols
        order = np.argsort(key, kind="stable")
        key, values = key[order], values[order]
        first = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]])) if len(key) else key
        peak = np.maximum.reduceat(values, first) if len(key) else values
        unique = key[first]
        return sp.csr_matrix((peak, (unique // K, unique % K)), shape=(m, K))

    def motions(self, starts: np.ndarray, ends: np.ndarray) -> sp.csr_matrix:
        """Activations (m, K) of straight joint-space motions starts (m, dof) -> ends."""
        s = np.linspace(0.0, 1.0, self.cfg.samples)[None, :, None]
        configs = starts[:, None] + s * (ends - starts)[:, None]
        return self.along(configs)

    def along(self, configs: np.ndarray) -> sp.csr_matrix:
        """Activations (m, K) of m motions through configurations (m, samples, dof)."""
        m, n, dof = configs.shape
        points = self.body(configs.reshape(-1, dof))
        return self.activate(points.reshape(m, n * points.shape[1], 3))


def resample(trajectory: np.ndarray, steps: tuple[tuple[int, int], ...], n: int) -> np.ndarray:
    """n configurations evenly spread (in waypoint index) over each segment (a, b) of a
    trajectory (T+1, dof), ends included: (segments, n, dof)."""
    t = np.array([np.linspace(a, b, n) for a, b in steps])
    i = np.minimum(np.floor(t).astype(np.int64), len(trajectory) - 2)
    frac = (t - i)[..., None]
    return (1 - frac) * trajectory[i] + frac * trajectory[i + 1]


def fit_cells(configs: np.ndarray, body: BodyPoints, cfg: CellCfg) -> BodyCells:
    """The lattice over the body points of configurations (n, dof), widened by cfg.margin."""
    points = body(np.asarray(configs, dtype=float)).reshape(-1, 3)
    lower = points.min(axis=0) - cfg.margin
    upper = points.max(axis=0) + cfg.margin
    shape = tuple(int(s) for s in np.ceil((upper - lower) / cfg.spacing).astype(int) + 1)
    return BodyCells(origin=lower, shape=shape, spacing=cfg.spacing, body=body, cfg=cfg)
