"""What the critic sees and says: a candidate trajectory cut into segments, and its verdict.

Segment k of a candidate is the motion between consecutive guidance targets, i.e. edge k of the
guidance path P (Sec. V-B of the paper); a critique labels each segment good (True) or bad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, eq=False)
class Candidate:
    """A trajectory shown to the critic, with the waypoint range of each guidance segment."""

    #: 1-based index of the query in the episode (Algorithm 1, line 4)
    iteration: int
    #: joint-space waypoints in ARM_WITH_TORSO order, rad or m, shape (T+1, 8)
    trajectory: np.ndarray
    #: (start_step, end_step) per segment, contiguous from 0 to T, start < end
    segment_steps: tuple[tuple[int, int], ...]
    #: end-effector (gripper_link) position at each waypoint, metres, shape (T+1, 3)
    ee_positions: np.ndarray

    def __post_init__(self) -> None:
        trajectory = np.asarray(self.trajectory, dtype=float)
        ee = np.asarray(self.ee_positions, dtype=float)
        if self.iteration < 1:
            raise ValueError(f"iteration must be >= 1, got {self.iteration}")
        if trajectory.ndim != 2 or trajectory.shape[0] < 2 or not np.all(np.isfinite(trajectory)):
            raise ValueError(
                f"trajectory must be a finite (T+1, dof) array with T >= 1, got {trajectory.shape}"
            )
        if ee.shape != (trajectory.shape[0], 3) or not np.all(np.isfinite(ee)):
            raise ValueError(
                f"ee_positions must be finite with shape ({trajectory.shape[0]}, 3), got {ee.shape}"
            )
        steps = tuple((int(a), int(b)) for a, b in self.segment_steps)
        last = trajectory.shape[0] - 1
        if not steps:
            raise ValueError("segment_steps must hold at least one segment")
        ends = [0] + [b for _, b in steps[:-1]]
        if (
            any(a != e for (a, _), e in zip(steps, ends, strict=True))
            or any(a >= b for a, b in steps)
            or steps[-1][1] != last
        ):
            raise ValueError(
                f"segment_steps must be contiguous ranges from 0 to {last} with start < end, "
                f"got {steps}"
            )
        object.__setattr__(self, "trajectory", trajectory)
        object.__setattr__(self, "ee_positions", ee)
        object.__setattr__(self, "segment_steps", steps)

    @property
    def n_segments(self) -> int:
        """Number of segments the critic must label."""
        return len(self.segment_steps)

    def segment(self, k: int) -> np.ndarray:
        """Waypoints (n, dof) of segment k, both ends included."""
        a, b = self.segment_steps[k]
        return self.trajectory[a : b + 1]


@dataclass(frozen=True)
class Accept:
    """The critic approves the candidate for execution (Algorithm 1, line 7)."""


@dataclass(frozen=True)
class Critique:
    """Per-segment labels of a rejected candidate (Algorithm 1, line 10): True = good (C+)."""

    #: one label per segment of the candidate, True = good, False = bad
    labels: tuple[bool, ...]

    def __post_init__(self) -> None:
        labels = tuple(self.labels)
        if not labels or not all(isinstance(x, (bool, np.bool_)) for x in labels):
            raise ValueError(f"labels must be a non-empty sequence of booleans, got {labels!r}")
        object.__setattr__(self, "labels", tuple(bool(x) for x in labels))

    def check(self, candidate: Candidate) -> None:
        """Raise ValueError unless there is exactly one label per segment of candidate."""
        if len(self.labels) != candidate.n_segments:
            raise ValueError(
                f"critique has {len(self.labels)} labels for a candidate with "
                f"{candidate.n_segments} segments"
            )


@runtime_checkable
class Critic(Protocol):
    """Anything that judges candidates: the oracle, a human over zenoh, a test rule."""

    def review(self, candidate: Candidate) -> Accept | Critique:
        """Approve the candidate, or label each of its segments good or bad."""
        ...
