"""The oracle critic: the paper's stand-in for the human, an exact checker on the full world.

Sec. VI-A of the paper: "we used an exact collision checker with the full workspace geometry
instead of a human". Pure computation, no I/O, so the services team can wrap it as a client.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from blind_engine.loop.critique import Accept, Candidate, Critique

if TYPE_CHECKING:
    from sim_scenes.ground_truth import Contact, GroundTruth


#: joint tolerance of the goal check, rad or m: the planners end exactly at the goal
GOAL_TOLERANCE: float = 1e-3


class OracleCritic:
    """Labels a segment bad if any configuration along it touches a solid, a hazard or itself.

    Every solid counts, sensed or not; a link inside a hazard region (the Stove's hot zone) counts
    too; so does self-collision, which no human would approve either. A candidate is accepted when
    no segment is bad and its last waypoint is the goal configuration.
    """

    def __init__(
        self, truth: GroundTruth, goal: np.ndarray, goal_tolerance: float = GOAL_TOLERANCE
    ) -> None:
        """Check against `truth`; the last waypoint must match `goal` (dof,) to `goal_tolerance`
        (rad or m, per joint)."""
        goal = np.asarray(goal, dtype=float)
        if goal.ndim != 1 or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal must be a finite (dof,) configuration, got {goal!r}")
        if not (np.isfinite(goal_tolerance) and goal_tolerance >= 0):
            raise ValueError(f"goal_tolerance must be >= 0, got {goal_tolerance!r}")
        self.truth = truth
        self.goal = goal
        self.goal_tolerance = float(goal_tolerance)

    def segment_contacts(self, candidate: Candidate) -> tuple[tuple[Contact, ...], ...]:
        """Per segment, the contacts of its first colliding motion (empty when the segment is safe).

        Each straight joint-space motion between consecutive waypoints is checked with
        `GroundTruth.check_motion` at its default step, which cannot skip a 1 cm obstacle.
        """
        traj = candidate.trajectory
        if traj.shape[1] != self.goal.shape[0]:
            raise ValueError(
                f"candidate has {traj.shape[1]} joints but the goal has {self.goal.shape[0]}"
            )
        out = []
        for start, end in candidate.segment_steps:
            hits: tuple[Contact, ...] = ()
            for t in range(start, end):
                hits = tuple(self.truth.check_motion(traj[t], traj[t + 1]))
                if hits:
                    break
            out.append(hits)
        return tuple(out)

    def reaches_goal(self, candidate: Candidate) -> bool:
        """Whether the candidate's last waypoint is the goal configuration, to the tolerance."""
        error = np.max(np.abs(candidate.trajectory[-1] - self.goal))
        return bool(error <= self.goal_tolerance)

    @staticmethod
    def verdict(contacts: tuple[tuple[Contact, ...], ...], reaches_goal: bool) -> Accept | Critique:
        """Accept when no segment has contacts and the goal is reached, else label the segments."""
        labels = tuple(not hits for hits in contacts)
        if all(labels) and reaches_goal:
            return Accept()
        return Critique(labels)

    def review(self, candidate: Candidate) -> Accept | Critique:
        """Accept a safe candidate that reaches the goal; otherwise label every segment."""
        return self.verdict(self.segment_contacts(candidate), self.reaches_goal(candidate))
