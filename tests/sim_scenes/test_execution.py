"""Executing in SAPIEN tracks the trajectory and reports the contacts on the way."""

from __future__ import annotations

import numpy as np

from sim_scenes.execution import execute_in_sapien
from sim_scenes.robot import TUCK
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Solid, pose_matrix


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
