"""Every method behind one interface, on real worlds: SAPIEN sensing, TrajOpt, exact checking."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from blind_engine.learning.safety import SafetyCfg
from blind_engine.loop.config import BlindCfg
from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import plan_experience
from blind_engine.methods.models import method_task_model
from blind_engine.methods.problem import Problem, TaskSettings
from blind_engine.methods.registry import METHOD_NAMES, make_method
from blind_engine.methods.world import World
from blind_engine.task.experience import ExperienceGraph, graph_of, task_model
from blind_engine.task.features import make_features
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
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
    hot = Hazard("hot", (0.18, 0.18, 0.18), pose_matrix((0.55, -0.1, 0.92)))
    return custom_scene((table,), box.start_q, box.goal_q, hazards=(hot,), head=box.head)


def on_map(scene: Scene, graph: ExperienceGraph | None = None) -> tuple[World, Problem]:
    """The planners' world on a scene's observed map and the scene's planning problem."""
    grid = observe(scene).to_grid()
    poses = (scene.start_pose, scene.goal_pose)
    world = World(planning_geometry(scene.head), grid, MethodCfg().trajopt)
    return world, Problem(scene.start_q, scene.goal_q, *poses, grid, scene.planning, graph)


@pytest.fixture(scope="module")
def hot_plate() -> tuple[Scene, World, Problem]:
    scene = hot_plate_scene()
    world, problem = on_map(scene)
    graph = plan_experience(world, problem, MethodCfg(), np.random.default_rng(0))
    return scene, world, dataclasses.replace(problem, experience=graph)


def test_every_method_name_is_made_and_unknown_names_are_rejected() -> None:
    assert [make_method(n).name for n in METHOD_NAMES] == list(METHOD_NAMES)
    with pytest.raises(ValueError, match="unknown method 'astar'"):
        make_method("astar")
    with pytest.raises(ValueError, match="start must be a finite"):
        Problem(
            np.full(8, np.nan),
            np.zeros(8),
            np.eye(4),
            np.eye(4),
            OccupancyGrid(np.zeros(3), 0.1, np.zeros((1, 1, 1), np.uint8)),
            TaskSettings("box"),
        )
    with pytest.raises(ValueError, match="goal_pose must be a finite 4x4"):
        Problem(
            np.zeros(8),
            np.zeros(8),
            np.eye(4),
            np.eye(3),
            OccupancyGrid(np.zeros(3), 0.1, np.zeros((1, 1, 1), np.uint8)),
            TaskSettings("box"),
        )


def test_the_task_model_is_built_once_per_world_and_graph_and_equals_a_fresh_one(
    hot_plate,
) -> None:
    _, world, problem = hot_plate
    cfg, graph = MethodCfg(), problem.experience
    model = method_task_model(world, problem, graph, cfg.blind, cfg.grid)
    assert method_task_model(world, problem, graph, cfg.blind, cfg.grid) is model
    c = cfg.blind
    fresh = task_model(
        graph,
        problem.start,
        problem.goal,
        problem.start_pose,
        problem.goal_pose,
        lambda p: make_features(c.features, problem.grid, p, c.n_centres, True),
        c.length_weight,
    )
    for name in ("src", "dst", "features", "edge_length", "positions", "configs"):
        np.testing.assert_array_equal(getattr(model, name), getattr(fresh, name))
    copy = dataclasses.replace(graph)
    assert method_task_model(world, problem, copy, cfg.blind, cfg.grid) is not model


def test_a_method_refuses_a_world_planned_with_other_settings(hot_plate) -> None:
    scene, world, problem = hot_plate
    finer = MethodCfg(trajopt=dataclasses.replace(MethodCfg().trajopt, n_steps=12))
    with pytest.raises(ValueError, match="other TrajOpt settings"):
        make_method("trajopt", finer).run(
            world, problem, TruthCritic(scene), np.random.default_rng(0)
        )


