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
    #: largest displacement of one point relative to the other between the contact's
    #: configuration and its neighbours in the batch, metres (K,); zero unless swept
    motion: np.ndarray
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
        first = len(self._link_pairs)
        groups = [np.repeat(np.arange(first), np.diff(self._offsets))]
        for _, _, spheres, arms in self._fields:
            groups.append(first + np.searchsorted(arms, s.link[spheres]))
            first += len(arms)
        #: which link pair (or arm link and body field) each contact key belongs to, (n_keys,)
        self.key_group = np.concatenate(groups).astype(np.int64)

    def contacts(
        self,
        batch: KinematicsBatch,
        near: float,
        sweep: float = 0.0,
        refine: float | None = None,
    ) -> SelfContacts:
        """Contacts at every configuration of a batch whose distance less `sweep` times their
        `motion` is below `near` (a superset). Distances to the body fields below `refine` (plus
        the same sweep allowance) are exact, the rest read from the fields' tables (default: all
        exact)."""
        kin, s = self.kinematics, self.kinematics.spheres
        # the farthest any contact's two points can move relative to each other between
        # neighbouring configurations: each of them moves at most as far as the farthest sphere
        reach = 0.0
        if sweep and len(batch.centres) > 1:
            step = np.linalg.norm(np.diff(batch.centres, axis=0), axis=2)
            reach = sweep * 2.0 * float(step.max())
        # every sphere pair at once: culling by the links' bounding spheres first (0.1-0.5 m
        # across) costs more than it saves at a trajectory's waypoints
        i, j = self._pairs[:, 0], self._pairs[:, 1]
        diff = batch.centres[:, i] - batch.centres[:, j]
        dist = np.sqrt(np.einsum("mpa,mpa->mp", diff, diff))
        m, pair = np.nonzero(dist - s.radius[i] - s.radius[j] < near + reach)
        i, j, diff, dist = i[pair], j[pair], diff[m, pair], dist[m, pair]
        value = dist - s.radius[i] - s.radius[j]
        motion = np.zeros(len(m))
        if reach:
            back, ahead = _neighbours(m, len(batch.centres))
            motion = _displacement(
                diff,
                batch.centres[back, i] - batch.centres[back, j],
                batch.centres[ahead, i] - batch.centres[ahead, j],
            )
            close = value - sweep * motion < near
            m, pair, i, j, value = m[close], pair[close], i[close], j[close], value[close]
            diff, dist, motion = diff[close], dist[close], motion[close]
        normal = diff / np.maximum(dist, 1e-12)[:, None]
        parts = [
            (
                m,
                pair,
                value,
                motion,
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
            gap = field.lower_bound(hub)
            lm, la = np.nonzero(gap - s.link_radius[arms] < near + reach)
            first = np.searchsorted(s.link[spheres], arms[la])
            counts = np.bincount(s.link[spheres], minlength=len(s.links))[arms[la]]
            mm = np.repeat(lm, counts)
            kk = np.repeat(first - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())
            sphere = spheres[kk]
            here = _local(batch, joint, mm, sphere)
            motion = np.zeros(len(mm))
            if reach:
                back, ahead = _neighbours(mm, len(batch.centres))
                motion = _displacement(
                    here, _local(batch, joint, back, sphere), _local(batch, joint, ahead, sphere)
                )
            allowance = s.radius[sphere] + sweep * motion
            value, grad = field.query(
                here,
                near + allowance.max(initial=0.0),
                None if refine is None else refine + allowance,
            )
            value = value - s.radius[sphere]
            close = value - sweep * motion < near
            mm, kk, value, motion = mm[close], kk[close], value[close], motion[close]
            world = batch.centres[mm, spheres[kk]]
            normal = np.einsum("kab,kb->ka", rot[mm], grad[close])
            n = len(mm)
            parts.append(
                (
                    mm,
                    offset + kk,
                    value,
                    motion,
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


def _neighbours(m: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The configurations before and after configurations m (K,) of `count` (the ends repeat)."""
    return np.maximum(m - 1, 0), np.minimum(m + 1, count - 1)


def _displacement(here: np.ndarray, back: np.ndarray, ahead: np.ndarray) -> np.ndarray:
    """Largest displacement (K,) of positions (K, 3) from the neighbouring configurations'."""
    return np.maximum(np.linalg.norm(here - back, axis=1), np.linalg.norm(ahead - here, axis=1))


def _local(batch: KinematicsBatch, joint: int, m: np.ndarray, sphere: np.ndarray) -> np.ndarray:
    """Centres (K, 3) of spheres at configurations m (K,) in the frame of a joint."""
    rot, pos = batch.joint_rot[m, joint], batch.joint_pos[m, joint]
    return np.einsum("kba,kb->ka", rot, batch.centres[m, sphere] - pos)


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
