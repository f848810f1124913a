"""Self-collision of the planning group: sphere pairs between arm links, fields for the body.

Links moved by at most one joint (base, fixed torso, and everything on the torso lift: bellows,
head) form the body. Covering their large primitives with spheres is coarse (the base cylinder
alone would reach ~20 cm beyond itself), so each arm link is checked against a distance field of
the body links it may touch, voxelised once in the body joint's frame. Arm-arm pairs are sphere
pairs, culled with the links' bounding spheres. Body-body pairs are not checked: the torso lift
only slides its links along the fixed torso.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.map.distance_field import DistanceField, DistanceFieldCfg
from blind_engine.map.occupancy import FREE, OCCUPIED, OccupancyGrid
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
        self._fields = []
        for (joint, links), arms in groups.items():
            arms = np.array(sorted(arms))
            spheres = np.flatnonzero(np.isin(s.link, arms))  # grouped by link, in link order
            self._fields.append((joint, _body_field(kinematics, joint, links), spheres, arms))
        self.n_keys = len(self._pairs) + sum(len(f[2]) for f in self._fields)

    def contacts(self, batch: KinematicsBatch, near: float) -> SelfContacts:
        """Contacts closer than `near` (a superset) at every configuration of a batch."""
        kin, s = self.kinematics, self.kinematics.spheres
        la, lb = s.link_pairs[self._link_pairs, 0], s.link_pairs[self._link_pairs, 1]
        gap = np.linalg.norm(batch.link_centres[:, la] - batch.link_centres[:, lb], axis=2)
        gap -= s.link_radius[la] + s.link_radius[lb]
        m, lp = np.nonzero(gap < near)
        counts = self._offsets[lp + 1] - self._offsets[lp]
        first = np.repeat(self._offsets[lp] - (np.cumsum(counts) - counts), counts)
        pair = first + np.arange(counts.sum())
        m = np.repeat(m, counts)
        i, j = self._pairs[pair, 0], self._pairs[pair, 1]
        diff = batch.centres[m, i] - batch.centres[m, j]
        dist = np.linalg.norm(diff, axis=1)
        value = dist - s.radius[i] - s.radius[j]
        close = value < near
        m, pair, i, j, value = m[close], pair[close], i[close], j[close], value[close]
        normal = diff[close] / np.maximum(dist[close], 1e-12)[:, None]
        parts = [
            (
                m,
                pair,
                value,
                normal,
                batch.centres[m, i],
                kin.support[i],
                batch.centres[m, j],
                kin.support[j],
            )
        ]
        offset = len(self._pairs)
        for joint, field, spheres, arms in self._fields:
            rot, pos = batch.joint_rot[:, joint], batch.joint_pos[:, joint]
            # links whose bounding sphere is far from the body are skipped whole
            hub = np.einsum("mba,mlb->mla", rot, batch.link_centres[:, arms] - pos[:, None])
            gap = field.query(hub, near + s.link_radius[arms].max())[0] - s.link_radius[arms]
            lm, la = np.nonzero(gap < near)
            first = np.searchsorted(s.link[spheres], arms[la])
            counts = np.bincount(s.link[spheres], minlength=len(s.links))[arms[la]]
            mm = np.repeat(lm, counts)
            kk = np.repeat(first - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())
            world = batch.centres[mm, spheres[kk]]
            local = np.einsum("kba,kb->ka", rot[mm], world - pos[mm])
            value, grad = field.query(local, near + s.radius[spheres].max())
            value = value - s.radius[spheres[kk]]
            close = value < near
            mm, kk, value, world = mm[close], kk[close], value[close], world[close]
            normal = np.einsum("kab,kb->ka", rot[mm], grad[close])
            n = len(mm)
            parts.append(
                (
                    mm,
                    offset + kk,
                    value,
                    normal,
                    world,
                    kin.support[spheres[kk]],
                    world,
                    np.broadcast_to(kin.joint_support[joint], (n, kin.robot.model.nv)),
                )
            )
            offset += len(spheres)
        cols = [np.concatenate(c) for c in zip(*parts, strict=True)]
        return SelfContacts(*cols)

    def rows(self, batch: KinematicsBatch, contacts: SelfContacts) -> np.ndarray:
        """Rows (K, dof): derivative of each contact's distance with respect to the joints."""
        c, n = contacts, contacts.normal
        rows = self.kinematics.point_rows(batch, c.config, c.point_a, c.support_a, n)
        return rows - self.kinematics.point_rows(batch, c.config, c.point_b, c.support_b, n)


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
