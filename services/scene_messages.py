"""A world's scene as wire messages and back: its problem, its full geometry, its observation."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from services.messages import Observation, ProblemMsg, Shape, Truth

if TYPE_CHECKING:
    from blind_engine.methods.problem import TaskSettings
    from sim_scenes.scene_spec import Scene


def problem_message(world: str, scene: Scene) -> ProblemMsg:
    """The planning problem of a scene."""
    from sim_scenes.robot import ARM_WITH_TORSO

    return ProblemMsg(
        world=world,
        task=scene.task,
        variation=scene.variation,
        joint_names=tuple(ARM_WITH_TORSO),
        head=np.asarray(scene.head),
        start_q=scene.start_q,
        goal_q=scene.goal_q,
        start_pose=scene.start_pose,
        goal_pose=scene.goal_pose,
        experience_trajectories=scene.planning.experience_trajectories,
        unknown_space_feature=scene.planning.unknown_space_feature,
    )


def truth_message(world: str, scene: Scene) -> Truth:
    """The full geometry of a scene: every solid, sensed or not, and every hazard."""
    solids = tuple(
        Shape(s.name, s.shape, s.size, s.pose, s.sensed, np.asarray(s.colour)) for s in scene.solids
    )
    hazards = tuple(
        Shape(h.name, "box", h.size, h.pose, False, np.asarray(h.colour)) for h in scene.hazards
    )
    return Truth(world, scene.task, scene.variation, solids, hazards)


def scene_from_messages(problem: ProblemMsg, truth: Truth) -> Scene:
    """The `Scene` a world's problem and truth describe (what the oracle checks against)."""
    from sim_scenes.scene_spec import Hazard, Scene, Solid

    if (problem.world, problem.task, problem.variation) != (
        truth.world,
        truth.task,
        truth.variation,
    ):
        raise ValueError(
            f"problem of {problem.world}/{problem.task}/{problem.variation} does not match "
            f"truth of {truth.world}/{truth.task}/{truth.variation}"
        )
    solids = tuple(
        Solid(s.name, s.kind, s.size, s.pose, s.sensed, tuple(s.colour)) for s in truth.solids
    )
    hazards = tuple(Hazard(h.name, h.size, h.pose, tuple(h.colour)) for h in truth.hazards)
    return Scene(
        task=problem.task,
        variation=problem.variation,
        solids=solids,
        hazards=hazards,
        head=(float(problem.head[0]), float(problem.head[1])),
        start_q=problem.start_q,
        goal_q=problem.goal_q,
        start_pose=problem.start_pose,
        goal_pose=problem.goal_pose,
        planning=task_settings(problem),
    )


def task_settings(problem: ProblemMsg) -> TaskSettings:
    """The engine's planning settings of a world's problem."""
    from blind_engine.methods.problem import TaskSettings

    return TaskSettings(
        problem.task, problem.experience_trajectories, problem.unknown_space_feature
    )


def observe_message(world: str, scene: Scene, seq: int) -> Observation:
    """Sense the scene with the head camera: the OctoMap and its voxel grid."""
    from sim_scenes.sensing import observe

    obs = observe(scene)
    grid = obs.to_grid()
    return Observation(
        world=world,
        seq=seq,
        stamp=time.time(),
        camera_pose=obs.camera_pose,
        octomap=obs.octomap,
        resolution=grid.resolution,
        grid_origin=grid.origin,
        grid_states=grid.states,
    )
