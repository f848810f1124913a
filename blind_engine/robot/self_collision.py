"""Self-collision of the planning group: sphere pairs between arm links, fields for the body.

Links moved by at most one joint (base, fixed torso, and everything on the torso lift: bellows,
head) form the body. Covering their large primitives with spheres is coarse (the base cylinder
alone would reach ~20 cm beyond itself), so each arm link is checked against a distance field of
the body links it may touch, voxelised once in the body joint's frame. Arm-arm pairs are sphere
pairs. Body-body pairs are not checked: the torso lift only slides its links along the fixed
torso.

Each contact also reports the position of its first point relative to the second (`relative`, in
the frame its distance is measured in), so that a planner can bound the distance between two
configurations: the distance is 1-Lipschitz in that relative position.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from blind_engine.map.distance_field import DistanceField, DistanceFieldCfg
from blind_engine.map.occupancy import FREE, OCCUPIED, OccupancyGrid
from blind_engine.robot._self_collision import SelfDistances
from blind_engine.robot.kinematics import KinematicsBatch, SphereKinematics
from blind_engine.robot.spheres import distance_outside

#: voxel size of the body fields, metres (the voxelisation adds at most half of it)
BODY_RESOLUTION: float = 0.02

#: free space around the body fields, metres: beyond it a field reads only a lower bound, which
#: must clear the largest arm sphere (0.107 m, shoulder pan) plus self_distance and the
#: linearisation margin, or a sphere above the base's field reads a false contact (at 0.1 m the
#: shoulder pan read -0.025 m instead of 0.12 m on Stove v1)
BODY_PADDING: float = 0.25

#: random configurations sampled to find arm sphere pairs that can come close
PAIR_SAMPLES: int = 1000

#: arm sphere pairs never closer than this in the samples are not checked, metres
REACH: float = 0.1


@dataclass(frozen=True, eq=False)
class SelfContacts:
    """Candidate self-collision contacts: distance value[k] between two points of the robot."""

    #: configuration index (K,)
    config: np.ndarray
    #: which sphere pair or sphere-body pair, stable across configurations (K,)
    key: np.ndarray
    #: signed distance, metres (K,)
    value: np.ndarray
    #: position of the first point relative to the second (sphere pairs: in world axes) or to
    #: the body joint (body fields: in its frame), metres (K, 3), and that frame's axes (K, 3, 3)
    relative: np.ndarray
    axes: np.ndarray
    #: unit normal pointing from the second point towards the first (K, 3)
    normal: np.ndarray
    #: the two points (K, 3) and the joints that move each (K, dof)
    point_a: np.ndarray
    support_a: np.ndarray
    point_b: np.ndarray
    support_b: np.ndarray


class SelfCollision:
    """Distances between robot links that may collide, at many configurations at once."""

    def __init__(self, kinematics: SphereKinematics) -> None:
        self.kinematics = kinematics
        s, model = kinematics.spheres, kinematics.robot.model
        body = np.array([len(model.supports[int(j)]) <= 2 for j in s.link_joint])
        arm_pairs, partners = [], {}
        for lp, (a, b) in enumerate(s.link_pairs):
            if body[a] and body[b]:
                continue
            if not body[a] and not body[b]:
                arm_pairs.append(lp)
                continue
            arm, other = (a, b) if body[b] else (b, a)
            partners.setdefault((arm, int(s.link_joint[other])), set()).add(other)
        self._link_pairs, self._pairs, self._offsets = _reachable_pairs(kinematics, arm_pairs)
        groups = {}
        for (arm, joint), links in partners.items():
            groups.setdefault((joint, frozenset(links)), []).append(arm)
        #: per body field: its joint, the field, the arm spheres checked against it (grouped by
        #: link, in link order), their links, and the first of their contact keys
        self._fields = []
        offset = len(self._pairs)
        for (joint, links), arms in groups.items():
            arms = np.array(sorted(arms))
            spheres = np.flatnonzero(np.isin(s.link, arms))
            field = _body_field(kinematics, joint, links)
            self._fields.append((joint, field, spheres, arms, offset))
            offset += len(spheres)
        self.n_keys = offset
        #: the body keys (after the sphere pairs): their sphere, joint and field, and the fields
        #: stacked for one lookup of all of them
        self._body = np.concatenate([f[2] for f in self._fields] or [np.zeros(0, dtype=int)])
        self._body_joint = np.concatenate(
            [np.full(len(f[2]), f[0]) for f in self._fields] or [np.zeros(0, dtype=int)]
        )
        self._body_field = np.concatenate(
            [np.full(len(f[2]), i) for i, f in enumerate(self._fields)] or [np.zeros(0, dtype=int)]
        )
        #: the bounds that choose which contacts to evaluate, and the contacts, compiled
        #: (`_self_collision.cpp`)
        pairs, body, body_joint, body_field, fields = self.arrays()
        self._kernel = SelfDistances(pairs, s.radius, body, body_joint, body_field, fields)
        #: the joints that move each point of a contact key, (n_keys, dof) each
        self._support_a = np.concatenate(
            [kinematics.support[pairs[:, 0]], kinematics.support[body]]
        )
        self._support_b = np.concatenate(
            [kinematics.support[pairs[:, 1]], kinematics.joint_support[body_joint]]
        )
        first = len(self._link_pairs)
        groups = [np.repeat(np.arange(first), np.diff(self._offsets))]
        for _, _, spheres, arms, _ in self._fields:
            groups.append(first + np.searchsorted(arms, s.link[spheres]))
            first += len(arms)
        #: which link pair (or arm link and body field) each contact key belongs to, (n_keys,)
        self.key_group = np.concatenate(groups).astype(np.int64)

    def contacts(
        self, batch: KinematicsBatch, near: float, refine: float | None = None
    ) -> SelfContacts:
        """Contacts closer than `near` at every configuration of a batch, evaluated as `at`
        does."""
        found = self.at(batch, *np.nonzero(self.bounds(batch) < near), refine)
        return _subset(found, found.value < near)

    def bounds(self, batch: KinematicsBatch) -> np.ndarray:
        """Lower bounds (M, keys) of every contact's distance at every configuration of a batch:
        sphere pair distances, and the body fields' nearest-centre bounds (compiled)."""
        return self._kernel.bounds(batch.centres, batch.joint_rot, batch.joint_pos)

    def sweep(
        self, batch: KinematicsBatch, near: float, refine: float | None = None
    ) -> tuple[SelfContacts, SelfContacts]:
        """The contacts, at both ends, of each segment between consecutive configurations of a
        batch and each key whose distance along the segment may fall below `near` by the
        1-Lipschitz bound (f_a + f_b - |r_b - r_a|) / 2 (r: `relative`), evaluated as `at`
        does with `refine` raised by |r_b - r_a| (the first's config is the segment)."""
        segment, key, moved = self._kernel.sweep(
            batch.centres, batch.joint_rot, batch.joint_pos, near
        )
        if refine is not None:
            refine = refine + moved
        return self.at(batch, segment, key, refine), self.at(batch, segment + 1, key, refine)

    def arrays(self) -> tuple:
        """The model for compiled code: sphere pairs (P, 2); per body key its sphere, body joint
        and field (B,) each; the body fields' `DistanceField.arrays`."""
        fields = [f[1].arrays() for f in self._fields]
        return self._pairs, self._body, self._body_joint, self._body_field, fields

    def at(
        self,
        batch: KinematicsBatch,
        config: np.ndarray,
        key: np.ndarray,
        refine: float | np.ndarray | None = None,
    ) -> SelfContacts:
        """The contacts of given keys (K,) at given configurations (K,) of a batch (compiled).
        Distances to the body fields below `refine` (a number or one per contact) are exact, the
        rest read from the fields' tables (default: all exact)."""
        config, key = np.asarray(config, dtype=np.int64), np.asarray(key, dtype=np.int64)
        if refine is not None:
            refine = np.broadcast_to(np.asarray(refine, dtype=float), key.shape)
        value, relative, axes, normal, point_a, point_b = self._kernel.at(
            batch.centres, batch.joint_rot, batch.joint_pos, config, key, refine
        )
        return SelfContacts(
            config,
            key,
            value,
            relative,
            axes,
            normal,
            point_a,
            self._support_a[key],
            point_b,
            self._support_b[key],
        )

    def rows(self, batch: KinematicsBatch, contacts: SelfContacts) -> np.ndarray:
        """Rows (K, dof): derivative of each contact's distance with respect to the joints."""
        c, n = contacts, contacts.normal
        rows = self.kinematics.point_rows(batch, c.config, c.point_a, c.support_a, n)
        return rows - self.kinematics.point_rows(batch, c.config, c.point_b, c.support_b, n)


