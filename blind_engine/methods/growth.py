"""Experience that grows: when every path of G_exp it would choose has been shown (or, if asked
for, none is likely to be approved), BLIND plans new trajectories into it, around the hidden
obstacles the critiques revealed.

The cells the posterior holds possibly occupied (`SegmentLearner.likely_occupied`) are added to
the observed map as obstacles (the robot's own volume at the start and goal kept free), and
TrajOpt solves the task's problem on that map (on the observed map where it finds none there:
the learned obstacles can close every way) from random initialisations, each through a
workspace via point at a random waypoint time: the likeliest free (`SegmentLearner.point_scores`)
of several drawn around the start and goal, below them too (G_exp's lift-carry-lower rule is
what left Box variations 14 and 18 without a safe trajectory). Every trajectory found is added;
the task model is rebuilt on the grown graph with the first graph's features and cells, and the
learner carries its state over (`SegmentLearner.rebase`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.learning.segments import SegmentLearner
from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import OCCUPIED, OccupancyGrid
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import via_box
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.cells import BodyCells
from blind_engine.task.experience import ExperienceGraph, grown, task_model
from blind_engine.task.features import FeatureMap
from blind_engine.task.model import TaskModel
from blind_engine.trajopt.guided import GuidedTrajOpt
from blind_engine.trajopt.poses import PoseTarget
from blind_engine.trajopt.solver import random_initial_trajectory

#: via points drawn per new problem; the likeliest free is used
VIA_DRAWS: int = 16

#: share of the posterior samples in which a cell must be occupied to become an obstacle
OBSTACLE_BELIEF: float = 0.1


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
        planners = (
            GuidedTrajOpt(
                self.world.geometry, DistanceField(self.learned_map(learner)), self.cfg.trajopt
            ),
            self.world.planner,
        )
        found = [
            t
            for t in (
                self._plan(planners, learner, rng) for _ in range(self.cfg.blind.grow_trajectories)
            )
            if t is not None
        ]
        if not found:
            return None
        self.graph = grown(self.graph, np.stack(found), self.world.ee_poses)
        return self.model(), len(found)

    def learned_map(self, learner: SegmentLearner) -> OccupancyGrid:
        """The observed map with the probably occupied cells as obstacles, except where the
        robot's spheres are at the start and the goal."""
        grid = self.problem.grid
        states = grid.states.copy()
        half = 0.5 * self.cells.spacing
        offsets = np.arange(-half, half + 1e-9, grid.resolution)
        cube = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), -1).reshape(-1, 3)
        points = (learner.likely_occupied(OBSTACLE_BELIEF)[:, None] + cube[None]).reshape(-1, 3)
        spheres = self.world.kinematics.spheres
        ends = self.world.kinematics.evaluate(np.stack([self.problem.start, self.problem.goal]))
        centres = ends.centres.reshape(-1, 3)
        radius = np.tile(spheres.radius, 2) + self.cfg.trajopt.safe_distance
        near = np.linalg.norm(points[:, None] - centres[None], axis=-1) < radius[None]
        index = grid.index(points[~near.any(axis=1)])
        inside = np.all((index >= 0) & (index < np.array(states.shape)), axis=1)
        states[tuple(index[inside].T)] = OCCUPIED
        return OccupancyGrid(grid.origin, grid.resolution, states)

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

    def _plan(
        self,
        planners: tuple[GuidedTrajOpt, ...],
        learner: SegmentLearner,
        rng: np.random.Generator,
    ) -> np.ndarray | None:
        """One new trajectory from the task's start, by the first planner that finds one (the
        learned map's, then the observed map's), or None if every one failed."""
        p, n = self.problem, self.cfg.trajopt.n_steps
        lower, upper = via_box(p, self.cfg.via_margin, above=False)
        draws = rng.uniform(lower, upper, size=(VIA_DRAWS, 3))
        via = draws[int(np.argmax(learner.point_scores(draws)))]
        waypoints = self.cfg.blind.experience.waypoints
        step = round(int(rng.integers(1, waypoints + 1)) / (waypoints + 1) * n)
        robot = self.world.robot
        init = random_initial_trajectory(p.start, p.goal, n, robot.lower, robot.upper, rng)
        for planner in planners:
            result = planner.solve(p.start, p.goal, [PoseTarget(step=step, position=via)], init)
            if result.success:
                return result.trajectory
        return None
