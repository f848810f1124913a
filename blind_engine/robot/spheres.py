"""The robot as spheres: covering its collision primitives, per link, with bounding spheres.

Every collision primitive of the `RobotSpec` (box, cylinder, capsule, sphere) is covered by
spheres that contain it, so the signed distance of a sphere (field value at its centre minus its
radius) never exceeds the distance of the primitive it covers. `RobotSpheres.link_overreach`
records, per link, how far at most its spheres reach beyond its primitives (the covering error;
on our Fetch with the default 2 cm target: 0.6-3.8 cm for the arm links, ~170 moving spheres).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from blind_engine.robot.spec import RobotSpec


@dataclass(frozen=True)
class SphereCfg:
    """How finely the robot's primitives are covered by spheres."""

    #: target covering error: how far a sphere may reach beyond its primitive, metres
    max_overreach: float = 0.02
    #: most spheres per primitive; large primitives (the base) get coarser, larger spheres
    max_spheres_per_shape: int = 8


@dataclass(frozen=True, eq=False)
class RobotSpheres:
    """Spheres fixed to the joints of a pinocchio model, grouped by link."""

    #: pinocchio joint index each sphere moves with (0: the fixed base), (S,)
    joint: np.ndarray
    #: centre in that joint's frame, metres, (S, 3)
    local: np.ndarray
    #: radius, metres, (S,)
    radius: np.ndarray
    #: link index of each sphere into `links`, (S,)
    link: np.ndarray
    #: link names
    links: tuple[str, ...]
    #: covering error per link: farthest reach of its spheres beyond its primitives, metres (L,)
    link_overreach: np.ndarray
    #: bounding sphere of each link's spheres: joint (L,), local centre (L, 3), radius (L,)
    link_joint: np.ndarray
    link_local: np.ndarray
    link_radius: np.ndarray
    #: link index pairs (LP, 2) checked for self-collision
    link_pairs: np.ndarray
    #: sphere index pairs (P, 2), grouped by link pair: pair block i is offsets[i]:offsets[i+1]
    self_pairs: np.ndarray
    pair_offsets: np.ndarray

    @property
    def count(self) -> int:
        """Number of spheres."""
        return len(self.radius)


def cover_shape(shape: coal.CollisionGeometry, cfg: SphereCfg) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 3) in the shape's frame and radii (n,) of spheres containing a primitive."""
    if isinstance(shape, coal.Sphere):
        return np.zeros((1, 3)), np.array([shape.radius])
    if isinstance(shape, coal.Capsule | coal.Cylinder):
        flat_ends = isinstance(shape, coal.Cylinder)
        return _cover_axis(float(shape.radius), float(shape.halfLength), flat_ends, cfg)
    if isinstance(shape, coal.Box):
        return _cover_box(np.asarray(shape.halfSide, dtype=float), cfg)
    raise TypeError(f"cannot cover a {type(shape).__name__} with spheres; use primitives")


def _cover_axis(
    r: float, half: float, flat_ends: bool, cfg: SphereCfg
) -> tuple[np.ndarray, np.ndarray]:
    """Spheres of radius r + overreach along the z axis of a cylinder or capsule."""
    radius = r + cfg.max_overreach
    reach = np.sqrt(radius**2 - r**2)  # half the spacing that keeps the side covered
    if flat_ends and half <= reach:  # a disc: one sphere through its rim
        return np.zeros((1, 3)), np.array([np.hypot(r, half)])
    end = half - reach if flat_ends else half
    count = int(np.ceil(end / reach)) + 1
    z = np.linspace(-end, end, count)
    return np.stack([np.zeros(count), np.zeros(count), z], axis=1), np.full(count, radius)


def _cover_box(half: np.ndarray, cfg: SphereCfg) -> tuple[np.ndarray, np.ndarray]:
    """One sphere per boundary cell of a grid over the box, each through its cell's corners.

    The grid is the one with fewest spheres whose covering error is within `max_overreach`, or,
    if every such grid has more than `max_spheres_per_shape` cells, the tightest one within it.
    """
    best, best_key = np.ones(3, dtype=int), (np.inf, np.inf)
    for n in itertools.product(range(1, 9), repeat=3):
        n = np.array(n)
        c = half / n
        over = np.linalg.norm(c) - c.min()
        count = np.prod(n) - np.prod(np.maximum(n - 2, 0))
        if count > cfg.max_spheres_per_shape:
            continue
        key = (count, over) if over <= cfg.max_overreach else (np.inf, over)
        if key < best_key:
            best, best_key = n, key
    c = half / best
    idx = np.argwhere(np.ones(best, dtype=bool))
    keep = np.any((idx == 0) | (idx == best - 1), axis=1)
    centres = -half + (2 * idx[keep] + 1) * c
    return centres, np.full(len(centres), np.linalg.norm(c))


