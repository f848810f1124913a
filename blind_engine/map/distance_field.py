"""Signed distance to the occupied voxels of the robot's map, interpolated at many points at once.

The planner keeps clear of what it observed and treats unknown space as free, so the field is the
signed distance to the union of the occupied voxel boxes only. `scipy.ndimage`'s Euclidean
distance transform finds, for every voxel centre, the nearest voxel of the other kind (outside:
occupied; inside: free); a query point takes the closest of the boxes found for the 8 voxel
centres around it, which is exact except where the nearest boxes of all 8 centres miss the
point's own nearest box (measured against coal in the benchmark notes).

That exact query costs ~1.5 us a point. A packed float32 table of the value and gradient at every
voxel centre answers in ~0.05 us: the nearest centre's value plus its gradient times the offset
(first order; exact along a face, within twice the offset of the exact value elsewhere, since the
field is 1-Lipschitz). Callers ask for the exact value only where it decides something (`refine`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from blind_engine.map._field import Field
from blind_engine.map.occupancy import OCCUPIED, OccupancyGrid

#: value of the field when the map holds no occupied voxel, metres (farther than any query cares)
FAR: float = 100.0

#: half a voxel's diagonal, in voxels (sqrt(3) / 2, rounded up): the farthest a point is from its
#: nearest voxel centre, so (the field being 1-Lipschitz) how far below that centre's value the
#: point's value may lie
HALF_DIAGONAL: float = 0.87


@dataclass(frozen=True)
class DistanceFieldCfg:
    """How the field is built."""

    #: free space added on every side of the grid before the transform, metres; beyond it the
    #: field is extrapolated by the distance to the padded grid (a lower bound of the truth)
    padding: float = 0.3


class DistanceField:
    """Signed distance (metres) to the occupied voxels of an `OccupancyGrid`; negative inside."""

    def __init__(self, grid: OccupancyGrid, cfg: DistanceFieldCfg | None = None) -> None:
        cfg = cfg or DistanceFieldCfg()
        if cfg.padding < 0:
            raise ValueError(f"padding must be non-negative, got {cfg.padding}")
        res = float(grid.resolution)
        pad = int(np.ceil(cfg.padding / res))
        occupied = np.pad(grid.states == OCCUPIED, pad, constant_values=False)
        self.resolution = res
        #: centre of voxel (0, 0, 0) of the padded grid, metres
        self.first_centre = grid.origin + (0.5 - pad) * res
        self.shape = occupied.shape
        self._upper = self.first_centre + (np.array(self.shape) - 1) * res
        self.values, nearest = _signed_distance(occupied, res)
        self._values_flat = self.values.reshape(-1)
        self._strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1])
        #: centre of the nearest voxel of the other kind, per voxel (flat); None if one kind only
        self._nearest = None
        #: value and gradient at every voxel centre, float32 (voxels, 4); None if one kind only
        self._table = None
        if nearest is not None:
            self._nearest = np.ascontiguousarray(self.first_centre + nearest.reshape(3, -1).T * res)
            centres = self.first_centre + np.indices(self.shape).reshape(3, -1).T * res
            self._table = _centre_table(centres, self._values_flat, self._nearest, res)
        #: lower bound of the distance at the border of the padded grid, metres
        if self._nearest is None:  # one kind only: FAR everywhere (or -FAR)
            self.padding = float(self.values.flat[0])
        else:
            self.padding = max(pad - 1, 0) * res
        self._kernel = Field(*self.arrays())

    def query(
        self, points: np.ndarray, near: float = np.inf, refine: float | np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (...,) and its gradient (..., 3) at points (..., 3).

        Points that are surely farther than `near` (by the value of their nearest voxel centre,
        less half a voxel diagonal) and points outside the padded grid get a lower bound of
        their distance instead, with a zero gradient or the direction away from the grid. Of
        the others, those surely farther than `refine` (a number or one per point; default
        `near`) read the table (`table_query`); the rest get the exact value.
        """
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        p = points.reshape(-1, 3)
        refine = near if refine is None else refine
        near = np.broadcast_to(np.asarray(near, dtype=float), lead).reshape(-1)
        refine = np.broadcast_to(np.asarray(refine, dtype=float), lead).reshape(-1)
        value, grad = self._kernel.query(p, near, refine)
        return value.reshape(lead), grad.reshape((*lead, 3))

    def sphere_query(
        self,
        hubs: np.ndarray,
        hub_radius: np.ndarray,
        group: np.ndarray,
        centres: np.ndarray,
        radius: np.ndarray,
        near: float,
        refine: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (M, K) of spheres to the map, and their gradients (M, K, 3), at M
        configurations: spheres of radius (K,) at centres (M, K, 3), grouped by `group` (K,)
        under bounding spheres of hub_radius (H,) at hubs (M, H, 3).

        A sphere whose bounding sphere is at least `near` away (by `lower_bound`) reads that
        bound with a zero gradient; the others are queried at `near` raised by the largest of
        their radii, exactly below `refine` (M, K) raised by their own radius (default: below
        that raised near). One compiled pass (`_field.cpp`); numpy's gathers cost more than
        the queries.
        """
        return self._kernel.sphere_query(
            hubs, hub_radius, group, centres, radius, float(near), refine
        )

    def lower_bound(self, points: np.ndarray) -> np.ndarray:
        """A lower bound (...,) of the signed distance at points (..., 3), within twice half a
        voxel diagonal of it: the nearest voxel centre's value less half the diagonal (outside
        the padded grid, as `query`)."""
        points = np.asarray(points, dtype=float)
        p = points.reshape(-1, 3)
        clamped = np.minimum(np.maximum(p, self.first_centre), self._upper)
        gap = p - clamped
        outside = np.sqrt(np.einsum("ka,ka->k", gap, gap))
        if self._table is None:
            return (self.padding + outside).reshape(points.shape[:-1])
        flat, _ = self._nearest_centre(clamped)
        inside = self._values_flat[flat] - HALF_DIAGONAL * self.resolution
        return np.where(outside > 0, self.padding + outside, inside).reshape(points.shape[:-1])

    def arrays(self) -> tuple:
        """The field for compiled code: centre values (n,), nearest centres of the other kind
        (n, 3) and the table (n, 4) (both empty if one kind only), first and last centre, shape,
        voxel size, padding."""
        mixed = self._nearest is not None
        return (
            self._values_flat,
            self._nearest if mixed else np.zeros((0, 3)),
            self._table if mixed else np.zeros((0, 4), dtype=np.float32),
            self.first_centre,
            self._upper,
            np.array(self.shape),
            self.resolution,
            self.padding,
        )

    def table_query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (...,) and gradient (..., 3) read from the table at points (..., 3):
        within `2 * HALF_DIAGONAL * resolution` of the exact value (and exact along a voxel face);
        outside the padded grid a lower bound, as `query`."""
        return self.query(points, refine=-np.inf)

    def _nearest_centre(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat index (k,) of the voxel centre nearest to each point (k, 3) of the padded grid,
        and the point's offset from it (k, 3)."""
        u = np.rint((p - self.first_centre) / self.resolution)
        np.clip(u, 0, np.array(self.shape) - 1, out=u)
        return u.astype(np.int64) @ self._strides, p - self.first_centre - u * self.resolution

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) at points (..., 3)."""
        return self.query(points)[0]


def _centre_table(
    centres: np.ndarray, values: np.ndarray, nearest: np.ndarray, res: float
) -> np.ndarray:
    """Value and gradient (voxels, 4) float32 at voxel centres (voxels, 3) of signed distances
    `values` to the nearest voxel boxes of the other kind, centred at `nearest` (voxels, 3)."""
    h = 0.5 * res
    gap = centres - np.minimum(np.maximum(centres, nearest - h), nearest + h)
    # a centre is at least half a voxel from any box of the other kind, so gap is never zero
    direction = gap / np.sqrt(np.einsum("ka,ka->k", gap, gap))[:, None]
    table = np.empty((len(values), 4), dtype=np.float32)
    table[:, 0] = values
    table[:, 1:] = np.where(values[:, None] < 0, -direction, direction)
    return table


def _signed_distance(occupied: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance from each voxel centre to the nearest voxel box of the other kind, and
    that box's index (3, nx, ny, nz); None when the grid holds one kind only."""
    if not occupied.any():
        return np.full(occupied.shape, FAR), None
    if occupied.all():
        return np.full(occupied.shape, -FAR), None
    out, near_out = _distance_to_boxes(~occupied, res)
    inside, near_in = _distance_to_boxes(occupied, res)
    return np.where(occupied, -inside, out), np.where(occupied, near_in, near_out)


def _distance_to_boxes(mask: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance from the centres where mask is true to the nearest voxel box where it is false,
    and the index of that voxel."""
    _, nearest = ndimage.distance_transform_edt(mask, return_indices=True)
    grid = np.indices(mask.shape)
    gap = np.maximum(np.abs(grid - nearest) * res - 0.5 * res, 0.0)
    return np.sqrt(np.sum(gap**2, axis=0)), nearest.astype(np.int32)
