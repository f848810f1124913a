"""Every method behind one interface, on real worlds: SAPIEN sensing, TrajOpt, exact checking."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import FREE, OccupancyGrid
from blind_engine.methods.cartesian import CartesianPlanner
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import build_experience
from blind_engine.methods.problem import Problem
from blind_engine.methods.registry import METHOD_NAMES, make_method
from blind_engine.methods.world import world_of
from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.kinematics import SphereKinematics
from blind_engine.task.experience import ExperienceGraph
from blind_engine.task.model import TaskModel
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_spec
from sim_scenes.scene import custom_scene, make_scene
from sim_scenes.scene_spec import Hazard, Scene, Solid, pose_matrix
from sim_scenes.sensing import observe


class TruthCritic:
    """The paper's oracle in a few lines: a segment is bad if any motion along it touches a
    solid (sensed or not), a hazard or the robot itself; accept when all is safe at the goal."""

    def __init__(self, scene: Scene) -> None:
        self.truth, self.goal = GroundTruth(scene), scene.goal_q
        self.reviews = 0

    def review(self, candidate: Candidate) -> Accept | Critique:
        self.reviews += 1
        labels = tuple(
            not any(
                self.truth.check_motion(a, b) for a, b in itertools.pairwise(candidate.segment(k))
            )
            for k in range(candidate.n_segments)
        )
        at_goal = np.max(np.abs(candidate.trajectory[-1] - self.goal)) < 1e-3
        return Accept() if all(labels) and at_goal else Critique(labels)


def hot_plate_scene() -> Scene:
    """Box task's start and goal over a sensed table, an invisible hot zone on the direct way."""
    box = make_scene("box", 0)
    table = Solid("table", "box", (0.6, 0.8, 0.05), pose_matrix((0.85, 0.0, 0.5)))
    hot = Hazard("hot", (0.25, 0.25, 0.25), pose_matrix((0.6, -0.3, 0.95)))
    return custom_scene((table,), box.start_q, box.goal_q, hazards=(hot,), head=box.head)


def problem_of(
    scene: Scene, grid: OccupancyGrid, task: str, graph: ExperienceGraph | None = None
) -> Problem:
    """The planning problem of a scene on a map."""
    poses = (scene.start_pose, scene.goal_pose)
    return Problem(scene.start_q, scene.goal_q, *poses, grid, task, graph)


@pytest.fixture(scope="module")
def hot_plate() -> tuple[Scene, Problem]:
    scene = hot_plate_scene()
    grid = observe(scene).to_grid()
    robot = planning_spec(head=scene.head)
    problem = problem_of(scene, grid, "custom")
    graph = build_experience(robot, problem, MethodCfg(), np.random.default_rng(0))
    return scene, problem_of(scene, grid, "custom", graph)


def test_every_method_name_is_made_and_unknown_names_are_rejected() -> None:
    robot = planning_spec()
    assert [make_method(n, robot).name for n in METHOD_NAMES] == list(METHOD_NAMES)
    with pytest.raises(ValueError, match="unknown method 'astar'"):
        make_method("astar", robot)
    with pytest.raises(ValueError, match="start must be a finite"):
        Problem(
            np.full(8, np.nan),
            np.zeros(8),
            np.eye(4),
            np.eye(4),
            OccupancyGrid(np.zeros(3), 0.1, np.zeros((1, 1, 1), np.uint8)),
            "box",
        )
    with pytest.raises(ValueError, match="goal_pose must be a finite 4x4"):
        Problem(
            np.zeros(8),
            np.zeros(8),
            np.eye(4),
            np.eye(3),
            OccupancyGrid(np.zeros(3), 0.1, np.zeros((1, 1, 1), np.uint8)),
            "box",
        )


def test_a_world_is_reused_for_the_same_robot_map_and_settings_only() -> None:
    robot = planning_spec()
    grid = OccupancyGrid(np.zeros(3), 0.1, np.full((4, 4, 4), FREE, dtype=np.uint8))
    world = world_of(robot, grid, MethodCfg())
    assert world_of(robot, grid, MethodCfg()) is world
    same_cells = OccupancyGrid(grid.origin, grid.resolution, grid.states.copy())
    assert world_of(robot, same_cells, MethodCfg()) is not world
    finer = MethodCfg(trajopt=dataclasses.replace(MethodCfg().trajopt, n_steps=12))
    assert world_of(robot, grid, finer).planner.cfg.n_steps == 12


def test_cartesian_planner_reaches_waypoints_in_small_joint_steps() -> None:
    robot = planning_spec()
    grid = OccupancyGrid(np.zeros(3), 0.1, np.full((10, 10, 10), FREE, dtype=np.uint8))
    planner = CartesianPlanner(SphereKinematics(robot), FrameKinematics(robot), DistanceField(grid))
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


@pytest.mark.slow
def test_blind_learns_to_avoid_an_invisible_hot_zone(hot_plate: tuple[Scene, Problem]) -> None:
    scene, problem = hot_plate
    robot = planning_spec(head=scene.head)
    plain = make_method("trajopt", robot).run(problem, TruthCritic(scene), np.random.default_rng(0))
    assert not plain.success and plain.teaching_effort is None
    # four seeded runs on one graph: each is accepted, typically within a few critiques (2, 2, 2
    # and 6 when measured; one run alone is at the mercy of its seed)
    efforts = []
    for seed in range(4):
        critic = TruthCritic(scene)
        result = make_method("blind", robot).run(problem, critic, np.random.default_rng(seed))
        assert result.success, result.status
        assert result.teaching_effort == critic.reviews
        assert not any(GroundTruth(scene).check_trajectory(result.trajectory))
        efforts.append(result.teaching_effort)
        first = result.records[0]
        assert first.labels is not None and not all(first.labels) and first.learning_time < 1.0
    assert np.median(efforts) <= 3 and max(efforts) < 20 // 2, efforts


@pytest.mark.slow
def test_blind_is_accepted_on_the_box_task() -> None:
    scene = make_scene("box", 0)
    grid = observe(scene).to_grid()
    robot = planning_spec(head=scene.head)
    critic = TruthCritic(scene)
    problem = problem_of(scene, grid, "box")
    result = make_method("blind", robot).run(problem, critic, np.random.default_rng(0))
    assert result.success, f"{result.status}; labels {[r.labels for r in result.records]}"
    assert result.teaching_effort == critic.reviews <= 5
    assert not any(GroundTruth(scene).check_trajectory(result.trajectory))