def _subset(contacts: SelfContacts, keep: np.ndarray) -> SelfContacts:
    """The contacts selected by a mask or an index array."""
    return SelfContacts(*(getattr(contacts, f.name)[keep] for f in dataclasses.fields(contacts)))


def _reachable_pairs(
    kinematics: SphereKinematics, link_pairs: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arm link pairs, their sphere pairs that come within REACH in sampled configurations
    (grouped by link pair), and the group offsets.

    Links two joints apart always touch near their shared joint, but most of their sphere pairs
    can never meet; dropping those once keeps the per-iteration work small.
    """
    s, robot = kinematics.spheres, kinematics.robot
    rng = np.random.default_rng(0)
    qs = rng.uniform(robot.lower, robot.upper, (PAIR_SAMPLES, robot.dof))
    closest = np.full(len(s.self_pairs), np.inf)
    i, j = s.self_pairs[:, 0], s.self_pairs[:, 1]
    for chunk in np.array_split(qs, max(PAIR_SAMPLES // 100, 1)):
        c = kinematics.evaluate(chunk).centres
        d = np.linalg.norm(c[:, i] - c[:, j], axis=2) - s.radius[i] - s.radius[j]
        closest = np.minimum(closest, d.min(axis=0))
    kept_links, blocks = [], []
    for lp in link_pairs:
        block = np.arange(s.pair_offsets[lp], s.pair_offsets[lp + 1])
        block = block[closest[block] < REACH]
        if len(block):
            kept_links.append(lp)
            blocks.append(s.self_pairs[block])
    offsets = np.concatenate([[0], np.cumsum([len(b) for b in blocks])]).astype(int)
    pairs = np.concatenate(blocks) if blocks else np.zeros((0, 2), dtype=int)
    return np.array(kept_links, dtype=int), pairs, offsets


def _body_field(kinematics: SphereKinematics, joint: int, links: frozenset[int]) -> DistanceField:
    """Distance field of the primitives of some body links, in their joint's frame."""
    robot = kinematics.robot
    names = {kinematics.spheres.links[i] for i in links}
    geoms = [
        g
        for g in robot.collision_model.geometryObjects
        if robot.model.frames[g.parentFrame].name in names
    ]
    corners = []
    for g in geoms:
        g.geometry.computeLocalAABB()
        box = g.geometry.aabb_local
        local = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
        local = box.min_ + local * (box.max_ - box.min_)
        corners.append(local @ g.placement.rotation.T + g.placement.translation)
    corners = np.concatenate(corners)
    lo = corners.min(axis=0) - BODY_RESOLUTION
    hi = corners.max(axis=0) + BODY_RESOLUTION
    shape = np.ceil((hi - lo) / BODY_RESOLUTION).astype(int)
    centres = lo + (np.indices(shape).reshape(3, -1).T + 0.5) * BODY_RESOLUTION
    gap = np.full(len(centres), np.inf)
    for g in geoms:
        inside = (centres - g.placement.translation) @ g.placement.rotation
        gap = np.minimum(gap, distance_outside(g.geometry, inside))
    states = np.where(gap <= 0.5 * BODY_RESOLUTION, OCCUPIED, FREE).astype(np.uint8)
    grid = OccupancyGrid(lo, BODY_RESOLUTION, states.reshape(shape))
    return DistanceField(grid, DistanceFieldCfg(padding=BODY_PADDING))
