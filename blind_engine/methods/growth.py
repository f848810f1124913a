"""Experience that grows: when no path of G_exp is likely to be approved, BLIND plans new
trajectories into it, through via points the posterior expects to be free.

Each new problem is the task's own (its start and goal) with one workspace via point at a random
waypoint time and the pre-grasp pose of G_exp's problems (`methods.experience`). The via point
is the likeliest free (by `SegmentLearner.point_scores`) of several drawn in G_exp's via box, so
the new motions go where the critiques have not found hidden obstacles. Every trajectory
Guided TrajOpt finds is added; the task model is rebuilt on the grown graph with the first
graph's features and cells, and the learner carries its state over (`SegmentLearner.rebase`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.learning.segments import SegmentLearner
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import via_box
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.cells import BodyCells
from blind_engine.task.experience import ExperienceGraph, grown, task_model
from blind_engine.task.features import FeatureMap
from blind_engine.task.model import TaskModel
from blind_engine.trajopt.poses import PoseTarget
from blind_engine.trajopt.solver import random_initial_trajectory

#: via points drawn per new problem; the likeliest free is used
VIA_DRAWS: int = 16


@dataclass
class ExperienceGrower:
    """Grows one episode's G_exp (Algorithm 1's G_exp, extended while the episode runs)."""

    world: World
    problem: Problem
    graph: ExperienceGraph
    cfg: MethodCfg
    features: FeatureMap
    cells: BodyCells

    def grow(
        self, model: TaskModel, learner: SegmentLearner, rng: np.random.Generator
    ) -> tuple[TaskModel, int] | None:
        """Plan cfg.blind.grow_trajectories new trajectories; the task model on the grown graph
        and how many were added, or None if every solve failed."""
        found = [
            t
            for t in (self._plan(learner, rng) for _ in range(self.cfg.blind.grow_trajectories))
            if t is not None
        ]
        if not found:
            return None
        self.graph = grown(self.graph, np.stack(found), self.world.ee_poses)
        return self.model(), len(found)

    def model(self) -> TaskModel:
        """The task model on the current graph, with the first graph's features and cells."""
        p, c = self.problem, self.cfg.blind
        return task_model(
            self.graph,
            p.start,
            p.goal,
            p.start_pose,
            p.goal_pose,
            lambda _: self.features,
            c.length_weight,
            c.switch_cost,
            self.cells.motions,
        )

    def _plan(self, learner: SegmentLearner, rng: np.random.Generator) -> np.ndarray | None:
        """One new trajectory from the task's start, or None if Guided TrajOpt failed."""
        p, n = self.problem, self.cfg.trajopt.n_steps
        lower, upper = via_box(p, self.cfg)
        draws = rng.uniform(lower, upper, size=(VIA_DRAWS, 3))
        via = draws[int(np.argmax(learner.point_scores(draws)))]
        waypoints = self.cfg.blind.experience.waypoints
        layer = int(rng.integers(1, waypoints))
        above = p.goal_pose[:3, 3] + np.array([0.0, 0.0, rng.uniform(*self.cfg.pregrasp)])
        targets = [
            PoseTarget(step=round(layer / (waypoints + 1) * n), position=via),
            PoseTarget(
                step=round(self.cfg.pregrasp_time * n),
                position=above,
                rotation=p.goal_pose[:3, :3],
                orientation_weight=1.0,
            ),
        ]
        robot = self.world.robot
        init = random_initial_trajectory(p.start, p.goal, n, robot.lower, robot.upper, rng)
        result = self.world.planner.solve(p.start, p.goal, targets, init)
        return result.trajectory if result.success else None
