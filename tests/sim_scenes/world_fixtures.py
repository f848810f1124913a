"""Worlds shared by the sim_scenes tests: a single wall in front of the robot."""

from __future__ import annotations

import numpy as np

from sim_scenes.robot import TUCK
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Scene, Solid, pose_matrix

#: the wall's near face, metres along x; the camera looks straight at it with head (0, 0)
WALL_X = 1.2


def wall_scene(sensed: bool = True) -> Scene:
    """A 2 m x 2 m wall, 0.1 m thick, facing the robot at x = WALL_X; the arm tucked."""
    wall = Solid("wall", "box", (0.1, 2.0, 2.0), pose_matrix((WALL_X + 0.05, 0.0, 1.0)), sensed)
    return custom_scene((wall,), TUCK, TUCK, head=(0.0, 0.0))


def inside(points: np.ndarray, solid: Solid, margin: float = 0.0) -> np.ndarray:
    """Which points (n, 3) lie inside a box solid grown by `margin` (negative shrinks it)."""
    local = (points - solid.pose[:3, 3]) @ solid.pose[:3, :3]
    return np.all(np.abs(local) <= solid.half_extents() + margin, axis=1)
