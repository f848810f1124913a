"""Signed distance to the occupied voxels of the robot's map, interpolated at many points at once.

The planner keeps clear of what it observed and treats unknown space as free, so the field is the
signed distance to the union of the occupied voxel boxes only. Values are exact distances from
voxel centres to the nearest voxel box found by `scipy.ndimage.distance_transform_edt` (outside:
to the nearest occupied voxel; inside: minus the distance to the nearest free voxel), and points
in between get the trilinear interpolant of those values and its gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from blind_engine.occupancy import OCCUPIED, OccupancyGrid

#: value of the field when the map holds no occupied voxel, metres (farther than any query cares)
FAR: float = 100.0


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
        self.values, self._nearest = _signed_distance(occupied, res)

    @property
    def upper_centre(self) -> np.ndarray:
        """Centre of the last voxel of the padded grid, metres, shape (3,)."""
        return self.first_centre + (np.array(self.shape) - 1) * self.resolution

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (...,) and its gradient (..., 3) at points (..., 3)."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        p = points.reshape(-1, 3)
        clamped = np.clip(p, self.first_centre, self.upper_centre)
        outside = np.linalg.norm(p - clamped, axis=1)
        u = (clamped - self.first_centre) / self.resolution
        n = np.array(self.shape)
        i0 = np.minimum(np.floor(u).astype(np.int64), np.maximum(n - 2, 0))
        f = u - i0
        v = self.values
        x0, y0, z0 = i0[:, 0], i0[:, 1], i0[:, 2]
        x1, y1, z1 = (
            np.minimum(x0 + 1, n[0] - 1),
            np.minimum(y0 + 1, n[1] - 1),
            np.minimum(z0 + 1, n[2] - 1),
        )
        c000, c100, c010, c110 = v[x0, y0, z0], v[x1, y0, z0], v[x0, y1, z0], v[x1, y1, z0]
        c001, c101, c011, c111 = v[x0, y0, z1], v[x1, y0, z1], v[x0, y1, z1], v[x1, y1, z1]
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        c00 = c000 + fx * (c100 - c000)
        c10 = c010 + fx * (c110 - c010)
        c01 = c001 + fx * (c101 - c001)
        c11 = c011 + fx * (c111 - c011)
        c0 = c00 + fy * (c10 - c00)
        c1 = c01 + fy * (c11 - c01)
        value = c0 + fz * (c1 - c0) + outside
        dx0 = (c100 - c000) + fy * ((c110 - c010) - (c100 - c000))
        dx1 = (c101 - c001) + fy * ((c111 - c011) - (c101 - c001))
        gx = dx0 + fz * (dx1 - dx0)
        gy = (c10 - c00) + fz * ((c11 - c01) - (c10 - c00))
        gz = c1 - c0
        grad = np.stack([gx, gy, gz], axis=1) / self.resolution
        flat = np.linalg.norm(grad, axis=1) < 0.5
        if np.any(flat):
            grad[flat] = self._box_direction(clamped[flat])
        away = outside > 0
        if np.any(away):
            grad[away] = (p[away] - clamped[away]) / outside[away, None]
        return value.reshape(lead), grad.reshape((*lead, 3))

    def _box_direction(self, points: np.ndarray) -> np.ndarray:
        """Unit direction of increasing distance from the nearest voxel box of the other kind.

        Where trilinear values are flat (inside walls two voxels thick) their gradient vanishes;
        the nearest box found by the transform still says which way is out.
        """
        idx = np.clip(
            np.floor((points - self.first_centre) / self.resolution + 0.5).astype(np.int64),
            0,
            np.array(self.shape) - 1,
        )
        if self._nearest is None:
            return np.zeros_like(points)
        other = self._nearest[:, idx[:, 0], idx[:, 1], idx[:, 2]].T
        centre = self.first_centre + other * self.resolution
        h = 0.5 * self.resolution
        closest = np.clip(points, centre - h, centre + h)
        inside = self.values[idx[:, 0], idx[:, 1], idx[:, 2]] < 0
        d = np.where(inside[:, None], closest - points, points - closest)
        d += np.where(inside[:, None], 1e-9 * (centre - points), 0.0)
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) at points (..., 3)."""
        return self.query(points)[0]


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
