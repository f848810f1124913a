"""Geometry of the web critic's page, computed without a page: the robot's collision primitives,
which segment a click ray points at, and which voxels of a map are worth drawing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

if TYPE_CHECKING:
    from blind_engine.robot.spec import RobotSpec

#: points sampled on each motion between waypoints when picking a segment
PICK_SAMPLES = 8


@dataclass(frozen=True, eq=False)
class Primitive:
    """One collision primitive of the robot, fixed in the frame of a joint."""

    name: str
    #: "box", "cylinder" (along its local z) or "sphere"
    kind: str
    #: box: full extents (3,); cylinder: radius and height; sphere: radius; metres
    size: tuple[float, ...]
    #: index of the joint whose frame carries it (0: the universe, i.e. base_link)
    joint: int
    #: pose (4, 4) in that joint's frame
    placement: np.ndarray


def robot_primitives(robot: RobotSpec) -> tuple[Primitive, ...]:
    """The boxes, cylinders and spheres of the robot's collision model (the geometry that the
    oracle and the planner check), each in its joint's frame."""
    out = []
    for obj in robot.collision_model.geometryObjects:
        shape, kind = obj.geometry, type(obj.geometry).__name__.lower()
        if kind == "box":
            size = tuple(float(2 * h) for h in shape.halfSide)
        elif kind == "cylinder":
            size = (float(shape.radius), float(2 * shape.halfLength))
        elif kind == "sphere":
            size = (float(shape.radius),)
        else:
            raise ValueError(f"collision object {obj.name!r} is a {kind}, not a primitive")
        out.append(Primitive(obj.name, kind, size, int(obj.parentJoint), obj.placement.homogeneous))
    return tuple(out)


def wxyz(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (3, 3), as the page takes it."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])


def pick_segment(
    origin: np.ndarray,
    direction: np.ndarray,
    ee_positions: np.ndarray,
    segment_steps: np.ndarray,
    tolerance: float,
) -> int | None:
    """The segment (0-based) whose gripper path passes nearest a click ray, if it passes within
    tolerance radians of the ray as seen from the ray's origin; None otherwise."""
    ee = np.asarray(ee_positions, dtype=float)
    steps = np.asarray(segment_steps, dtype=int)
    share = np.linspace(0.0, 1.0, PICK_SAMPLES, endpoint=False)
    points = (ee[:-1, None] + share[None, :, None] * (ee[1:] - ee[:-1])[:, None]).reshape(-1, 3)
    points = np.vstack([points, ee[-1:]])
    step = np.append(np.repeat(np.arange(len(ee) - 1), PICK_SAMPLES), len(ee) - 2)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    rel = points - np.asarray(origin, dtype=float)
    along = rel @ d
    across = np.linalg.norm(rel - along[:, None] * d, axis=1)
    angle = np.where(along > 0, np.arctan2(across, along), np.inf)
    best = int(np.argmin(angle))
    if angle[best] > tolerance:
        return None
    return int(np.searchsorted(steps[:, 1], step[best], side="right"))


def surface(grid: OccupancyGrid, state: int, facing: tuple[int, ...]) -> np.ndarray:
    """Centres (n, 3) of the voxels in `state` with a face neighbour in one of `facing` (or, for
    occupied voxels, at the edge of the grid): the part of a region a person can see."""
    inside = grid.states == state
    open_ = np.pad(np.isin(grid.states, facing), 1, constant_values=state == OCCUPIED)
    seen = np.zeros_like(inside)
    for axis in range(3):
        for shift in (-1, 1):
            seen |= np.roll(open_, shift, axis=axis)[1:-1, 1:-1, 1:-1]
    return grid.centres(inside & seen)


def visible_voxels(grid: OccupancyGrid, unknown: bool, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """The occupied voxels' surface and (with `unknown`) the unknown space's border with free
    space, each cut to at most limit points by an even stride."""
    occupied = surface(grid, OCCUPIED, (FREE, UNKNOWN))
    border = surface(grid, UNKNOWN, (FREE,)) if unknown else np.zeros((0, 3))
    return tuple(p[:: -(-len(p) // limit)] if len(p) > limit else p for p in (occupied, border))
