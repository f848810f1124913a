"""A headless SAPIEN scene of a `Scene`: static actors for the solids and the fixed-base Fetch.

No render system and no visuals (SAPIEN asks for a Vulkan device otherwise), so it runs on a
machine without a GPU and exits cleanly. Hazards are not physical and get no actor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sapien

from sim_scenes.robot import ARM_WITH_TORSO, FETCH_URDF
from sim_scenes.scene_spec import Scene, Solid

#: SAPIEN cylinders lie along their local x axis; ours along z: turn x onto z (-90 deg about y)
_X_TO_Z = sapien.Pose(q=[np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0])
#: collision group bits shared by the robot's shapes so PhysX ignores contacts among its links
#: (self-collision is ground truth's job, on the SRDF-filtered pairs)
_ROBOT_GROUP = 1


@dataclass
class SapienWorld:
    """A SAPIEN scene with its robot articulation (None when built without the robot)."""

    scene: sapien.Scene
    robot: sapien.physx.PhysxArticulation | None

    def set_configuration(self, q: np.ndarray, head: tuple[float, float]) -> None:
        """Put the robot at group configuration q (8,) and head (pan, tilt); other joints at 0."""
        if self.robot is None:
            raise ValueError("this SAPIEN world was built without the robot")
        q = np.asarray(q, dtype=float)
        if q.shape != (len(ARM_WITH_TORSO),):
            raise ValueError(f"q must have shape ({len(ARM_WITH_TORSO)},), got {q.shape}")
        values = dict(zip(ARM_WITH_TORSO, q, strict=True))
        values["head_pan_joint"], values["head_tilt_joint"] = head
        joints = self.robot.get_active_joints()
        self.robot.set_qpos(np.array([values.get(j.name, 0.0) for j in joints]))

    def link_poses(self) -> dict[str, np.ndarray]:
        """Pose (4x4, base frame = world frame) of every robot link, by name."""
        if self.robot is None:
            raise ValueError("this SAPIEN world was built without the robot")
        return {link.name: link.entity_pose.to_transformation_matrix() for link in self.robot.links}


def _add_solid(scene: sapien.Scene, solid: Solid) -> None:
    builder = scene.create_actor_builder()
    if solid.shape == "box":
        builder.add_box_collision(half_size=(solid.size / 2).tolist())
    else:
        radius, height = solid.size
        builder.add_cylinder_collision(_X_TO_Z, radius=float(radius), half_length=float(height) / 2)
    builder.set_initial_pose(sapien.Pose(np.asarray(solid.pose)))
    builder.build_static(name=solid.name)


def _load_robot(scene: sapien.Scene) -> sapien.physx.PhysxArticulation:
    loader = scene.create_urdf_loader()
    loader.fix_root_link = True
    robot = loader.load(str(FETCH_URDF))
    for link in robot.links:
        for shape in link.collision_shapes:
            shape.set_collision_groups([1, 1, _ROBOT_GROUP, 0])
    return robot


def build_sapien_scene(
    scene: Scene, robot_q: np.ndarray | None = None, sensed_only: bool = False
) -> SapienWorld:
    """The SAPIEN world of `scene`: its solids (only the sensed ones if `sensed_only`) and, when
    `robot_q` (8,) is given, the robot at that configuration and the scene's head angles."""
    physx = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    for solid in scene.solids:
        if solid.sensed or not sensed_only:
            _add_solid(physx, solid)
    world = SapienWorld(physx, None)
    if robot_q is not None:
        world.robot = _load_robot(physx)
        world.set_configuration(robot_q, scene.head)
    return world
