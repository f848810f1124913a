"""Guided TrajOpt as the path follower of Algorithm 1, line 6."""

from __future__ import annotations

import numpy as np

from blind_engine.loop.episode import Motion
from blind_engine.loop.guidance import make_guidance
from blind_engine.methods.world import World
from blind_engine.task.model import TaskModel
from blind_engine.trajopt.poses import PoseTarget


class GuidedFollower:
    """Guided TrajOpt (formulation (1)) through the poses of a guidance path."""

    def __init__(self, world: World, orientation_weight: float) -> None:
        self.world, self.orientation_weight = world, orientation_weight
        self.n_steps = world.planner.cfg.n_steps

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """Pose targets at the path's interior nodes; initialised through their configurations
        when the model has them (graph), else a straight line (grid)."""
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
        configs = model.configs[list(path)]
        if np.all(np.isfinite(configs)):
            t = np.arange(self.n_steps + 1)
            init = np.column_stack(
                [np.interp(t, guidance.steps, configs[:, j]) for j in range(configs.shape[1])]
            )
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