def test_graph_methods_run_on_the_grid_where_no_experience_graph_can_be_planned(
    hot_plate,
) -> None:
    """Without a G_exp, BLIND still asks the critic: its loop runs on the workspace grid, so its
    candidates are Grid + Guided TrajOpt's, and its result says why."""
    scene, world, problem = hot_plate
    reason = "no trajectory of G_exp was found in 21 attempts"
    bare = dataclasses.replace(problem, experience=None, no_experience=reason)
    short = dataclasses.replace(MethodCfg(), blind=dataclasses.replace(BlindCfg(), budget=2))
    runs = {}
    for name in ("blind", "grid_gto", "pblind"):
        critic = TruthCritic(scene)
        runs[name] = make_method(name, short).run(world, bare, critic, np.random.default_rng(3))
        assert critic.reviews == len(runs[name].records) >= 1
    blind, grid = runs["blind"], runs["grid_gto"]
    assert blind.fallback == reason and runs["pblind"].fallback == reason
    assert grid.fallback is None
    assert blind.status == f"{grid.status}, on the workspace grid ({reason})"
    assert blind.records[0].path == grid.records[0].path
    with pytest.raises(ValueError, match="not both"):
        dataclasses.replace(problem, no_experience=reason)


def test_blind_grows_its_graph_rather_than_show_a_rejected_path_again(hot_plate) -> None:
    """A G_exp of one trajectory, through the hidden hot zone, holds one path; once its motion
    is rejected, BLIND plans new trajectories into G_exp instead of showing that motion again,
    and never shows a path twice. With growth off, the same path (and motion) comes back."""
    scene, world, problem = hot_plate
    line = world.planner.solve(problem.start, problem.goal)
    assert line.success, line.status
    waypoints = MethodCfg().blind.experience.waypoints
    single = dataclasses.replace(
        problem, experience=graph_of(line.trajectory[None], world.ee_poses, waypoints)
    )
    short = MethodCfg(blind=BlindCfg(budget=6))
    result = make_method("blind", short).run(
        world, single, TruthCritic(scene), np.random.default_rng(0)
    )
    first = result.records[0]
    assert first.labels is not None and not all(first.labels), "the line misses the hot zone"
    assert first.grown == 0 and result.records[1].grown > 0
    interiors = [r.path[1:-1] for r in result.records]
    assert len(set(interiors)) == len(interiors), interiors
    assert len(result.model.configs) > len(single.experience.configs) + 2
    stuck_cfg = MethodCfg(blind=BlindCfg(budget=3, max_growths=0))
    stuck = make_method("blind", stuck_cfg).run(
        world, single, TruthCritic(scene), np.random.default_rng(0)
    )
    assert not stuck.success and {r.path for r in stuck.records} == {first.path}
    assert all(r.labels == first.labels and r.grown == 0 for r in stuck.records)
    with pytest.raises(ValueError, match="max_growths >= 0"):
        BlindCfg(max_growths=-1)


def test_blind_grows_its_graph_when_no_path_is_likely_good(hot_plate) -> None:
    """With an unshown path left, G_exp grows after a rejection only if that path's probability
    that every segment is good is below grow_below."""
    scene, world, problem = hot_plate
    line = world.planner.solve(problem.start, problem.goal)
    assert line.success, line.status
    waypoints = MethodCfg().blind.experience.waypoints
    twice = dataclasses.replace(
        problem,
        experience=graph_of(np.stack([line.trajectory] * 2), world.ee_poses, waypoints),
    )
    grown = {}
    for below in (1e-9, 0.99):
        cfg = MethodCfg(blind=BlindCfg(budget=2, grow_below=below))
        result = make_method("blind", cfg).run(
            world, twice, TruthCritic(scene), np.random.default_rng(0)
        )
        assert result.records[0].labels is not None, "the line misses the hot zone"
        grown[below] = result.records[1].grown
    assert grown[1e-9] == 0 and grown[0.99] > 0, grown


