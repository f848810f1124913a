"""Executing a trajectory in the SAPIEN simulation of a scene: joint drives track it in PhysX,
and what the robot touches on the way (solids by PhysX contacts, hazards by the exact checker)
is reported."""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import ARM_WITH_TORSO
from sim_scenes.sapien_scene import build_sapien_scene
from sim_scenes.scene_spec import Scene


@dataclass(frozen=True)
class Execution:
    """What executing a trajectory met in the simulation."""

    #: one line per contact: link, obstacle, kind
    contacts: tuple[str, ...]
    #: largest joint tracking error seen at a waypoint, rad or m
    max_tracking_error: float
    #: physics steps run
    steps: int


#: physics step of the execution, s
SIM_DT = 1.0 / 250.0
#: waypoints are timed so that no joint exceeds this share of its velocity limit
SPEED_SHARE = 0.5
#: joint drive gains in acceleration mode (mass independent), 1/s^2 and 1/s, critically damped;
#: measured on a 19-segment tuck-to-reach motion: 0.02 rad worst tracking error (400/40: 0.21)
DRIVE_STIFFNESS, DRIVE_DAMPING = 10000.0, 200.0


@dataclass(frozen=True)
class ExecutionCfg:
    """What a trajectory may ask of the simulation, so that one request cannot occupy it."""

    #: most waypoints
    max_waypoints: int = 2000
    #: largest change of any joint between two waypoints, rad or m (TrajOpt's steps are 0.25)
    max_step: float = 0.5
    #: longest motion, simulated seconds (its steps are timed by SPEED_SHARE of the limits)
    max_duration: float = 120.0
    #: longest wall time of one execution, seconds
    wall_limit: float = 120.0


class ExecutionLimitError(ValueError):
    """A trajectory that asks more of the simulation than ExecutionCfg allows."""


def check_trajectory(trajectory: np.ndarray, max_velocity: np.ndarray, cfg: ExecutionCfg) -> float:
    """The simulated duration (s) of a (T+1, 8) trajectory, or ExecutionLimitError saying which
    limit it breaks."""
    steps = np.abs(np.diff(trajectory, axis=0))
    if len(trajectory) > cfg.max_waypoints:
        raise ExecutionLimitError(
            f"{len(trajectory)} waypoints; at most {cfg.max_waypoints} are executed"
        )
    if steps.size and steps.max() > cfg.max_step:
        raise ExecutionLimitError(
            f"a joint moves {steps.max():.3g} between two waypoints; at most {cfg.max_step}"
        )
    duration = float(np.maximum(steps / (SPEED_SHARE * max_velocity), SIM_DT).max(axis=1).sum())
    if duration > cfg.max_duration:
        raise ExecutionLimitError(
            f"the motion takes {duration:.0f} s at {SPEED_SHARE:.0%} of the joint limits; at "
            f"most {cfg.max_duration} s"
        )
    return duration


def execute_in_sapien(
    scene: Scene, trajectory: np.ndarray, cfg: ExecutionCfg | None = None
) -> Execution:
    """Track trajectory (T+1, 8) with joint position drives in PhysX; contacts met on the way.

    The robot starts at the first waypoint; targets move linearly between waypoints, timed so
    that no joint goes faster than SPEED_SHARE of its limit; gravity is compensated. Contacts are
    PhysX contacts of robot links with solids, and hazards entered (checked on the tracked
    configurations with the ground truth, as hazards are not physical). A trajectory beyond the
    limits of `cfg` is refused (ExecutionLimitError) before anything runs.
    """
    cfg = cfg or ExecutionCfg()
    limits = scene.robot.max_velocity
    check_trajectory(trajectory, limits, cfg)
    deadline = time.monotonic() + cfg.wall_limit

    world = build_sapien_scene(scene, robot_q=trajectory[0])
    world.scene.set_timestep(SIM_DT)
    robot = world.robot
    active = robot.get_active_joints()
    for joint, value in zip(active, robot.get_qpos(), strict=True):
        joint.set_drive_property(DRIVE_STIFFNESS, DRIVE_DAMPING, mode="acceleration")
        joint.set_drive_target(float(value))
    names = [j.name for j in active]
    index = [names.index(name) for name in ARM_WITH_TORSO]
    group = [active[i] for i in index]
    truth = GroundTruth(scene)
    contacts: set[str] = set()
    worst, steps = 0.0, 0
    for a, b in itertools.pairwise(trajectory):
        duration = max(float(np.max(np.abs(b - a) / (SPEED_SHARE * limits))), SIM_DT)
        n = int(np.ceil(duration / SIM_DT))
        for k in range(1, n + 1):
            target = a + (b - a) * k / n
            for joint, value in zip(group, target, strict=True):
                joint.set_drive_target(float(value))
            robot.set_qf(robot.compute_passive_force(gravity=True))
            world.scene.step()
            steps += 1
            for contact in world.scene.get_contacts():
                if any(p.separation < 0 for p in contact.points):
                    names = sorted(body.entity.name for body in contact.bodies)
                    contacts.add(f"{names[0]} x {names[1]} (physx)")
        if time.monotonic() > deadline:
            raise ExecutionLimitError(f"the execution ran over its {cfg.wall_limit} s")
        tracked = robot.get_qpos()[index]
        worst = max(worst, float(np.max(np.abs(tracked - b))))
        contacts.update(str(c) for c in truth.check(tracked) if c.kind == "hazard")
    return Execution(tuple(sorted(contacts)), worst, steps)
