"""The head depth camera and `observe`: one scan of a scene turned into an OctoMap observation.

The camera sits at `CAMERA_FRAME` (x forward, y left, z up), posed by pinocchio at the scene's
head angles and the configuration's torso height. The default sensor casts one PhysX ray per
pixel through a headless SAPIEN scene that holds only the sensed solids: unsensed (glass) solids,
hazards and the robot's own links are not in it, so rays pass through them and none are mapped.
A rendered SAPIEN camera can replace it by implementing `DepthSensor`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from blind_engine.map.occupancy import OCCUPIED
from blind_engine.robot.frames import FrameKinematics
from sim_scenes.observation import RESOLUTION, Observation, build_octomap, grid_octomap
from sim_scenes.robot import CAMERA_FRAME
from sim_scenes.scene_spec import Scene


@dataclass(frozen=True)
class CameraCfg:
    """Pinhole depth camera. Default 160x120 at focal 137.5 px: MotionBenchMaker's 640x480 at
    550 px scaled by 1/4, the same 60 x 47 degree field of view, 16x fewer rays."""

    #: image width, pixels
    width: int = 160
    #: image height, pixels
    height: int = 120
    #: focal length, pixels (principal point at the image centre)
    focal: float = 137.5
    #: nearest range that returns a point, metres
    min_range: float = 0.05
    #: farthest range that returns a point, metres
    max_range: float = 4.0
    #: standard deviation of Gaussian noise added to each range, metres (0: exact)
    range_noise: float = 0.0

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1 or not self.focal > 0:
            raise ValueError(f"bad camera size {self.width}x{self.height} or focal {self.focal}")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError(
                f"need 0 <= min_range < max_range, got {self.min_range}, {self.max_range}"
            )
        if self.range_noise < 0:
            raise ValueError(f"range_noise must be >= 0, got {self.range_noise}")

    def ray_directions(self) -> np.ndarray:
        """Unit ray directions (height * width, 3) in the camera frame, row by row."""
        v, u = np.mgrid[0 : self.height, 0 : self.width] + 0.5
        rays = np.stack(
            [
                np.ones(u.shape),
                -(u - self.width / 2) / self.focal,
                -(v - self.height / 2) / self.focal,
            ],
            axis=-1,
        ).reshape(-1, 3)
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)


@dataclass(frozen=True)
class ObserveCfg:
    """How a scene is observed: the camera and the OctoMap resolution."""

    camera: CameraCfg = field(default_factory=CameraCfg)
    #: OctoMap voxel size, metres
    resolution: float = RESOLUTION


class DepthSensor(Protocol):
    """A depth sensor: ranges along the camera's rays from a camera pose."""

    def ranges(self, camera_pose: np.ndarray) -> np.ndarray:
        """Range along each ray of `CameraCfg.ray_directions` (n,), metres; inf for no return."""
        ...


class RaycastSensor:
    """One PhysX raycast per pixel through a SAPIEN scene of the sensed solids only."""

    def __init__(self, scene: Scene, cfg: CameraCfg) -> None:
        """Build the ray scene of `scene`'s sensed solids."""
        from sim_scenes.sapien_scene import build_sapien_scene

        self.cfg = cfg
        self._directions = cfg.ray_directions()
        self._sapien = build_sapien_scene(scene, sensed_only=True).scene

    def ranges(self, camera_pose: np.ndarray) -> np.ndarray:
        """Range along each ray (n,), metres; inf where nothing within `max_range` was hit."""
        pose = np.asarray(camera_pose, dtype=float)
        origin = pose[:3, 3].astype(np.float32)
        world = np.ascontiguousarray(self._directions @ pose[:3, :3].T, dtype=np.float32)
        cast = self._sapien.physx_system.raycast
        limit = self.cfg.max_range
        out = np.full(len(world), np.inf)
        for i, direction in enumerate(world):
            hit = cast(origin, direction, limit)
            if hit is not None:
                out[i] = hit.distance
        return out


def camera_pose(scene: Scene, q: np.ndarray) -> np.ndarray:
    """Pose (4x4) of the head camera at the scene's head angles and configuration q (8,)."""
    return FrameKinematics(scene.robot).pose(q, CAMERA_FRAME)


def observe(
    scene: Scene,
    cfg: ObserveCfg = ObserveCfg(),
    q: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
    seq: int = 0,
    stamp: float = 0.0,
    sensor: DepthSensor | None = None,
) -> Observation:
    """One scan of `scene` with the robot at q (default: the start) fused into an OctoMap.

    Rays with no return within range insert nothing (that space stays unknown, as with a real
    depth camera). Range noise (if `cfg.camera.range_noise` > 0) is drawn from `rng`, which is
    then required. A scene whose sensing is "geometry" is not scanned: its map holds every sensed
    solid's voxels as occupied and the rest of the workspace as free. The same inputs always give
    byte-identical observations.
    """
    cam = cfg.camera
    q = scene.start_q if q is None else np.asarray(q, dtype=float)
    pose = camera_pose(scene, q)
    if scene.sensing == "geometry":
        if sensor is not None:
            raise ValueError(f"task {scene.task!r} is given its geometry; it takes no sensor")
        return _given_geometry(scene, cfg.resolution, pose, seq, stamp)
    sensor = RaycastSensor(scene, cam) if sensor is None else sensor
    ranges = sensor.ranges(pose)
    if cam.range_noise > 0:
        if rng is None:
            raise ValueError(f"range_noise {cam.range_noise} needs an rng, got None")
        ranges = ranges + rng.normal(0.0, cam.range_noise, ranges.shape)
    keep = (ranges >= cam.min_range) & (ranges <= cam.max_range)
    rays = cam.ray_directions()[keep] @ pose[:3, :3].T
    points = pose[:3, 3] + rays * ranges[keep, None]
    octo = build_octomap(points, pose[:3, 3], cfg.resolution, cam.max_range)
    metadata = {
        "task": scene.task,
        "variation": scene.variation,
        "sensor": type(sensor).__name__,
        "width": cam.width,
        "height": cam.height,
        "focal": cam.focal,
        "min_range": cam.min_range,
        "max_range": cam.max_range,
        "range_noise": cam.range_noise,
        "points": int(keep.sum()),
    }
    return Observation(octo, pose, cfg.resolution, seq, stamp, metadata)


def _given_geometry(
    scene: Scene, resolution: float, pose: np.ndarray, seq: int, stamp: float
) -> Observation:
    """The map of a task given its geometry: sensed solids occupied, the rest free."""
    from sim_scenes.voxels import geometry_grid

    grid = geometry_grid(scene, resolution, sensed_only=True, hazards=False)
    metadata = {
        "task": scene.task,
        "variation": scene.variation,
        "sensor": "geometry",
        "points": int(np.count_nonzero(grid.states == OCCUPIED)),
    }
    return Observation(grid_octomap(grid), pose, resolution, seq, stamp, metadata)
