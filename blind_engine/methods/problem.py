"""One motion planning problem as the planner receives it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.task.experience import ExperienceGraph


@dataclass(frozen=True)
class TaskSettings:
    """What the planner is told of a task besides its map: the `[planning]` table of the task's
    description, so that no planning code depends on a task's name."""

    #: the task's name, for records and logs
    name: str
    #: trajectories M of its experience graph (paper Sec. VI-A: 7 for Box, 10 for Stove)
    experience_trajectories: int = 7
    #: whether the share of a segment in unobserved space is one of the paper's features (a map
    #: sensed by a camera has unknown space worth learning about; a map given as geometry not)
    unknown_space_feature: bool = True

    def __post_init__(self) -> None:
        if self.experience_trajectories < 1:
            raise ValueError(
                f"experience_trajectories must be at least 1, got {self.experience_trajectories}"
            )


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
    #: the task's planning settings (M, which features apply)
    task: TaskSettings
    #: a G_exp planned earlier in the same world, reused as Algorithm 1 allows; None: plan one
    experience: ExperienceGraph | None = None
    #: why no G_exp can be planned in this world, found earlier (the graph methods then run on
    #: the workspace grid); None: not known
    no_experience: str | None = None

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
        if self.experience is not None and self.no_experience is not None:
            raise ValueError("a problem has a G_exp or a reason why none can be planned, not both")
