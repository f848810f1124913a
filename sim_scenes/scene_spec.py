"""Declarative world descriptions: solids, hazards, task poses and the ranges of their variations.

All poses are 4x4 homogeneous transforms in the Fetch `base_link` frame (x forward, z up), metres.
A `TaskSpec` is the nominal description of a task as written in `sim_scenes/tasks/*.toml`;
`sim_scenes.scene.make_scene` turns it into a concrete `Scene` for one seeded variation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from blind_engine.methods.problem import TaskSettings
from blind_engine.robot.spec import RobotSpec

Shape = Literal["box", "cylinder"]
SHAPES: tuple[str, ...] = ("box", "cylinder")
#: where a task's map comes from: "camera", one depth scan of the sensed solids from the head
#: (Box); "geometry", the sensed solids given as voxels (Stove: the paper gives the planner the
#: kitchen's meshes, Sec. VI-A, and only the heat cannot be sensed)
SENSING: tuple[str, ...] = ("camera", "geometry")


def pose_matrix(position: np.ndarray, rpy_deg: np.ndarray = (0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 pose from a position and URDF-style fixed-axis roll, pitch, yaw in degrees."""
    position = np.asarray(position, dtype=float)
    rpy = np.asarray(rpy_deg, dtype=float)
    if position.shape != (3,) or rpy.shape != (3,):
        raise ValueError(f"position and rpy_deg need 3 numbers each, got {position!r}, {rpy!r}")
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
    pose[:3, 3] = position
    return pose


def _checked_pose(pose: np.ndarray, what: str) -> np.ndarray:
    """A read-only copy of a rigid 4x4 transform; raises ValueError naming `what` otherwise."""
    pose = np.array(pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"{what} must be a finite 4x4 matrix, got {pose!r}")
    rot = pose[:3, :3]
    if not (np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.allclose(pose[3], [0, 0, 0, 1])):
        raise ValueError(f"{what} is not a rigid transform: {pose!r}")
    pose.flags.writeable = False
    return pose


def _readonly(values: np.ndarray, shape: tuple[int, ...], what: str) -> np.ndarray:
    """A read-only float copy of `values` with the given shape; raises ValueError otherwise."""
    out = np.array(values, dtype=float)
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise ValueError(f"{what} must be finite with shape {shape}, got {values!r}")
    out.flags.writeable = False
    return out


def _checked_range(values: tuple[float, float], what: str) -> tuple[float, float]:
    """A (low, high) pair with low <= high; raises ValueError otherwise."""
    low, high = (float(v) for v in values)
    if not low <= high:
        raise ValueError(f"{what} must be (low, high) with low <= high, got {values!r}")
    return low, high


@dataclass(frozen=True, eq=False)
class Solid:
    """A rigid obstacle: a box or a z-axis cylinder centred at its pose."""

    name: str
    shape: Shape
    #: box: full extents (x, y, z); cylinder: (radius, height); metres
    size: np.ndarray
    #: centre pose in the base frame, 4x4
    pose: np.ndarray
    #: whether the depth camera sees it (False: glass-like, solid but invisible)
    sensed: bool = True
    #: RGB in [0, 1], for pictures
    colour: tuple[float, float, float] = (0.6, 0.6, 0.6)
    #: name of the rigid group that scene variations move together ("" for none)
    group: str = ""

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(
                f"solid {self.name!r}: shape must be one of {SHAPES}, got {self.shape!r}"
            )
        dims = 3 if self.shape == "box" else 2
        size = _readonly(self.size, (dims,), f"solid {self.name!r} size")
        if np.any(size <= 0):
            raise ValueError(f"solid {self.name!r}: sizes must be positive, got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pose", _checked_pose(self.pose, f"solid {self.name!r} pose"))
        object.__setattr__(self, "colour", tuple(float(c) for c in self.colour))

    def moved(self, transform: np.ndarray) -> Solid:
        """The same solid with its pose premultiplied by a 4x4 transform."""
        return Solid(
            self.name,
            self.shape,
            self.size,
            transform @ self.pose,
            self.sensed,
            self.colour,
            self.group,
        )

    def half_extents(self) -> np.ndarray:
        """Half extents (3,) of the solid's bounding box in its own frame."""
        if self.shape == "box":
            return self.size / 2
        radius, height = self.size
        return np.array([radius, radius, height / 2])


