"""A wall in front of the Fetch, as the planner's map and as an exact world, for planner tests."""

from __future__ import annotations

import numpy as np

from blind_engine.map.occupancy import FREE, OCCUPIED, OccupancyGrid
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Scene, Solid, pose_matrix

#: the wall: centre and full extents, metres (a thin wall between the arm's left and right)
WALL_CENTRE = np.array([0.75, 0.0, 0.40])
WALL_SIZE = np.array([0.50, 0.04, 0.52])
#: start (gripper left of the wall, near (0.80, 0.42, 0.48)) and goal (mirrored to the right)
START = np.array([0.2, 0.5, 0.5, 0.0, -0.3, 0.0, 0.9, 0.0])
GOAL = np.array([0.2, -0.5, 0.5, 0.0, -0.3, 0.0, 0.9, 0.0])
#: voxel size of the map, metres; the wall's faces lie on voxel boundaries
RESOLUTION = 0.02


def wall_grid(centre: np.ndarray = WALL_CENTRE, size: np.ndarray = WALL_SIZE) -> OccupancyGrid:
    """The wall's voxels as the planner's map; the rest of a 2 m box in front is free."""
    origin = np.array([-0.5, -1.0, 0.0])
    states = np.full((100, 100, 100), FREE, dtype=np.uint8)
    lo = np.rint((centre - size / 2 - origin) / RESOLUTION).astype(int)
    hi = np.rint((centre + size / 2 - origin) / RESOLUTION).astype(int)
    states[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = OCCUPIED
    return OccupancyGrid(origin, RESOLUTION, states)


def wall_scene(
    grow: float = 0.0, centre: np.ndarray = WALL_CENTRE, size: np.ndarray = WALL_SIZE
) -> Scene:
    """The wall, grown by `grow` on every side, as an exact world for `GroundTruth`."""
    wall = Solid("wall", "box", size + 2 * grow, pose_matrix(centre))
    return custom_scene((wall,), START, GOAL)
