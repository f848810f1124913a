"""What planning computes once per robot: its covering spheres, their kinematics and the
self-collision model (about 1-2 s), built explicitly and passed to every planner of the robot."""

from __future__ import annotations

from dataclasses import dataclass

from blind_engine.robot.kinematics import SphereKinematics
from blind_engine.robot.self_collision import SelfCollision
from blind_engine.robot.spec import RobotSpec
from blind_engine.robot.spheres import SphereCfg


@dataclass(frozen=True, eq=False)
class RobotGeometry:
    """A robot's sphere kinematics and self-collision model under one sphere covering."""

    robot: RobotSpec
    #: how finely the robot's primitives are covered by spheres
    spheres: SphereCfg
    kinematics: SphereKinematics
    self_collision: SelfCollision

    @classmethod
    def build(cls, robot: RobotSpec, spheres: SphereCfg | None = None) -> RobotGeometry:
        """Cover the robot with spheres and precompute its self-collision model."""
        spheres = spheres or SphereCfg()
        kinematics = SphereKinematics(robot, spheres)
        return cls(robot, spheres, kinematics, SelfCollision(kinematics))
