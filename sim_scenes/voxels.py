"""Scene geometry voxelised: the occupancy grid of a planner that is given the geometry (the
Stove's meshes, the paper's Sec. VI-A) or that sees the full world (the benchmarks)."""

from __future__ import annotations

import numpy as np

from blind_engine.map.occupancy import FREE, OCCUPIED, OccupancyGrid
from blind_engine.robot.spheres import distance_outside
from sim_scenes.ground_truth import coal_geometry
from sim_scenes.observation import RESOLUTION, WORKSPACE_BOUNDS, voxel_block
from sim_scenes.scene_spec import Scene


def geometry_grid(
    scene: Scene,
    resolution: float = RESOLUTION,
    *,
    sensed_only: bool,
    hazards: bool,
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] = WORKSPACE_BOUNDS,
) -> OccupancyGrid:
    """A FREE / OCCUPIED grid over `bounds`: a voxel is occupied when its centre lies within half
    a voxel of a solid (only the sensed ones if `sensed_only`) or, if `hazards`, of a hazard."""
    index, shape = voxel_block(bounds, resolution)
    low = index * resolution
    occupied = np.zeros(shape, dtype=bool)
    shapes = [(s.shape, s) for s in scene.solids if s.sensed or not sensed_only]
    if hazards:
        shapes += [("box", h) for h in scene.hazards]
    for kind, item in shapes:
        geometry, pose = coal_geometry(kind, item.size), item.pose
        # only the voxels of the shape's axis-aligned bounding box are tested
        half = np.abs(pose[:3, :3]) @ item.half_extents() + resolution
        first = np.clip(np.floor((pose[:3, 3] - half - low) / resolution).astype(int), 0, shape)
        last = np.clip(np.ceil((pose[:3, 3] + half - low) / resolution).astype(int), 0, shape)
        if np.any(last <= first):
            continue
        block = tuple(slice(f, e) for f, e in zip(first, last, strict=True))
        cells = np.indices(last - first).reshape(3, -1).T + first
        local = (low + (cells + 0.5) * resolution - pose[:3, 3]) @ pose[:3, :3]
        inside = distance_outside(geometry, local) < 0.4999 * resolution
        occupied[block] |= inside.reshape(last - first)
    return OccupancyGrid(low, resolution, np.where(occupied, OCCUPIED, FREE).astype(np.uint8))
