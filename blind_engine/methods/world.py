"""What every method needs of a problem's world: the distance field, kinematics, planners."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import TypeVar

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.guided import GuidedTrajOpt

T = TypeVar("T")

#: what a world keeps of its derived objects (task models), least recently used dropped first
CACHE_SIZE: int = 8

#: sphere centres per moving link that stand for the arm in the segment likelihood (a link of
#: the Fetch arm is ~0.12-0.2 m long and the cells 0.1 m wide)
BODY_POINTS_PER_LINK: int = 4


def body_spheres(joint: np.ndarray, link: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Indices of up to BODY_POINTS_PER_LINK spheres per link that moves (joint > 0), chosen by
    farthest-point sampling of their centres in the link's frame from the first."""
    chosen = []
    for j in np.unique(link[joint > 0]):
        members = np.flatnonzero((link == j) & (joint > 0))
        pick = [0]
        far = np.linalg.norm(local[members] - local[members[0]], axis=1)
        while len(pick) < min(BODY_POINTS_PER_LINK, len(members)):
            pick.append(int(np.argmax(far)))
            far = np.minimum(far, np.linalg.norm(local[members] - local[members[pick[-1]]], axis=1))
        chosen.extend(members[pick])
    return np.array(sorted(chosen))


class World:
    """A robot on one observed map: the distance field (~0.4 s to build) and the planners.

    Built once per map by whoever holds it (an evaluation worker per world, a planner's session
    worker per session) and handed to every method run on it.
    """

    def __init__(self, geometry: RobotGeometry, grid: OccupancyGrid, cfg: TrajOptCfg) -> None:
        self.geometry, self.robot, self.grid = geometry, geometry.robot, grid
        self.field = DistanceField(grid)
        #: plain TrajOpt when solved without targets
        self.planner = GuidedTrajOpt(geometry, self.field, cfg)
        self.kinematics = self.planner.kinematics
        self.frames = self.planner.frames
        self._cache: OrderedDict[Hashable, tuple[object, object]] = OrderedDict()
        self._body = body_spheres(
            self.kinematics.spheres.joint,
            self.kinematics.spheres.link,
            self.kinematics.spheres.local,
        )

    def cached(self, key: Hashable, owner: object, build: Callable[[], T]) -> T:
        """build(), made once per key on this world (a task model per graph and settings).

        owner is an object the key refers to by identity (a graph, or None); it is kept with
        the value so that its identity stays unique, and checked when the key is found.
        """
        hit = self._cache.get(key)
        if hit is not None and hit[0] is owner:
            self._cache.move_to_end(key)
            return hit[1]  # type: ignore[return-value]
        value = build()
        self._cache[key] = (owner, value)
        while len(self._cache) > CACHE_SIZE:
            self._cache.popitem(last=False)
        return value

    def clearance(self, q: np.ndarray) -> float:
        """Least signed distance (m) of the robot's moving spheres to the map at q (8,)."""
        s = self.kinematics.spheres
        moving = s.joint > 0
        centres = self.kinematics.evaluate(np.asarray(q, dtype=float)[None]).centres[0, moving]
        return float((self.field.distance(centres) - s.radius[moving]).min())

    def body_points(self, qs: np.ndarray) -> np.ndarray:
        """Points (n, P, 3) on the moving links at configurations (n, 8): per link, up to
        BODY_POINTS_PER_LINK of its covering spheres' centres, spread out (the segment
        likelihood's view of where the arm is)."""
        return self.kinematics.evaluate(np.asarray(qs, dtype=float)).centres[:, self._body]

    def ee_poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector positions (n, 3) and rotations (n, 3, 3) at configurations (n, 8)."""
        poses = self.frames.poses(qs)
        return poses[:, :3, 3], poses[:, :3, :3]
