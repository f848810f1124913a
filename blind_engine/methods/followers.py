"""Guided TrajOpt as the path follower of Algorithm 1, line 6."""

from __future__ import annotations

import numpy as np

from blind_engine.loop.episode import Motion
from blind_engine.loop.guidance import make_guidance
from blind_engine.methods.world import World
from blind_engine.task.experience import at_times
from blind_engine.task.model import TaskModel
from blind_engine.trajopt.poses import PoseTarget


def path_init(model: TaskModel, path: tuple[int, ...], steps: np.ndarray) -> np.ndarray:
    """Initial trajectory (steps[-1] + 1, 8) through the path's configurations, node k at waypoint
    steps[k]: along a G_exp trajectory where an edge stays on it (from the start into its first
    waypoint and from its last to the goal too), shifted linearly to meet the path's
    configurations at both ends of the edge (trajectories j >= 1 start from a perturbed start);
    straight in joint space across a switch. The planner then starts from the motion the path
    stands for, not from a chord between its waypoints that may cut through the map."""
    configs, ids, times = model.configs[list(path)], model.trajectory_ids, model.times
    init = np.empty((int(steps[-1]) + 1, configs.shape[1]))
    for k in range(len(path) - 1):
        u, v = path[k], path[k + 1]
        span = np.arange(steps[k], steps[k + 1] + 1)
        a = ((span - steps[k]) / (steps[k + 1] - steps[k]))[:, None]
        line = (1 - a) * configs[k] + a * configs[k + 1]
        own = set() if ids is None else {int(ids[u]), int(ids[v])} - {-1}
        if len(own) == 1 and model.trajectories is not None and times is not None:
            trajectory = model.trajectories[own.pop()]
            tau = (1 - a[:, 0]) * times[u] + a[:, 0] * times[v]
            along = at_times(trajectory, tau)
            ends = at_times(trajectory, np.array([times[u], times[v]]))
            line = along + (1 - a) * (configs[k] - ends[0]) + a * (configs[k + 1] - ends[1])
        init[span] = line
    return init


class GuidedFollower:
    """Guided TrajOpt (formulation (1)) through the poses of a guidance path."""

    def __init__(self, world: World, orientation_weight: float) -> None:
        self.world, self.orientation_weight = world, orientation_weight
        self.n_steps = world.planner.cfg.n_steps

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """Pose targets at the path's interior nodes; initialised through their configurations
        when the model has them (graph: `path_init`), else a straight line (grid)."""
        guidance = make_guidance(model, path, self.n_steps)
        use_rotation = self.orientation_weight > 0 and guidance.rotations is not None
        targets = [
            PoseTarget(
                step=int(guidance.steps[k]),
                position=guidance.positions[k],
                rotation=guidance.rotations[k] if use_rotation else None,
                orientation_weight=self.orientation_weight,
            )
            for k in range(1, len(path) - 1)
        ]
        init = None
        if np.all(np.isfinite(model.configs[list(path)])):
            init = path_init(model, path, guidance.steps)
        start, goal = model.configs[model.start], model.configs[model.goal]
        result = self.world.planner.solve(start, goal, targets, init)
        return Motion(
            success=result.success,
            status=result.status,
            trajectory=result.trajectory,
            segment_steps=guidance.segment_steps,
            ee_positions=self.world.ee_poses(result.trajectory)[0],
            targets_met=tuple(result.targets_met),
        )