def distance_outside(shape: coal.CollisionGeometry, p: np.ndarray) -> np.ndarray:
    """Distance (n,) from points (n, 3) to a primitive, zero inside."""
    if isinstance(shape, coal.Sphere):
        return np.maximum(np.linalg.norm(p, axis=1) - shape.radius, 0.0)
    if isinstance(shape, coal.Box):
        return np.linalg.norm(np.maximum(np.abs(p) - np.asarray(shape.halfSide), 0.0), axis=1)
    radial = np.linalg.norm(p[:, :2], axis=1)
    if isinstance(shape, coal.Capsule):
        z = np.clip(p[:, 2], -shape.halfLength, shape.halfLength)
        return np.maximum(np.hypot(radial, p[:, 2] - z) - shape.radius, 0.0)
    gap = np.stack(
        [np.maximum(radial - shape.radius, 0), np.maximum(np.abs(p[:, 2]) - shape.halfLength, 0)]
    )
    return np.linalg.norm(gap, axis=0)


def cover_robot(robot: RobotSpec, cfg: SphereCfg | None = None) -> RobotSpheres:
    """Spheres covering every collision primitive of the robot, and its self-collision pairs.

    Spheres that lie inside another sphere of the same link are dropped, so links built from
    overlapping primitives (a cylinder between two end spheres) are not covered twice.
    """
    cfg = cfg or SphereCfg()
    model, objects = robot.model, robot.collision_model.geometryObjects
    names = sorted({model.frames[g.parentFrame].name for g in objects})
    joint, local, radius, link = [], [], [], []
    link_joint, link_local, link_radius, link_over = [], [], [], []
    for index, name in enumerate(names):
        geoms = [g for g in objects if model.frames[g.parentFrame].name == name]
        parts = [cover_shape(g.geometry, cfg) for g in geoms]
        centres = np.concatenate(
            [
                c @ g.placement.rotation.T + g.placement.translation
                for g, (c, _) in zip(geoms, parts, strict=True)
            ]
        )
        radii = np.concatenate([r for _, r in parts])
        keep = _uncontained(centres, radii)
        centres, radii = centres[keep], radii[keep]
        joints = {g.parentJoint for g in geoms}
        if len(joints) != 1:
            raise ValueError(f"link {name!r} has primitives on joints {sorted(joints)}")
        joint.append(np.full(len(radii), joints.pop()))
        local.append(centres)
        radius.append(radii)
        link.append(np.full(len(radii), index))
        middle = centres.mean(axis=0)
        link_joint.append(joint[-1][0])
        link_local.append(middle)
        link_radius.append(float(np.max(np.linalg.norm(centres - middle, axis=1) + radii)))
        link_over.append(_link_overreach(geoms, centres, radii))
    link_arr = np.concatenate(link)
    index_of = {name: i for i, name in enumerate(names)}
    link_pairs, blocks = [], []
    for a, b in robot.self_collision_pairs:
        if a not in index_of or b not in index_of:
            continue
        ia, ib = np.flatnonzero(link_arr == index_of[a]), np.flatnonzero(link_arr == index_of[b])
        link_pairs.append((index_of[a], index_of[b]))
        blocks.append(np.stack(np.meshgrid(ia, ib, indexing="ij"), axis=-1).reshape(-1, 2))
    sizes = [len(b) for b in blocks]
    return RobotSpheres(
        joint=np.concatenate(joint),
        local=np.concatenate(local),
        radius=np.concatenate(radius),
        link=link_arr,
        links=tuple(names),
        link_overreach=np.array(link_over),
        link_joint=np.array(link_joint),
        link_local=np.array(link_local),
        link_radius=np.array(link_radius),
        link_pairs=np.array(link_pairs, dtype=int).reshape(-1, 2),
        self_pairs=np.concatenate(blocks) if blocks else np.zeros((0, 2), dtype=int),
        pair_offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(int),
    )


def _uncontained(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Mask of spheres not inside another (larger or earlier equal) sphere of the set."""
    order = np.argsort(-radii, kind="stable")
    keep = np.zeros(len(radii), dtype=bool)
    for i in order:
        kept = np.flatnonzero(keep)
        gap = np.linalg.norm(centres[kept] - centres[i], axis=1) + radii[i] - radii[kept]
        keep[i] = not np.any(gap <= 1e-9)
    return keep


def _link_overreach(
    geoms: list[pin.GeometryObject], centres: np.ndarray, radii: np.ndarray, samples: int = 400
) -> float:
    """Farthest distance from a sphere surface point to the link's primitives (sampled), metres."""
    d = np.random.default_rng(0).normal(size=(samples, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = (centres[:, None] + radii[:, None, None] * d).reshape(-1, 3)
    gap = np.full(len(points), np.inf)
    for g in geoms:
        inside = (points - g.placement.translation) @ g.placement.rotation
        gap = np.minimum(gap, distance_outside(g.geometry, inside))
    return float(gap.max())