@pytest.mark.slow
def test_blind_learns_to_avoid_an_invisible_hot_zone(hot_plate) -> None:
    """With the same prior in every cell, BLIND's first candidate follows TrajOpt's line into
    the hot zone; it learns from the critique and is accepted within a few more."""
    scene, world, problem = hot_plate
    plain = make_method("trajopt").run(world, problem, TruthCritic(scene), np.random.default_rng(0))
    assert not plain.success and plain.teaching_effort is None
    uniform = MethodCfg(blind=BlindCfg(safety=SafetyCfg(near_seen=0.0)))
    # four seeded runs on one graph: each is accepted, typically within a few critiques (2 in
    # each when measured; one run alone is at the mercy of its seed)
    efforts = []
    for seed in range(4):
        critic = TruthCritic(scene)
        result = make_method("blind", uniform).run(
            world, problem, critic, np.random.default_rng(seed)
        )
        assert result.success, result.status
        assert result.teaching_effort == critic.reviews
        assert not any(GroundTruth(scene).check_trajectory(result.trajectory))
        efforts.append(result.teaching_effort)
        first = result.records[0]
        assert first.labels is not None and not all(first.labels) and first.learning_time < 1.0
        assert all(r.log_safe is not None for r in result.records), "not the segment likelihood"
    assert np.median(efforts) <= 3 and max(efforts) < 20 // 2, efforts


@pytest.mark.slow
def test_blinds_prior_keeps_its_first_candidate_away_from_what_the_camera_saw(hot_plate) -> None:
    """By default hidden obstacles are likelier near observed ones (SafetyCfg.near_seen): the
    first candidate, before any critique, keeps farther from the sensed table than the uniform
    prior's, and so above the hot zone that lies 0.3-0.5 m over the table."""
    scene, world, problem = hot_plate
    truth, first = GroundTruth(scene), {}
    for near_seen in (0.0, SafetyCfg().near_seen):
        cfg = MethodCfg(blind=BlindCfg(safety=SafetyCfg(near_seen=near_seen)))
        episode = make_method("blind", cfg).episode(world, problem, np.random.default_rng(0))
        trajectory = episode.propose().trajectory
        points = world.body_points(trajectory).reshape(-1, 3)
        first[near_seen] = (any(truth.check_trajectory(trajectory)), world.field.distance(points))
    (uniform_bad, uniform_d), (near_bad, near_d) = first[0.0], first[SafetyCfg().near_seen]
    assert uniform_bad and not near_bad
    assert np.median(near_d) > np.median(uniform_d) + 0.02, (
        np.median(near_d),
        np.median(uniform_d),
    )


def test_blind_paper_learns_with_the_papers_likelihood_on_the_same_loop(hot_plate) -> None:
    """The ablation row: BLIND's loop, but BIRL with Sec. V-B's likelihood (reward weights, no
    probability that a path is safe), whatever BlindCfg.likelihood says."""
    scene, world, problem = hot_plate
    cfg = MethodCfg(blind=BlindCfg(budget=3))
    result = make_method("blind_paper", cfg).run(
        world, problem, TruthCritic(scene), np.random.default_rng(0)
    )
    assert result.method == "blind_paper" and result.records
    assert all(r.log_safe is None for r in result.records)
    assert result.records[0].labels is not None, "the first candidate hit nothing to learn from"
    if len(result.records) > 1:
        assert result.records[1].weights is not None and np.any(result.records[1].weights != 0)


@pytest.mark.slow
def test_blind_is_accepted_on_the_box_task() -> None:
    scene = make_scene("box", 0)
    world, problem = on_map(scene)
    critic = TruthCritic(scene)
    result = make_method("blind").run(world, problem, critic, np.random.default_rng(0))
    assert result.success, f"{result.status}; labels {[r.labels for r in result.records]}"
    assert result.teaching_effort == critic.reviews <= 5
    assert not any(GroundTruth(scene).check_trajectory(result.trajectory))
