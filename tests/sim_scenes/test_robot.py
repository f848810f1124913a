"""Our Fetch model against the published fetch_ros numbers."""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from sim_scenes.robot import (
    ARM_WITH_TORSO,
    CAMERA_FRAME,
    EE_FRAME,
    FETCH_URDF,
    TUCK,
    colliding_link_pairs,
    load_fetch,
    planning_spec,
)


def _frame_position(model: pin.Model, q: np.ndarray, frame: str) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)].translation


def test_zero_configuration_matches_published_frames():
    fetch = load_fetch()
    q = pin.neutral(fetch.model)
    # fetch_ros URDF, zero joints: gripper_link near (1.128, 0, 0.786), camera (0.164, 0, 1.061)
    np.testing.assert_allclose(
        _frame_position(fetch.model, q, EE_FRAME), [1.1281, 0, 0.78601], atol=1e-4
    )
    np.testing.assert_allclose(
        _frame_position(fetch.model, q, CAMERA_FRAME), [0.16378, 0, 1.06093], atol=1e-4
    )


def test_planning_group_limits_are_the_published_ones():
    spec = planning_spec()
    assert spec.joint_names == ARM_WITH_TORSO and spec.dof == 8
    np.testing.assert_allclose(spec.lower[[0, 1, 2, 4, 6]], [0, -1.6056, -1.221, -2.251, -2.16])
    np.testing.assert_allclose(spec.upper[[0, 1, 2, 4, 6]], [0.38615, 1.6056, 1.518, 2.251, 2.16])
    np.testing.assert_allclose(
        spec.max_velocity, [0.1, 1.256, 1.454, 1.571, 1.521, 1.571, 2.268, 2.268]
    )


def test_reduced_model_agrees_with_full_model_at_random_configurations():
    fetch, head = load_fetch(), (0.3, 0.6)
    spec = planning_spec(head)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(spec.lower, spec.upper)
        full = fetch.full_configuration(q, head)
        for frame in (EE_FRAME, CAMERA_FRAME, "elbow_flex_link"):
            np.testing.assert_allclose(
                _frame_position(spec.model, spec.to_pin(q), frame),
                _frame_position(fetch.model, full, frame),
                atol=1e-9,
            )


def test_description_has_primitive_collisions_and_no_visuals():
    root = ET.parse(FETCH_URDF).getroot()
    assert root.find(".//visual") is None
    shapes = {g.tag for g in root.findall(".//collision/geometry/*")}
    assert shapes <= {"box", "cylinder", "sphere"}
    links = {
        link.get("name") for link in root.findall("link") if link.find("collision") is not None
    }
    for needed in (
        "base_link",
        "torso_lift_link",
        "head_tilt_link",
        "shoulder_pan_link",
        "upperarm_roll_link",
        "elbow_flex_link",
        "forearm_roll_link",
        "wrist_flex_link",
        "wrist_roll_link",
        "gripper_link",
        "l_gripper_finger_link",
    ):
        assert needed in links


@pytest.mark.parametrize("q", [TUCK, np.zeros(8)], ids=["tuck", "zero"])
def test_standard_poses_are_free_of_self_collision(q):
    fetch = load_fetch()
    full = fetch.full_configuration(q, (0.0, 0.0))
    assert colliding_link_pairs(fetch.model, fetch.collision_model, full) <= fetch.disabled_pairs


def test_folding_the_arm_into_the_torso_is_a_self_collision():
    fetch = load_fetch()
    spec = planning_spec()
    # elbow bent fully back with the shoulder lowered drives the forearm into the base/torso
    q = np.array([0.0, 0.0, 1.518, 0.0, 2.251, 0.0, 2.16, 0.0])
    full = fetch.full_configuration(q, (0.0, 0.0))
    checked = {tuple(sorted(p)) for p in spec.self_collision_pairs}
    assert colliding_link_pairs(fetch.model, fetch.collision_model, full) & checked
