"""The world's wire geometry rebuilds the same scene and its checker."""

from __future__ import annotations

import numpy as np

from services.messages import Truth
from services.scene_messages import problem_message, scene_from_messages, truth_message
from services.wire import decode, encode
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.scene import make_scene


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
