"""Sphere covering and batched kinematics of the Fetch against pinocchio and finite differences."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from blind_engine.robot.kinematics import SphereKinematics
from sim_scenes.robot import planning_spec


@pytest.fixture(scope="module")
def kinematics() -> SphereKinematics:
    return SphereKinematics(planning_spec(head=(0.0, 0.6)))


def inside_points(geometry: coal.CollisionGeometry, rng: np.random.Generator) -> np.ndarray:
    """Points (n, 3) filling a primitive, in its own frame (surfaces included)."""
    if isinstance(geometry, coal.Box):
        return rng.uniform(-1, 1, (3000, 3)) * geometry.halfSide
    if isinstance(geometry, coal.Sphere):
        d = rng.normal(size=(3000, 3))
        return d / np.linalg.norm(d, axis=1, keepdims=True) * geometry.radius
    angle = rng.uniform(0, 2 * np.pi, 3000)
    z = rng.uniform(-1, 1, 3000) * geometry.halfLength
    r = geometry.radius
    return np.stack([r * np.cos(angle), r * np.sin(angle), z], axis=1)


def test_spheres_contain_every_primitive(kinematics: SphereKinematics) -> None:
    robot, s = kinematics.robot, kinematics.spheres
    rng = np.random.default_rng(0)
    for geom in robot.collision_model.geometryObjects:
        link = s.links.index(robot.model.frames[geom.parentFrame].name)
        mine = np.flatnonzero(s.link == link)
        assert np.all(s.joint[mine] == geom.parentJoint)
        points = inside_points(geom.geometry, rng) @ geom.placement.rotation.T
        points += geom.placement.translation
        gap = np.linalg.norm(points[:, None] - s.local[mine][None], axis=2) - s.radius[mine]
        assert gap.min(axis=1).max() <= 1e-9, geom.name


def test_covering_error_of_arm_links_is_a_few_centimetres(kinematics: SphereKinematics) -> None:
    s = kinematics.spheres
    arm = [
        "shoulder_lift_link",
        "upperarm_roll_link",
        "elbow_flex_link",
        "forearm_roll_link",
        "wrist_flex_link",
        "wrist_roll_link",
        "gripper_link",
        "l_gripper_finger_link",
        "r_gripper_finger_link",
    ]
    errors = {name: s.link_overreach[s.links.index(name)] for name in arm}
    assert max(errors.values()) < 0.04, errors
    assert s.count < 250


def test_centres_and_jacobians_match_pinocchio(kinematics: SphereKinematics) -> None:
    robot, s = kinematics.robot, kinematics.spheres
    qs = np.random.default_rng(1).uniform(robot.lower, robot.upper, (6, robot.dof))
    batch = kinematics.evaluate(qs)
    data = robot.model.createData()
    for i, q in enumerate(qs):
        jac = pin.computeJointJacobians(robot.model, data, robot.to_pin(q))
        np.testing.assert_allclose(batch.jv[i], jac[:3], atol=1e-12)
        np.testing.assert_allclose(batch.jw[i], jac[3:], atol=1e-12)
        expected = np.array(
            [data.oMi[int(j)].act(c) for j, c in zip(s.joint, s.local, strict=True)]
        )
        np.testing.assert_allclose(batch.centres[i], expected, atol=1e-12)


def test_sphere_jacobians_match_finite_differences(kinematics: SphereKinematics) -> None:
    robot, s = kinematics.robot, kinematics.spheres
    qs = np.random.default_rng(2).uniform(robot.lower, robot.upper, (3, robot.dof))
    batch = kinematics.evaluate(qs)
    config = np.repeat(np.arange(3), s.count)
    sphere = np.tile(np.arange(s.count), 3)
    jac = kinematics.point_jacobians(batch, config, sphere)
    eps = 1e-6
    for d in range(robot.dof):
        moved = qs.copy()
        moved[:, d] += eps
        fd = (kinematics.evaluate(moved).centres - batch.centres) / eps
        np.testing.assert_allclose(fd.reshape(-1, 3), jac[:, :, d], atol=1e-5)
    normal = np.random.default_rng(3).normal(size=(len(config), 3))
    rows = kinematics.normal_rows(batch, config, sphere, normal)
    np.testing.assert_allclose(rows, np.einsum("ka,kad->kd", normal, jac), atol=1e-12)