@dataclass(frozen=True, eq=False)
class Hazard:
    """A region the robot must not enter but the camera cannot sense (e.g. heat): a box."""

    name: str
    #: full extents (x, y, z), metres
    size: np.ndarray
    #: centre pose in the base frame, 4x4
    pose: np.ndarray
    #: RGB in [0, 1], for pictures
    colour: tuple[float, float, float] = (1.0, 0.5, 0.0)
    #: name of the rigid group that scene variations move together ("" for none)
    group: str = ""

    def __post_init__(self) -> None:
        size = _readonly(self.size, (3,), f"hazard {self.name!r} size")
        if np.any(size <= 0):
            raise ValueError(f"hazard {self.name!r}: sizes must be positive, got {size}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pose", _checked_pose(self.pose, f"hazard {self.name!r} pose"))
        object.__setattr__(self, "colour", tuple(float(c) for c in self.colour))

    def moved(self, transform: np.ndarray) -> Hazard:
        """The same hazard with its pose premultiplied by a 4x4 transform."""
        return Hazard(self.name, self.size, transform @ self.pose, self.colour, self.group)

    def half_extents(self) -> np.ndarray:
        """Half extents (3,) of the hazard box in its own frame."""
        return self.size / 2


@dataclass(frozen=True, eq=False)
class TaskPose:
    """A gripper pose of the task (start or goal), moving with a group of the scene."""

    #: pose of the end-effector frame in the base frame, 4x4
    pose: np.ndarray
    #: group it moves with ("" keeps it fixed to the robot)
    group: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "pose", _checked_pose(self.pose, "task pose"))


@dataclass(frozen=True)
class Move:
    """A variation: the groups move rigidly by a yaw about a pivot, then by a planar shift."""

    groups: tuple[str, ...]
    #: point the yaw turns about, metres, base frame
    pivot: tuple[float, float, float]
    #: shift range along x, metres
    x: tuple[float, float] = (0.0, 0.0)
    #: shift range along y, metres
    y: tuple[float, float] = (0.0, 0.0)
    #: yaw range about the pivot's vertical axis, degrees
    yaw_deg: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not self.groups:
            raise ValueError("a move needs at least one group")
        object.__setattr__(self, "groups", tuple(self.groups))
        object.__setattr__(self, "pivot", tuple(_readonly(self.pivot, (3,), "move pivot")))
        for name in ("x", "y", "yaw_deg"):
            object.__setattr__(self, name, _checked_range(getattr(self, name), f"move {name}"))
            if not getattr(self, name)[0] <= 0.0 <= getattr(self, name)[1]:
                raise ValueError(
                    f"move {name} range {getattr(self, name)} must contain 0 (nominal)"
                )

    def transform(self, x: float, y: float, yaw_deg: float) -> np.ndarray:
        """The 4x4 transform of this move for sampled values."""
        pivot = np.asarray(self.pivot)
        turn = pose_matrix(np.zeros(3), (0.0, 0.0, yaw_deg))
        turn[:3, 3] = pivot - turn[:3, :3] @ pivot + np.array([x, y, 0.0])
        return turn


@dataclass(frozen=True)
class Hinge:
    """A variation: one solid (a door) turns about an axis through a point, before any move."""

    solid: str
    #: a point on the hinge axis, metres, base frame of the nominal scene
    point: tuple[float, float, float]
    #: direction of the hinge axis (normalised on construction)
    axis: tuple[float, float, float]
    #: range of the opening angle, degrees (0 is the pose written in the description)
    angle_deg: tuple[float, float]
    #: opening angle of the nominal scene (variation 0), degrees
    nominal_deg: float

    def __post_init__(self) -> None:
        axis = _readonly(self.axis, (3,), f"hinge {self.solid!r} axis")
        if np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"hinge {self.solid!r}: axis must be non-zero, got {self.axis!r}")
        object.__setattr__(self, "axis", tuple(axis / np.linalg.norm(axis)))
        object.__setattr__(self, "point", tuple(_readonly(self.point, (3,), "hinge point")))
        low, high = _checked_range(self.angle_deg, f"hinge {self.solid!r} angle_deg")
        object.__setattr__(self, "angle_deg", (low, high))
        if not low <= self.nominal_deg <= high:
            raise ValueError(
                f"hinge {self.solid!r}: nominal_deg {self.nominal_deg} outside [{low}, {high}]"
            )

    def transform(self, angle_deg: float) -> np.ndarray:
        """The 4x4 transform turning the solid by `angle_deg` about the hinge axis."""
        turn = np.eye(4)
        turn[:3, :3] = Rotation.from_rotvec(
            np.radians(angle_deg) * np.asarray(self.axis)
        ).as_matrix()
        point = np.asarray(self.point)
        turn[:3, 3] = point - turn[:3, :3] @ point
        return turn


