"""The headless SAPIEN world: the same robot as pinocchio's, static solids, no hazards."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim_scenes.robot import load_fetch
from sim_scenes.sapien_scene import build_sapien_scene
from sim_scenes.scene import make_scene


@pytest.fixture(scope="module")
def stove():
    return make_scene("stove", 0)


def test_link_poses_agree_with_pinocchio_at_random_configurations(stove) -> None:
    world = build_sapien_scene(stove, robot_q=stove.start_q)
    fetch = load_fetch()
    data = fetch.model.createData()
    rng = np.random.default_rng(11)
    from sim_scenes.robot import planning_spec

    robot = planning_spec(stove.head)
    links = [f.name for f in fetch.model.frames if f.type == pin.FrameType.BODY]
    for _ in range(10):
        q = rng.uniform(robot.lower, robot.upper)
        head = tuple(rng.uniform([-1.5, -0.7], [1.5, 1.4]))
        world.set_configuration(q, head)
        sapien_poses = world.link_poses()
        pin.framesForwardKinematics(fetch.model, data, fetch.full_configuration(q, head))
        for name in links:
            expected = data.oMf[fetch.model.getFrameId(name)].homogeneous
            assert np.allclose(sapien_poses[name], expected, atol=1e-6), name


def test_solids_are_static_actors_and_hazards_are_not_physical(stove) -> None:
    world = build_sapien_scene(stove)
    names = {entity.name for entity in world.scene.entities}
    assert {s.name for s in stove.solids} <= names
    assert not {h.name for h in stove.hazards} & names
    assert world.robot is None
    hazard = stove.hazards[0].pose[:3, 3]
    hit = world.scene.physx_system.raycast(
        hazard.astype(np.float32), np.array([0, 0, -1], np.float32), 2.0
    )
    assert hit is not None and hit.component.entity.name == "stove_top"


def test_sensed_only_world_leaves_out_the_glass() -> None:
    box = make_scene("box", 0)
    names = {e.name for e in build_sapien_scene(box, sensed_only=True).scene.entities}
    assert names == {s.name for s in box.solids if s.sensed}
