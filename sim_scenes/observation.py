"""What the robot observed: a real OctoMap (binary `.bt` bytes) with the camera pose and metadata.

`Observation.to_grid` decodes the OctoMap into the planner's three-state `OccupancyGrid` over the
robot's reachable workspace; `Observation.to_coal` gives the occupied voxels as coal geometry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import coal
import numpy as np
import octomap

from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

#: default OctoMap voxel size, metres (MotionBenchMaker's box scene uses 0.025)
RESOLUTION = 0.025
#: default grid bounds ((x, y, z) min, (x, y, z) max), metres: what Fetch's arm can reach from
#: its fixed base (torso up to 0.386 m, arm ~1.1 m from the shoulder), plus the Stove's variations
WORKSPACE_BOUNDS: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (-0.4, -1.3, 0.0),
    (1.6, 1.3, 2.1),
)


def build_octomap(
    points: np.ndarray, origin: np.ndarray, resolution: float, max_range: float
) -> bytes:
    """OctoMap `.bt` bytes of one scan: beams from `origin` to each point (n, 3) of the cloud.

    Cells a beam crosses become free, cells holding an end point occupied (octomap's
    `insertPointCloud`, occupied preferred over free); everything else stays unknown.
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    tree = octomap.OcTree(resolution)
    if len(points):
        tree.insertPointCloud(points, np.asarray(origin, dtype=np.float64), maxrange=max_range)
    return bytes(tree.writeBinary())


def voxel_block(
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]], resolution: float
) -> tuple[np.ndarray, np.ndarray]:
    """Index (3,) of the first voxel and shape (3,) of the voxels, aligned to multiples of
    `resolution`, that cover `bounds`: one alignment for maps decoded and maps voxelised."""
    low = np.floor(np.asarray(bounds[0], dtype=float) / resolution + 1e-9)
    high = np.ceil(np.asarray(bounds[1], dtype=float) / resolution - 1e-9)
    if np.any(high <= low):
        raise ValueError(f"bounds must have min < max on every axis, got {bounds!r}")
    return low.astype(np.int64), (high - low).astype(np.int64)


def grid_octomap(grid: OccupancyGrid) -> bytes:
    """OctoMap `.bt` bytes holding a grid's occupied and free voxels (its unknown ones absent):
    the map of a planner given the geometry rather than a scan of it."""
    tree = octomap.OcTree(grid.resolution)
    for state, occupied in ((OCCUPIED, True), (FREE, False)):
        cells = np.argwhere(grid.states == state)
        centres = grid.origin + (cells + 0.5) * grid.resolution
        tree.updateNodes(np.ascontiguousarray(centres, dtype=np.float64), occupied, lazy_eval=True)
    tree.updateInnerOccupancy()
    return bytes(tree.writeBinary())  # octomap prunes the tree as it writes it


@dataclass(frozen=True, eq=False)
class Observation:
    """One depth scan fused into an OctoMap, as the planner receives it."""

    #: OctoMap binary (`.bt`) bytes: occupied, free and (by absence) unknown space
    octomap: bytes
    #: pose of the camera frame (x forward, y left, z up) in base_link, 4x4
    camera_pose: np.ndarray
    #: voxel size, metres
    resolution: float
    #: sequence number of the observation
    seq: int = 0
    #: time stamp, seconds (given by the caller, so equal inputs give equal observations)
    stamp: float = 0.0
    #: sensor and scene facts (task, variation, image size, focal length, range, points)
    metadata: Mapping[str, str | int | float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        pose = np.array(self.camera_pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"camera_pose must be a finite 4x4 matrix, got {self.camera_pose!r}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be positive, got {self.resolution!r}")
        if self.seq < 0:
            raise ValueError(f"seq must be >= 0, got {self.seq}")
        pose.flags.writeable = False
        object.__setattr__(self, "camera_pose", pose)
        object.__setattr__(self, "octomap", bytes(self.octomap))
        object.__setattr__(self, "metadata", dict(self.metadata))

    def tree(self) -> octomap.OcTree:
        """The decoded OctoMap."""
        tree = octomap.OcTree(self.resolution)
        if not tree.readBinary(self.octomap):
            raise ValueError(f"octomap bytes do not decode ({len(self.octomap)} bytes)")
        return tree

    def to_grid(
        self,
        bounds: tuple[tuple[float, float, float], tuple[float, float, float]] = WORKSPACE_BOUNDS,
    ) -> OccupancyGrid:
        """The OctoMap as a FREE / OCCUPIED / UNKNOWN grid over `bounds` (voxels aligned to it)."""
        res = self.resolution
        low, shape = voxel_block(bounds, res)
        states = np.full(tuple(shape), UNKNOWN, dtype=np.uint8)
        tree = self.tree()
        threshold = tree.getOccupancyThres()
        leaves = [
            (*leaf.getCoordinate(), leaf.getSize(), leaf.getOccupancy())
            for leaf in tree.begin_leafs()
        ]
        table = np.array(leaves, dtype=float).reshape(-1, 5)
        cells = np.rint((table[:, :3] - table[:, 3:4] / 2) / res).astype(np.int64) - low
        widths = np.rint(table[:, 3] / res).astype(np.int64)
        values = np.where(table[:, 4] > threshold, OCCUPIED, FREE).astype(np.uint8)
        # most leaves are single voxels: write those at once, loop over the merged (pruned) ones
        single = (widths == 1) & np.all((cells >= 0) & (cells < shape), axis=1)
        states[tuple(cells[single].T)] = values[single]
        merged = widths > 1
        for first, width, value in zip(cells[merged], widths[merged], values[merged], strict=True):
            lo, hi = np.clip(first, 0, shape), np.clip(first + width, 0, shape)
            if np.all(hi > lo):
                states[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = value
        return OccupancyGrid(origin=low * res, resolution=res, states=states)

    def to_coal(self) -> coal.OcTree:
        """The occupied voxels as a coal OcTree, for exact distance queries to what was seen."""
        return coal.makeOctree(self.to_grid().occupied_points(), self.resolution)
