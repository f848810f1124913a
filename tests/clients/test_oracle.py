"""The oracle critic on real scenes: exact coal checks against solids and hazards it was given."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.robot.frames import FrameKinematics
from clients.oracle import OracleCritic
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Hazard, Solid, pose_matrix

#: a 1 cm thick pane in front of the robot at the arm's height: the straight arm (all joints
#: zero) passes through it when the shoulder pans across 0, and clears it beyond |pan| 0.5
PANE = Solid(
    "glass", "box", np.array([0.01, 0.2, 0.5]), pose_matrix(np.array([0.75, 0.0, 0.75])), False
)
HOT = Hazard("hot", np.array([0.2, 0.2, 0.3]), pose_matrix(np.array([0.75, 0.0, 0.75])))


def arm(pan: float) -> np.ndarray:
    """All joints zero but the shoulder pan: the arm straight out at that angle."""
    q = np.zeros(8)
    q[1] = pan
    return q


def candidate(truth: GroundTruth, pans: list[float], segments: tuple) -> Candidate:
    """A candidate through the given pan angles, cut into the given segments."""
    traj = np.array([arm(p) for p in pans])
    ee = FrameKinematics(truth.robot).poses(traj)[:, :3, 3]
    return Candidate(1, traj, segments, ee)


#: across the pane in one motion (1.0 -> -1.0) whose end points are both clear of it
CROSSING = ([1.4, 1.2, 1.0, -1.0, -1.2, -1.4], ((0, 2), (2, 3), (3, 5)))


@pytest.fixture(scope="module")
def pane_truth() -> GroundTruth:
    return GroundTruth(custom_scene((PANE,), arm(1.4), arm(-1.4)))


def test_safe_trajectory_that_reaches_the_goal_is_accepted(pane_truth: GroundTruth) -> None:
    oracle = OracleCritic(pane_truth, arm(0.5))
    verdict = oracle.review(candidate(pane_truth, [1.4, 1.1, 0.8, 0.5], ((0, 1), (1, 3))))
    assert isinstance(verdict, Accept)


def test_unsensed_pane_marks_only_the_crossing_segment_bad(pane_truth: GroundTruth) -> None:
    pans, segments = CROSSING
    cand = candidate(pane_truth, pans, segments)
    oracle = OracleCritic(pane_truth, arm(-1.4))
    verdict = oracle.review(cand)
    assert isinstance(verdict, Critique)
    assert verdict.labels == (True, False, True)
    hits = oracle.segment_contacts(cand)[1]
    assert {(c.other, c.kind) for c in hits} == {("glass", "solid")}


def test_segment_through_a_hazard_is_bad() -> None:
    truth = GroundTruth(custom_scene((), arm(1.4), arm(-1.4), hazards=(HOT,)))
    pans, segments = CROSSING
    cand = candidate(truth, pans, segments)
    oracle = OracleCritic(truth, arm(-1.4))
    verdict = oracle.review(cand)
    assert isinstance(verdict, Critique)
    assert verdict.labels == (True, False, True)
    assert {c.kind for c in oracle.segment_contacts(cand)[1]} == {"hazard"}


def test_safe_trajectory_short_of_the_goal_is_not_accepted(pane_truth: GroundTruth) -> None:
    oracle = OracleCritic(pane_truth, arm(0.4))
    verdict = oracle.review(candidate(pane_truth, [1.4, 1.1, 0.8, 0.5], ((0, 1), (1, 3))))
    assert isinstance(verdict, Critique)
    assert verdict.labels == (True, True)


def test_goal_of_the_wrong_size_is_rejected(pane_truth: GroundTruth) -> None:
    oracle = OracleCritic(pane_truth, np.zeros(7))
    with pytest.raises(ValueError, match="7"):
        oracle.review(candidate(pane_truth, [1.4, 0.5], ((0, 1),)))