@dataclass(frozen=True)
class TaskSpec:
    """Nominal description of a task: world, head direction, start and goal poses, variations."""

    name: str
    solids: tuple[Solid, ...]
    hazards: tuple[Hazard, ...]
    #: head (pan, tilt) in rad, pointing the camera at the task region
    head: tuple[float, float]
    start: TaskPose
    goal: TaskPose
    moves: tuple[Move, ...] = ()
    hinges: tuple[Hinge, ...] = ()
    #: seed of the variation sampler (variation v uses the stream (seed, v))
    seed: int = 0
    #: what the planner's map comes from (one of SENSING)
    sensing: str = "camera"
    #: what the planner is told of the task besides its map (the description's [planning])
    planning: TaskSettings | None = None

    def __post_init__(self) -> None:
        if self.planning is None:
            object.__setattr__(self, "planning", TaskSettings(self.name))
        if self.planning.name != self.name:
            raise ValueError(f"task {self.name!r}: planning settings of {self.planning.name!r}")
        if self.sensing not in SENSING:
            raise ValueError(
                f"task {self.name!r}: sensing must be one of {SENSING}, got {self.sensing!r}"
            )
        names = [s.name for s in self.solids] + [h.name for h in self.hazards]
        if len(set(names)) != len(names):
            raise ValueError(f"task {self.name!r}: solid and hazard names must be unique: {names}")
        solid_names = {s.name for s in self.solids}
        for hinge in self.hinges:
            if hinge.solid not in solid_names:
                raise ValueError(f"task {self.name!r}: hinge on unknown solid {hinge.solid!r}")
        groups = {s.group for s in self.solids} | {h.group for h in self.hazards}
        for move in self.moves:
            unknown = set(move.groups) - groups
            if unknown:
                raise ValueError(f"task {self.name!r}: move of unknown groups {sorted(unknown)}")
        object.__setattr__(self, "head", (float(self.head[0]), float(self.head[1])))


@dataclass(frozen=True, eq=False)
class Scene:
    """One concrete world: solids, hazards, head angles, and the start and goal of its task."""

    task: str
    #: 0 is the nominal scene; others are seeded variations
    variation: int
    solids: tuple[Solid, ...]
    hazards: tuple[Hazard, ...]
    #: head (pan, tilt), rad
    head: tuple[float, float]
    #: start configuration of arm_with_torso, shape (8,)
    start_q: np.ndarray
    #: goal configuration of arm_with_torso, shape (8,)
    goal_q: np.ndarray
    #: gripper pose at start_q (forward kinematics), 4x4
    start_pose: np.ndarray
    #: gripper pose at goal_q (forward kinematics), 4x4
    goal_pose: np.ndarray
    #: what the planner's map comes from (one of SENSING)
    sensing: str = "camera"
    #: what the planner is told of the task besides its map
    planning: TaskSettings | None = None

    def __post_init__(self) -> None:
        if self.planning is None:
            object.__setattr__(self, "planning", TaskSettings(self.task))
        if self.sensing not in SENSING:
            raise ValueError(f"sensing must be one of {SENSING}, got {self.sensing!r}")
        object.__setattr__(self, "solids", tuple(self.solids))
        object.__setattr__(self, "hazards", tuple(self.hazards))
        object.__setattr__(self, "head", (float(self.head[0]), float(self.head[1])))
        for name in ("start_q", "goal_q"):
            object.__setattr__(self, name, _readonly(getattr(self, name), (8,), name))
        for name in ("start_pose", "goal_pose"):
            object.__setattr__(self, name, _checked_pose(getattr(self, name), name))

    @functools.cached_property
    def robot(self) -> RobotSpec:
        """The planning group as the planner sees it, with the head at this scene's angles."""
        from sim_scenes.robot import planning_spec

        return planning_spec(head=self.head)

    def solid(self, name: str) -> Solid:
        """The solid called `name`; raises KeyError listing the names otherwise."""
        for solid in self.solids:
            if solid.name == name:
                return solid
        raise KeyError(f"no solid {name!r} in scene {self.task!r}: {[s.name for s in self.solids]}")
