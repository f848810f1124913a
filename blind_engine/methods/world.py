"""What every method needs of a problem's world: the distance field, kinematics, planners."""

from __future__ import annotations

import functools

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.methods.config import MethodCfg
from blind_engine.robot.spec import RobotSpec
from blind_engine.trajopt.guided import GuidedTrajOpt


class World:
    """What every method needs of a problem's world: the field, kinematics and the planners."""

    def __init__(self, robot: RobotSpec, grid: OccupancyGrid, cfg: MethodCfg) -> None:
        self.robot, self.cfg = robot, cfg
        self.field = DistanceField(grid)
        #: plain TrajOpt when solved without targets; one instance, since covering the robot
        #: with spheres takes about a second
        self.planner = GuidedTrajOpt(robot, self.field, cfg.trajopt)
        self.kinematics = self.planner.kinematics
        self.frames = self.planner.frames

    def clearance(self, q: np.ndarray) -> float:
        """Least signed distance (m) of the robot's moving spheres to the map at q (8,)."""
        s = self.kinematics.spheres
        moving = s.joint > 0
        centres = self.kinematics.evaluate(np.asarray(q, dtype=float)[None]).centres[0, moving]
        return float((self.field.distance(centres) - s.radius[moving]).min())

    def ee_poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector positions (n, 3) and rotations (n, 3, 3) at configurations (n, 8)."""
        poses = self.frames.poses(qs)
        return poses[:, :3, 3], poses[:, :3, :3]


@functools.lru_cache(maxsize=1)
def world_of(robot: RobotSpec, grid: OccupancyGrid, cfg: MethodCfg) -> World:
    """The World of a robot, map and settings, built once while the same objects come back (every
    episode on one world of an evaluation worker): its distance field takes ~0.4 s. Robots and
    grids compare by identity, and the cache holds them, so an entry never serves another map.
    One entry: the evaluation runs a world's episodes in a row, and a planner service, whose
    sessions bring new maps, keeps only the last World (~46 MB) alive."""
    return World(robot, grid, cfg)
