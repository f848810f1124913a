"""The Cartesian planner of the [9]-extension: IK hops through guidance nodes in small steps."""

from __future__ import annotations

import numpy as np

from blind_engine.loop.critique import Candidate
from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import FREE, OccupancyGrid
from blind_engine.methods.cartesian import CartesianPlanner
from blind_engine.robot.frames import FrameKinematics
from blind_engine.task.model import TaskModel
from sim_scenes.robot import planning_geometry
from sim_scenes.scene import make_scene


def test_cartesian_planner_reaches_waypoints_in_small_joint_steps() -> None:
    geometry = planning_geometry()
    grid = OccupancyGrid(np.zeros(3), 0.1, np.full((10, 10, 10), FREE, dtype=np.uint8))
    frames = FrameKinematics(geometry.robot)
    planner = CartesianPlanner(geometry.kinematics, frames, DistanceField(grid))
    box = make_scene("box", 0)
    start, goal = box.start_q, box.goal_q
    p0, p1 = box.start_pose[:3, 3], box.goal_pose[:3, 3]
    via = 0.5 * (p0 + p1) + np.array([0.0, 0.0, 0.1])
    model = TaskModel(
        positions=np.vstack([p0, via, p1]),
        rotations=None,
        configs=np.vstack([start, np.full(8, np.nan), goal]),
        times=None,
        src=np.array([0, 1]),
        dst=np.array([1, 2]),
        features=np.zeros((2, 1)),
        feature_names=("f",),
        edge_length=np.ones(2),
        length_weight=0.0,
        start=0,
        goal=2,
    )
    motion = planner.follow(model, (0, 1, 2), np.random.default_rng(0))
    assert motion.targets_met == (True,)
    mid = motion.segment_steps[0][1]
    assert np.linalg.norm(motion.ee_positions[mid] - via) <= planner.cfg.ik.position_tol
    np.testing.assert_allclose(motion.trajectory[0], start)
    np.testing.assert_allclose(motion.trajectory[-1], goal)
    assert np.abs(np.diff(motion.trajectory, axis=0)).max() <= planner.cfg.interpolation_step + 1e-9
    Candidate(1, motion.trajectory, motion.segment_steps, motion.ee_positions)
