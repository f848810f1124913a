"""The robot's map as the planner sees it: a voxel grid of free, occupied and unknown space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FREE: int = 0

OCCUPIED: int = 1

UNKNOWN: int = 2


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Three-state voxel map; voxel (i, j, k) spans origin + resolution * [i, i+1) on each axis."""

    #: corner of voxel (0, 0, 0), metres, shape (3,)
    origin: np.ndarray
    #: voxel edge length, metres
    resolution: float
    #: FREE, OCCUPIED or UNKNOWN per voxel, uint8, shape (nx, ny, nz)
    states: np.ndarray

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=float)
        states = np.asarray(self.states)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin must be 3 finite numbers, got {self.origin!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution!r}")
        if states.ndim != 3 or states.dtype != np.uint8:
            raise ValueError(f"states must be a 3-D uint8 array, got {states.dtype} {states.shape}")
        if states.size and states.max() > UNKNOWN:
            raise ValueError(f"states holds {states.max()}, not one of FREE, OCCUPIED, UNKNOWN")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "states", states)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxels along x, y and z."""
        return tuple(self.states.shape)

    def index(self, points: np.ndarray) -> np.ndarray:
        """Integer voxel indices (..., 3) of points (..., 3); may lie outside the grid."""
        return np.floor((np.asarray(points, dtype=float) - self.origin) / self.resolution).astype(
            np.int64
        )

    def state_at(self, points: np.ndarray) -> np.ndarray:
        """State of the voxel holding each point (...,); points outside the grid are UNKNOWN."""
        idx = self.index(points)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)
        out = np.full(idx.shape[:-1], UNKNOWN, dtype=np.uint8)
        i = idx[inside]
        out[inside] = self.states[i[:, 0], i[:, 1], i[:, 2]]
        return out

    def centres(self, mask: np.ndarray) -> np.ndarray:
        """Centres (n, 3) of the voxels where a boolean mask of the grid's shape is true."""
        return self.origin + (np.argwhere(mask) + 0.5) * self.resolution

    def occupied_points(self) -> np.ndarray:
        """Centres (n, 3) of the occupied voxels."""
        return self.centres(self.states == OCCUPIED)
