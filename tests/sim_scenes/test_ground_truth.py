"""The exact checker: solids, hazards, self-collision, and motions that cannot skip 1 cm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.robot.frames import FrameKinematics
from sim_scenes.ground_truth import MAX_STEP, GroundTruth
from sim_scenes.robot import TUCK
from sim_scenes.scene import custom_scene, make_scene
from sim_scenes.scene_spec import Hazard, Solid, pose_matrix

#: the arm stretched forward, and the same turned 0.8 rad to the left at the shoulder
REACH = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
TURNED = REACH + np.array([0.0, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def _truth(solids=(), hazards=()) -> GroundTruth:
    return GroundTruth(custom_scene(tuple(solids), TUCK, TUCK, tuple(hazards), head=(0.0, 0.0)))


def _gripper(q: np.ndarray) -> np.ndarray:
    return FrameKinematics(_truth().robot).pose(q)[:3, 3]


def test_free_space_has_no_contacts() -> None:
    truth = _truth()
    assert truth.check(REACH) == [] and truth.is_free(REACH)
    assert truth.check_motion(REACH, TURNED) == []


def test_configuration_in_a_wall_collides_with_it() -> None:
    tip = _gripper(REACH)
    wall = Solid("wall", "box", (0.05, 1.0, 1.0), pose_matrix(tip), sensed=False)
    contacts = _truth([wall]).check(REACH)
    assert contacts and all(c.other == "wall" and c.kind == "solid" for c in contacts)
    assert {c.link for c in contacts} & {"gripper_link", "l_gripper_finger_link"}


def test_a_link_in_a_hazard_is_a_hazard_contact() -> None:
    hot = Hazard("hot", (0.4, 0.4, 0.4), pose_matrix(_gripper(REACH)))
    contacts = _truth(hazards=[hot]).check(REACH)
    assert contacts and {c.kind for c in contacts} == {"hazard"}
    assert _truth(hazards=[hot]).check(TUCK) == []


def test_check_motion_catches_a_1cm_obstacle_between_free_configurations() -> None:
    truth = _truth()
    middle = REACH + 0.5 * (TURNED - REACH)
    cube = Solid("cube", "box", (0.01, 0.01, 0.01), pose_matrix(_gripper(middle)))
    truth = _truth([cube])
    assert truth.is_free(REACH) and truth.is_free(TURNED)
    assert truth.check_motion(REACH, TURNED, max_step=0.5) == []  # endpoints only: missed
    contacts = truth.check_motion(REACH, TURNED)
    assert contacts and contacts[0].other == "cube"
    quarter = REACH + 0.25 * (TURNED - REACH)
    per_segment = truth.check_trajectory(np.array([REACH, quarter, TURNED]))
    assert per_segment[0] == []
    assert per_segment[1] and per_segment[1][0].other == "cube"


def _surface_points(robot, q: np.ndarray) -> np.ndarray:
    """Corners of every collision primitive's local bounding box, in the base frame."""
    geoms = robot.collision_model
    data, gdata = robot.model.createData(), pin.GeometryData(geoms)
    pin.updateGeometryPlacements(robot.model, data, geoms, gdata, robot.to_pin(q))
    points = []
    for g, placement in zip(geoms.geometryObjects, gdata.oMg, strict=True):
        g.geometry.computeLocalAABB()
        low, high = g.geometry.aabb_local.min_, g.geometry.aabb_local.max_
        local = np.array(np.meshgrid(*zip(low, high, strict=True))).reshape(3, -1).T
        points.append(local @ placement.rotation.T + placement.translation)
    return np.concatenate(points)


def test_motion_steps_bound_every_point_displacement() -> None:
    truth = _truth()
    robot = truth.robot
    rng = np.random.default_rng(3)
    for _ in range(5):
        q_a = rng.uniform(robot.lower, robot.upper)
        q_b = q_a + rng.uniform(-0.3, 0.3, robot.dof)
        n = truth.motion_steps(q_a, q_b)
        points = np.array(
            [_surface_points(robot, q_a + s * (q_b - q_a)) for s in np.linspace(0, 1, n + 1)]
        )
        assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=-1)) <= MAX_STEP


def test_self_collision_is_reported() -> None:
    truth = _truth()
    rng = np.random.default_rng(0)
    robot = truth.robot
    for _ in range(3000):
        q = rng.uniform(robot.lower, robot.upper)
        contacts = truth.check(q)
        if contacts:
            assert {c.kind for c in contacts} == {"self"}
            assert all(
                (c.link, c.other) in robot.self_collision_pairs
                or (c.other, c.link) in robot.self_collision_pairs
                for c in contacts
            )
            return
    pytest.fail("no self-colliding configuration in 3000 random samples")


def test_bad_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="finite joint values"):
        _truth().check(np.zeros(7))


def test_a_wall_through_the_fixed_base_is_reported_apart() -> None:
    wall = Solid("wall", "box", (0.05, 2.0, 0.2), pose_matrix((0.2, 0.0, 0.1)))
    truth = _truth([wall])
    assert [c.link for c in truth.base_contacts()] == ["base_link"]
    assert truth.check(REACH) == []


@pytest.mark.slow
def test_contacts_do_not_depend_on_what_the_checker_checked_before() -> None:
    """Two checkers of one scene see the colliding configurations of a random walk in opposite
    orders and report the same contacts at each: the oracle's verdict on a motion is a
    function of the motion. (With one GeometryData reused across calls, 3 of 3569 differed.)"""
    scene = make_scene("box", 0)
    forward, backward = GroundTruth(scene), GroundTruth(scene)
    rng = np.random.default_rng(0)
    q, walk = scene.start_q.copy(), []
    for _ in range(6000):
        q = np.clip(q + rng.normal(0.0, 0.08, q.shape), forward.robot.lower, forward.robot.upper)
        walk.append(q)
    seen = [forward.check(q) for q in walk]
    colliding = [i for i, contacts in enumerate(seen) if contacts]
    assert len(colliding) > 1000
    again = {i: backward.check(walk[i]) for i in reversed(colliding)}
    assert [i for i in colliding if again[i] != seen[i]] == []
