"""The world's wire geometry rebuilds the same scene, and executing in SAPIEN reports contacts."""

from __future__ import annotations

import numpy as np

from services.messages import Truth, decode, encode
from services.world import (
    execute_in_sapien,
    problem_message,
    scene_from_messages,
    truth_message,
)
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import TUCK
from sim_scenes.scene import custom_scene, make_scene
from sim_scenes.scene_spec import Solid, pose_matrix


def test_truth_on_the_wire_rebuilds_the_checker() -> None:
    scene = make_scene("box", 0)
    truth = decode(Truth, encode(truth_message("box0", scene)))
    rebuilt = scene_from_messages(problem_message("box0", scene), truth)
    assert [s.name for s in rebuilt.solids] == [s.name for s in scene.solids]
    assert any(not s.sensed for s in truth.solids), "the Box has unsensed faces"
    original, copy = GroundTruth(scene), GroundTruth(rebuilt)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = scene.start_q + rng.normal(scale=0.6, size=8)
        q[0] = np.clip(q[0], 0.0, 0.38)
        assert [str(c) for c in copy.check(q)] == [str(c) for c in original.check(q)]


def test_execution_meets_a_wall_in_the_way() -> None:
    reach = np.array(TUCK, dtype=float)
    reach[[1, 2, 4]] = 0.0
    free = custom_scene((), np.array(TUCK, dtype=float), reach)
    wall = Solid("wall", "box", [0.05, 1.0, 1.0], pose_matrix([0.9, 0.0, 0.8]), False)
    blocked = custom_scene((wall,), free.start_q, reach)
    motion = np.linspace(free.start_q, reach, 20)
    clear = execute_in_sapien(free, motion)
    assert clear.contacts == () and clear.max_tracking_error < 0.05
    hit = execute_in_sapien(blocked, motion)
    assert any("wall" in c for c in hit.contacts)
