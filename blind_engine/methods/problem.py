"""One motion planning problem as the planner receives it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.task.experience import ExperienceGraph


@dataclass(frozen=True, eq=False)
class Problem:
    """One motion planning problem on the robot's observed map."""

    #: start configuration, shape (8,)
    start: np.ndarray
    #: goal configuration, shape (8,)
    goal: np.ndarray
    #: end-effector poses (4, 4) at the start and at the goal
    start_pose: np.ndarray
    goal_pose: np.ndarray
    #: the observed map
    grid: OccupancyGrid
    #: task name ("box", "stove", ...): picks M and the paper's feature set
    task: str
    #: a G_exp planned earlier in the same world, reused as Algorithm 1 allows; None: plan one
    experience: ExperienceGraph | None = None

    def __post_init__(self) -> None:
        for name in ("start", "goal"):
            q = np.asarray(getattr(self, name), dtype=float)
            if q.ndim != 1 or not np.all(np.isfinite(q)):
                raise ValueError(f"{name} must be a finite (dof,) configuration, got {q!r}")
            object.__setattr__(self, name, q)
        for name in ("start_pose", "goal_pose"):
            pose = np.asarray(getattr(self, name), dtype=float)
            if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                raise ValueError(f"{name} must be a finite 4x4 pose, got {pose!r:.200}")
            object.__setattr__(self, name, pose)
