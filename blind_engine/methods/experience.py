"""CreateGexp (Algorithm 1, line 2) for a problem: M problems near it, solved on its map."""

from __future__ import annotations

import numpy as np

from blind_engine.methods.config import MethodCfg
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.experience import Attempt, ExperienceGraph, build_experience_graph
from blind_engine.trajopt.poses import PoseTarget
from blind_engine.trajopt.result import TrajOptResult
from blind_engine.trajopt.solver import random_initial_trajectory


def via_box(problem: Problem, margin: float, above: bool) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner (3,) of the box via points are drawn in: around the start and
    goal gripper positions widened by margin, from the higher of the two up if above."""
    ends = np.vstack([problem.start_pose[:3, 3], problem.goal_pose[:3, 3]])
    lower, upper = ends.min(axis=0) - margin, ends.max(axis=0) + margin
    lower[2] = ends[:, 2].max() if above else ends[:, 2].min() - margin
    return lower, upper


def attempt(result: TrajOptResult) -> Attempt:
    """A solve as G_exp's builder weighs it: the trajectory and how far it misses the map's
    constraints (pose targets left unmet do not count)."""
    return Attempt(result.trajectory, 0.0 if result.success else result.max_violation)


def plan_experience(
    world: World, problem: Problem, cfg: MethodCfg, rng: np.random.Generator
) -> ExperienceGraph:
    """CreateGexp for a problem: M solves on its observed map (`build_experience_graph`).

    Problem 0 is the task's own, solved by plain TrajOpt. TrajOpt's smoothness cost is convex,
    so where the observed map leaves room it falls back to the same line from any
    initialisation; problems j >= 1 therefore start from the task's start with joint noise
    (start_noise, torso_noise; none where that start would be nearer the map than the task's
    start and d_s) and ask Guided TrajOpt to pass the gripper through a workspace via
    point at mid-trajectory (uniform in the box around the start and goal gripper positions
    widened by via_margin, with via_above from the higher of the two up) and through a pre-grasp
    pose above the goal (goal orientation, height drawn from pregrasp) at pregrasp_time, before
    the task's goal; unreachable targets stay unmet. Where obstacles make several local optima
    (the Stove's kitchen) the initialisation picks one, so each problem starts from TRAJOPT's
    random via-point trajectory. Where fewer than M meet the map's constraints, the nearest
    misses, within d_s of them, make up the rest (`build_experience_graph`).
    """
    robot = world.robot
    goal_pose = problem.goal_pose
    lower, upper = via_box(problem, cfg.via_margin, cfg.via_above)
    noise = np.full(robot.dof, cfg.start_noise)
    noise[0] = cfg.torso_noise
    n = cfg.trajopt.n_steps
    keep_clear = min(world.clearance(problem.start), cfg.trajopt.safe_distance)

    def plan(j: int, g: np.random.Generator) -> Attempt:
        if j == 0:
            return attempt(world.planner.solve(problem.start, problem.goal))
        start = np.clip(problem.start + g.normal(0.0, noise), robot.lower, robot.upper)
        if world.clearance(start) < keep_clear:
            start = problem.start  # the noise would push the arm into what the map holds
        above = goal_pose[:3, 3] + np.array([0.0, 0.0, g.uniform(*cfg.pregrasp)])
        targets = [
            PoseTarget(step=n // 2, position=g.uniform(lower, upper)),
            PoseTarget(
                step=round(cfg.pregrasp_time * n),
                position=above,
                rotation=goal_pose[:3, :3],
                orientation_weight=1.0,
            ),
        ]
        init = random_initial_trajectory(start, problem.goal, n, robot.lower, robot.upper, g)
        return attempt(world.planner.solve(start, problem.goal, targets, init))

    m = problem.task.experience_trajectories
    near_miss = cfg.trajopt.safe_distance
    return build_experience_graph(plan, world.ee_poses, m, cfg.blind.experience, rng, near_miss)
