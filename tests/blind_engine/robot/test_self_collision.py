"""Self-collision distances of the Fetch: conservative against the exact checker, exact rows."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.map.distance_field import HALF_DIAGONAL
from blind_engine.robot.kinematics import KinematicsBatch, SphereKinematics
from blind_engine.robot.self_collision import SelfCollision, SelfContacts
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import TUCK, planning_spec
from sim_scenes.scene import custom_scene

HEAD = (0.0, 0.6)


@pytest.fixture(scope="module")
def model() -> SelfCollision:
    return SelfCollision(SphereKinematics(planning_spec(head=HEAD)))


def test_every_exact_self_contact_is_seen(model: SelfCollision) -> None:
    robot = model.kinematics.robot
    truth = GroundTruth(custom_scene((), TUCK, TUCK, head=HEAD))
    qs = np.random.default_rng(0).uniform(robot.lower, robot.upper, (300, robot.dof))
    hits = [any(c.kind == "self" for c in truth.check(q)) for q in qs]
    assert sum(hits) >= 10
    contacts = model.contacts(model.kinematics.evaluate(qs), 0.0)
    seen = np.zeros(len(qs), dtype=bool)
    seen[contacts.config] = True
    assert np.all(seen[np.array(hits)])


def test_rows_match_finite_differences(model: SelfCollision) -> None:
    kin = model.kinematics
    qs = np.linspace(TUCK, np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 12)
    batch = kin.evaluate(qs)
    contacts = model.contacts(batch, 0.05)
    assert len(contacts.config) > 20
    rows = model.rows(batch, contacts)
    eps = 1e-6
    for d in range(kin.robot.dof):
        moved = qs.copy()
        moved[:, d] += eps
        after = model.contacts(kin.evaluate(moved), np.inf)
        lookup = dict(zip(zip(after.config, after.key, strict=True), after.value, strict=True))
        fd = np.array([lookup[(m, k)] for m, k in zip(contacts.config, contacts.key, strict=True)])
        fd = (fd - contacts.value) / eps
        # distances are smooth except at ties between nearest boxes of the body fields
        assert np.median(np.abs(fd - rows[:, d])) < 1e-5
        assert np.mean(np.abs(fd - rows[:, d]) < 1e-4) > 0.95


def test_segment_bound_is_below_every_distance_along_the_segment(model: SelfCollision) -> None:
    """The Lipschitz bound (f_a + f_b - |r_b - r_a|) / 2 of each swept key never exceeds the
    contact's distance at configurations between the two ends (small steps: the relative
    position moves along a nearly straight chord)."""
    kin = model.kinematics
    robot = kin.robot
    rng = np.random.default_rng(1)
    ends = rng.uniform(robot.lower, robot.upper, (60, robot.dof))
    qs = np.stack([ends, ends + rng.normal(0.0, 0.04, ends.shape)], axis=1).reshape(-1, robot.dof)
    batch = kin.evaluate(qs)
    a, b = model.sweep(batch, 0.05)
    first = a.config % 2 == 0  # the segments between each pair of ends
    a, b = (
        SelfContacts(*(getattr(x, f)[first] for f in SelfContacts.__dataclass_fields__))
        for x in (a, b)
    )
    assert len(a.key) > 50
    bound = 0.5 * (a.value + b.value - np.linalg.norm(b.relative - a.relative, axis=1))
    for s in np.linspace(0.1, 0.9, 9):
        middle = qs[a.config] + s * (qs[b.config] - qs[a.config])
        inner = model.at(kin.evaluate(middle), np.arange(len(a.key)), a.key)
        assert np.all(bound <= inner.value + 1e-3)


def _numpy_bounds(model: SelfCollision, batch: KinematicsBatch) -> tuple[np.ndarray, np.ndarray]:
    """The bounds' definition in numpy: sphere pair distances, and the body keys' centres in
    their joint's frame read at the nearest voxel centre of their field less half a diagonal."""
    radius = model.kinematics.spheres.radius
    pairs, body, body_joint, body_field, fields = model.arrays()
    i, j = pairs[:, 0], pairs[:, 1]
    pair = batch.centres[:, i] - batch.centres[:, j]
    rot, pos = batch.joint_rot[:, body_joint], batch.joint_pos[:, body_joint]
    local = np.einsum("mkba,mkb->mka", rot, batch.centres[:, body] - pos)
    lower = np.empty(local.shape[:2])
    for f, (values, _, _, first, upper, shape, res, padding) in enumerate(fields):
        mine = body_field == f
        p = local[:, mine]
        clamped = np.minimum(np.maximum(p, first), upper)
        outside = np.sqrt(np.einsum("...a,...a->...", p - clamped, p - clamped))
        u = np.clip(np.rint((clamped - first) / res), 0, shape - 1).astype(np.int64)
        flat = u @ np.array([shape[1] * shape[2], shape[2], 1])
        inside = values[flat] - HALF_DIAGONAL * res
        lower[:, mine] = np.where(outside > 0, padding + outside, inside)
    bound = np.concatenate(
        [
            np.sqrt(np.einsum("...a,...a->...", pair, pair)) - radius[i] - radius[j],
            lower - radius[body],
        ],
        axis=1,
    )
    return bound, np.concatenate([pair, local], axis=1)


def test_compiled_bounds_choose_the_keys_their_numpy_definition_chooses(
    model: SelfCollision,
) -> None:
    """The compiled bounds are their numpy definition's, bit for bit, and pick the same keys at
    configurations and along segments."""
    kin, robot = model.kinematics, model.kinematics.robot
    rng = np.random.default_rng(2)
    qs = np.linspace(TUCK, rng.uniform(robot.lower, robot.upper), 30)
    qs = np.vstack([qs, rng.uniform(robot.lower, robot.upper, (30, robot.dof))])
    batch = kin.evaluate(qs)
    bound, relative = _numpy_bounds(model, batch)
    np.testing.assert_array_equal(model.bounds(batch), bound)
    near = 0.05
    contacts = model.contacts(batch, near)
    chosen = model.at(batch, *np.nonzero(bound < near))
    keep = chosen.value < near
    np.testing.assert_array_equal(contacts.config, chosen.config[keep])
    np.testing.assert_array_equal(contacts.key, chosen.key[keep])
    moved = np.sqrt(np.einsum("...a,...a->...", *(2 * [relative[1:] - relative[:-1]])))
    segment, key = np.nonzero(0.5 * (bound[:-1] + bound[1:] - moved) < near)
    assert len(segment) > 100
    a, b = model.sweep(batch, near, refine=0.0)
    np.testing.assert_array_equal(a.config, segment)
    np.testing.assert_array_equal(a.key, key)
    np.testing.assert_array_equal(b.config, segment + 1)
    exact = model.at(batch, segment, key, moved[segment, key])
    np.testing.assert_array_equal(a.value, exact.value)
