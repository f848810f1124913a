"""The 3-D scene of the web critic's page (viser): the world as the critic knows it and one
candidate, each segment in its own colour and numbered from 1 as in the console's table.

Node names: `/world/...` (solids, hazards, voxels, start and goal), `/candidate/...` (segment paths,
their numbers, the arm at every segment boundary) and `/arm/...` (the arm moving along the
trajectory). A new candidate replaces `/candidate` and poses `/arm` again.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from blind_engine.robot.frames import FrameKinematics
from clients.web_geometry import robot_primitives, visible_voxels, wxyz
from sim_scenes.pictures import segment_colour

if TYPE_CHECKING:
    import viser

    from blind_engine.map.occupancy import OccupancyGrid
    from blind_engine.robot.spec import RobotSpec
    from services.messages import CandidateMsg
    from sim_scenes.scene_spec import Scene

#: colours of the page, RGB 0-255 (segments take sim_scenes.pictures.segment_colour, one of
#: which is red, so the beads on a bad segment are black)
START, GOAL, BAD, VOXEL, UNKNOWN_SPACE = (
    (44, 160, 44),
    (214, 39, 40),
    (0, 0, 0),
    (60, 60, 60),
    (170, 120, 220),
)
MOVING_ARM, START_ARM = (120, 120, 120), (175, 175, 175)
#: voxels are dots of this share of their edge, so that the solids they cover still show
VOXEL_DOT = 0.5
#: opacity of unsensed solids and hazards, and of the arm at the segment boundaries
GLASS, GHOST = 0.2, 0.3


def rgb(colour: Sequence[float]) -> tuple[int, int, int]:
    """0-255 RGB of an RGB in [0, 1]."""
    return tuple(round(255 * float(c)) for c in colour[:3])


def add_shape(
    api: viser.SceneApi,
    name: str,
    kind: str,
    size: Sequence[float],
    pose: np.ndarray,
    colour: tuple[int, int, int],
    opacity: float | None = None,
    wireframe: bool = False,
) -> None:
    """A box (full extents), a z-cylinder (radius, height) or a sphere (radius) at a pose (4, 4)."""
    at = dict(wxyz=wxyz(pose[:3, :3]), position=pose[:3, 3], opacity=opacity, wireframe=wireframe)
    if kind == "box":
        api.add_box(name, colour, tuple(float(s) for s in size), **at)
    elif kind == "cylinder":
        api.add_cylinder(name, float(size[0]), float(size[1]), colour, radial_segments=16, **at)
    else:
        api.add_icosphere(name, float(size[0]), colour, subdivisions=1, **at)


def draw_world(
    api: viser.SceneApi,
    scene: Scene | None,
    grid: OccupancyGrid | None,
    unknown: bool,
    max_points: int,
) -> None:
    """Every solid (sensed: solid; unsensed: glass with its edges), the hazards (orange glass),
    the observed occupied voxels, with `unknown` the border of unknown space, start and goal."""
    api.remove_by_name("/world")
    api.add_frame("/world", show_axes=False)
    api.add_grid("/world/floor", width=3.0, height=3.0, cell_size=0.25, position=(0.5, 0.0, 0.0))
    if grid is not None:
        occupied, border = visible_voxels(grid, unknown, max_points)
        size = grid.resolution * VOXEL_DOT
        api.add_point_cloud("/world/voxels", occupied, VOXEL, point_size=size, point_shading="flat")
        if unknown:
            api.add_point_cloud(
                "/world/unknown", border, UNKNOWN_SPACE, point_size=size, point_shading="flat"
            )
    if scene is None:
        return
    for solid in scene.solids:
        name, colour = f"/world/solids/{solid.name}", rgb(solid.colour)
        if solid.sensed:
            add_shape(api, name, solid.shape, solid.size, solid.pose, colour)
        else:
            add_shape(api, name, solid.shape, solid.size, solid.pose, colour, GLASS)
            add_shape(api, f"{name}-edges", solid.shape, solid.size, solid.pose, colour, None, True)
    for hazard in scene.hazards:
        name, colour = f"/world/hazards/{hazard.name}", rgb(hazard.colour)
        add_shape(api, name, "box", hazard.size, hazard.pose, colour, GLASS)
        add_shape(api, f"{name}-edges", "box", hazard.size, hazard.pose, colour, None, True)
    for label, pose, colour in (
        ("start", scene.start_pose, START),
        ("goal", scene.goal_pose, GOAL),
    ):
        api.add_icosphere(f"/world/{label}", 0.02, colour, position=pose[:3, 3])
        api.add_frame(
            f"/world/{label}/gripper", axes_length=0.1, axes_radius=0.004, wxyz=wxyz(pose[:3, :3])
        )
        api.add_label(
            f"/world/{label}/name", label, position=(0.0, 0.0, 0.03), anchor="bottom-center"
        )


class ArmDrawing:
    """The robot as its collision primitives (what the checkers test), posed by forward
    kinematics: one frame per joint, the primitives inside it. Drawn whole, or as the arm alone
    (without the base and the torso with its head, which move little along a trajectory and
    would be drawn over each other at every segment boundary)."""

    def __init__(self, robot: RobotSpec) -> None:
        self.kinematics = FrameKinematics(robot)
        self.primitives = robot_primitives(robot)
        self.joints = sorted({p.joint for p in self.primitives})
        self.body = {0, robot.model.getJointId(robot.joint_names[0])}
        self._lock = threading.Lock()  # FrameKinematics keeps one pinocchio data

    def joint_poses(self, q: np.ndarray) -> np.ndarray:
        """Poses (njoints, 4, 4) of the joint frames at configuration q."""
        with self._lock:
            return self.kinematics.joint_poses(q)

    def add(
        self,
        api: viser.SceneApi,
        name: str,
        q: np.ndarray,
        colour: tuple[int, int, int],
        opacity: float | None,
        whole: bool,
    ) -> tuple[viser.FrameHandle, list[viser.FrameHandle]]:
        """Draw the robot (or, unless whole, its arm) at q under `name`: its root frame, and the
        frames of the joints drawn, in the order of self.joints."""
        poses = self.joint_poses(q)
        joints = [j for j in self.joints if whole or j not in self.body]
        root = api.add_frame(name, show_axes=False)
        frames = [
            api.add_frame(
                f"{name}/j{j}", False, wxyz=wxyz(poses[j][:3, :3]), position=poses[j][:3, 3]
            )
            for j in joints
        ]
        for p in self.primitives:
            if p.joint in joints:
                path = f"{name}/j{p.joint}/{p.name}"
                add_shape(api, path, p.kind, p.size, p.placement, colour, opacity)
        return root, frames

    def move(self, frames: list[viser.FrameHandle], q: np.ndarray) -> None:
        """Pose the joint frames of a drawn robot at q."""
        poses = self.joint_poses(q)
        for frame, j in zip(frames, self.joints, strict=True):
            frame.wxyz, frame.position = wxyz(poses[j][:3, :3]), poses[j][:3, 3]


def boundaries(segment_steps: np.ndarray) -> list[tuple[int, int]]:
    """(waypoint, segment ending there or -1 for the start) of every segment boundary."""
    return [(0, -1), *((int(b), k) for k, (_, b) in enumerate(np.asarray(segment_steps)))]


def draw_segment(api: viser.SceneApi, msg: CandidateMsg, k: int, good: bool) -> None:
    """Segment k's gripper path in its colour with its number (1-based), red marks if bad."""
    a, b = (int(s) for s in msg.segment_steps[k])
    path = msg.ee_positions[a : b + 1]
    pairs = np.stack([path[:-1], path[1:]], axis=1)
    name = f"/candidate/segment{k + 1}"
    colour = rgb(segment_colour(k))
    width = 6 if good else 10
    api.add_line_segments(name, pairs, colour, thickness=width, thickness_units="screen")
    api.add_label(
        f"{name}/number",
        f"{k + 1}" if good else f"{k + 1} bad",
        position=path[len(path) // 2] + (0.0, 0.0, 0.02),
        anchor="bottom-center",
    )
    if good:
        api.remove_by_name(f"{name}/bad")
    else:
        api.add_point_cloud(f"{name}/bad", path, BAD, point_size=0.02, point_shape="circle")


def draw_candidate(
    api: viser.SceneApi, msg: CandidateMsg, labels: Sequence[bool], arm: ArmDrawing | None
) -> list[viser.FrameHandle]:
    """Replace the candidate on the page: its segments, and the arm at every boundary (the start
    in grey, the end of segment k in segment k's colour); the root frames of those arms."""
    api.remove_by_name("/candidate")
    api.add_frame("/candidate", show_axes=False)
    for k, good in enumerate(labels):
        draw_segment(api, msg, k, good)
    if arm is None:
        return []
    return [
        arm.add(
            api,
            f"/candidate/arm{t}",
            msg.trajectory[t],
            START_ARM if k < 0 else rgb(segment_colour(k)),
            GHOST,
            whole=False,
        )[0]
        for t, k in boundaries(msg.segment_steps)
    ]


def interpolate(trajectory: np.ndarray, at: float) -> np.ndarray:
    """The configuration at fractional waypoint index `at`, linear between waypoints."""
    last = len(trajectory) - 1
    at = min(max(at, 0.0), float(last))
    i = min(int(at), last - 1)
    return trajectory[i] + (at - i) * (trajectory[i + 1] - trajectory[i])
