"""CreateGexp on a real world: TrajOpt on the observed map, and its nearest misses where no solve
meets the constraints."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import plan_experience
from blind_engine.methods.followers import GuidedFollower
from blind_engine.methods.models import method_task_model
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from sim_scenes.scene import make_scene
from sim_scenes.sensing import observe


@pytest.mark.slow
def test_a_world_whose_ends_touch_the_map_gets_a_graph_of_near_misses_clear_of_it() -> None:
    """Stove variation 32: the observed voxels reach into the arm at its start, and no solve
    meets d_s near the goal, so G_exp once had no trajectory (and BLIND ran on the grid). Now
    the nearest misses make it up: each keeps out of the map's voxels between its ends, and some
    are safe in the full world."""
    scene = make_scene("stove", 32)
    grid = observe(scene).to_grid()
    cfg = MethodCfg()
    world = World(planning_geometry(scene.head), grid, cfg.trajopt)
    problem = Problem(
        scene.start_q, scene.goal_q, scene.start_pose, scene.goal_pose, grid, scene.planning
    )
    assert world.clearance(problem.start) < 0  # the world is what the test is about
    graph = plan_experience(world, problem, cfg, np.random.default_rng(0))
    assert len(graph.trajectories) == scene.planning.experience_trajectories
    assert np.all(graph.shortfalls > 0), graph.shortfalls  # none met the constraints
    assert np.all(graph.shortfalls <= cfg.trajopt.safe_distance)
    assert np.all(np.diff(graph.shortfalls) >= 0)
    relax = round(cfg.trajopt.endpoint_hold_steps + cfg.trajopt.endpoint_relax_steps)
    for trajectory in graph.trajectories:
        inner = trajectory[relax + 1 : -relax - 1]
        assert min(world.clearance(q) for q in inner) >= 0
    truth = GroundTruth(scene)
    assert any(not any(truth.check_trajectory(t)) for t in graph.trajectories)
    # Guided TrajOpt through a trajectory's own poses misses the constraints with or without
    # them, so it keeps them: the candidate follows its guidance
    model = method_task_model(world, problem, graph, cfg.blind, cfg.grid)
    path = model.trajectory_paths()[0]
    motion = GuidedFollower(world, cfg.blind.orientation_weight).follow(
        model, path, np.random.default_rng(0)
    )
    assert "targets kept" in motion.status or motion.success, motion.status
    assert sum(motion.targets_met) >= len(motion.targets_met) - 1, motion.targets_met
