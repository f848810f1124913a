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


def _numpy_at(
    model: SelfCollision, batch: KinematicsBatch, config: np.ndarray, key: np.ndarray, refine
) -> list[np.ndarray]:
    """The contacts' numpy definition: sphere pairs from their centres, body keys from their
    field's query in their joint's frame."""
    kin, s, n = model.kinematics, model.kinematics.spheres, len(key)
    pairs, body, body_joint, body_field, _ = model.arrays()
    out = [np.empty(n), np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))]
    out += [np.empty((n, 3)), np.empty((n, 3))]
    out += [np.empty((n, kin.robot.dof), dtype=bool), np.empty((n, kin.robot.dof), dtype=bool)]
    value, relative, axes, normal, point_a, point_b, support_a, support_b = out
    (pair,) = np.nonzero(key < len(pairs))
    m, i, j = config[pair], pairs[key[pair], 0], pairs[key[pair], 1]
    diff = batch.centres[m, i] - batch.centres[m, j]
    dist = np.linalg.norm(diff, axis=1)
    value[pair] = dist - s.radius[i] - s.radius[j]
    relative[pair], axes[pair] = diff, np.eye(3)
    normal[pair] = diff / np.maximum(dist, 1e-12)[:, None]
    point_a[pair], point_b[pair] = batch.centres[m, i], batch.centres[m, j]
    support_a[pair], support_b[pair] = kin.support[i], kin.support[j]
    (mine,) = np.nonzero(key >= len(pairs))
    b = key[mine] - len(pairs)
    for f, (_, field, *_) in enumerate(model._fields):  # the body fields' DistanceFields
        ours = b[body_field[b] == f]
        here = mine[body_field[b] == f]
        m, sphere, joint = config[here], body[ours], body_joint[ours]
        rot, pos = batch.joint_rot[m, joint], batch.joint_pos[m, joint]
        world = batch.centres[m, sphere]
        local = np.einsum("kba,kb->ka", rot, world - pos)
        radius = s.radius[sphere]
        v, grad = field.query(local, refine=None if refine is None else refine[here] + radius)
        value[here] = v - radius
        relative[here], axes[here] = local, rot
        normal[here] = np.einsum("kab,kb->ka", rot, grad)
        point_a[here] = point_b[here] = world
        support_a[here], support_b[here] = kin.support[sphere], kin.joint_support[joint]
    return out


def test_compiled_contacts_are_their_numpy_definition(model: SelfCollision) -> None:
    """Contacts at chosen keys, bit for bit their numpy definition, exact or from the tables."""
    kin, robot = model.kinematics, model.kinematics.robot
    rng = np.random.default_rng(3)
    batch = kin.evaluate(rng.uniform(robot.lower, robot.upper, (40, robot.dof)))
    n_pairs = len(model.arrays()[0])
    # as many body keys as pair keys: their gradients' last bits depend on the sums' order
    key = np.concatenate(
        [rng.integers(0, n_pairs, 3000), rng.integers(n_pairs, model.n_keys, 3000)]
    )
    config = rng.integers(0, 40, len(key))
    for refine in (None, rng.uniform(-0.05, 0.1, len(key))):
        got = model.at(batch, config, key, refine)
        want = _numpy_at(model, batch, config, key, refine)
        names = ("value", "relative", "axes", "normal", "point_a", "point_b")
        names += ("support_a", "support_b")
        for name, expected in zip(names, want, strict=True):
            np.testing.assert_array_equal(getattr(got, name), expected, err_msg=name)
    with pytest.raises(ValueError, match="out of range"):
        model.at(batch, config[:1], np.array([model.n_keys]))
