"""The exact collision checker on the full world: every solid (sensed or not), hazards, self.

Used by the oracle critic, the evaluation and the tests; the planner never imports it. Robot
links are the primitives of `planning_spec(head).collision_model`; solids and hazards become
coal boxes and cylinders in the same pinocchio `GeometryModel`, so one `pin.computeCollisions`
call (through coal's AABB-tree broad phase) answers a configuration. Links fixed to the base
(the base itself) never move with the planning group and are left out of world contacts.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal, Protocol

import coal
import numpy as np
import pinocchio as pin

from sim_scenes.robot import planning_spec
from sim_scenes.scene_spec import Hazard, Solid

#: default bound on the displacement of any robot point between two checked configurations of a
#: motion, metres: half of the 1 cm obstacle the check must never skip
MAX_STEP = 0.005

ContactKind = Literal["solid", "hazard", "self"]


class WorldLike(Protocol):
    """What the checker needs of a world: its solids, hazards and head angles (e.g. a Scene)."""

    solids: tuple[Solid, ...]
    hazards: tuple[Hazard, ...]
    head: tuple[float, float]


@dataclass(frozen=True)
class Contact:
    """A robot link touching a solid, entering a hazard region, or touching another link."""

    #: robot link name
    link: str
    #: solid, hazard or link name
    other: str
    kind: ContactKind

    def __str__(self) -> str:
        return f"{self.link} x {self.other} ({self.kind})"


@dataclass(frozen=True)
class _World:
    solids: tuple[Solid, ...]
    hazards: tuple[Hazard, ...]
    head: tuple[float, float]


def coal_geometry(shape: str, size: np.ndarray) -> coal.CollisionGeometry:
    """A coal primitive for a box (full extents) or a z-axis cylinder (radius, height)."""
    if shape == "box":
        return coal.Box(*(float(s) for s in size))
    if shape == "cylinder":
        return coal.Cylinder(float(size[0]), float(size[1]))
    raise ValueError(f"no coal geometry for shape {shape!r}")


class GroundTruth:
    """Exact checks of configurations and straight joint-space motions against the full world."""

    def __init__(self, scene: WorldLike) -> None:
        """Build the checker for a scene's solids, hazards and head angles."""
        self.robot = planning_spec(head=scene.head)
        model = self.robot.model
        self._model = model
        self._data = model.createData()
        geoms = self.robot.collision_model.copy()
        n_robot = geoms.ngeoms
        links = [model.frames[g.parentFrame].name for g in geoms.geometryObjects]
        moving = [i for i, g in enumerate(geoms.geometryObjects) if g.parentJoint != 0]
        fixed = [i for i in range(n_robot) if i not in moving]
        base_pairs: list[tuple[int, int, Contact]] = []
        self._lever = self._lever_arms(geoms)
        pairs: list[tuple[int, int, Contact]] = []
        worlds = [(s.name, s.shape, s.size, s.pose, "solid") for s in scene.solids]
        worlds += [(h.name, "box", h.size, h.pose, "hazard") for h in scene.hazards]
        for name, shape, size, pose, kind in worlds:
            index = geoms.addGeometryObject(
                pin.GeometryObject(
                    f"{kind}:{name}", 0, 0, pin.SE3(np.asarray(pose)), coal_geometry(shape, size)
                )
            )
            pairs += [(i, index, Contact(links[i], name, kind)) for i in moving]
            base_pairs += [(i, index, Contact(links[i], name, kind)) for i in fixed]
        allowed = {frozenset(p) for p in self.robot.self_collision_pairs}
        for a in range(n_robot):
            for b in range(a + 1, n_robot):
                if links[a] != links[b] and frozenset((links[a], links[b])) in allowed:
                    pairs.append((a, b, Contact(links[a], links[b], "self")))
        for a, b, _ in pairs:
            geoms.addCollisionPair(pin.CollisionPair(a, b))
        self._base_pairs = base_pairs
        self._geoms = geoms
        # a second data set for the AABB-tree broad phase, which answers "any contact?" ~4x faster
        self._broad = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            model, geoms, pin.GeometryData(geoms)
        )
        self._contacts = [contact for _, _, contact in pairs]

    @classmethod
    def of_world(
        cls, solids: tuple[Solid, ...], hazards: tuple[Hazard, ...], head: tuple[float, float]
    ) -> GroundTruth:
        """A checker for a world given by parts (before its task configurations exist)."""
        return cls(_World(tuple(solids), tuple(hazards), head))

    def _lever_arms(self, geoms: pin.GeometryModel) -> np.ndarray:
        """Per group joint, a bound on how far any robot point moves per unit of that joint.

        Prismatic joints move points 1 m per m. A revolute joint moves a point by at most its
        distance to the joint origin per radian, bounded by the sum of the joint offsets down
        the chain plus the geometry's offset and bounding radius.
        """
        model = self._model
        lever = np.zeros(model.nv)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            prismatic = joint.shortname().startswith("JointModelP")
            below = set(model.subtrees[j])
            if prismatic:
                if any(
                    model.joints[k].shortname().startswith("JointModelR")
                    for k in model.supports[j][1:-1]
                ):
                    raise ValueError(f"prismatic joint {model.names[j]} below a revolute joint")
                lever[joint.idx_v] = 1.0
                continue
            reach = 0.0
            for g in geoms.geometryObjects:
                if g.parentJoint not in below:
                    continue
                chain = 0.0
                k = g.parentJoint
                while k != j:
                    chain += np.linalg.norm(model.jointPlacements[k].translation)
                    k = model.parents[k]
                g.geometry.computeLocalAABB()
                extent = np.linalg.norm(g.geometry.aabb_center) + g.geometry.aabb_radius
                reach = max(reach, chain + np.linalg.norm(g.placement.translation) + extent)
            lever[joint.idx_v] = reach
        return lever

    def check(self, q: np.ndarray) -> list[Contact]:
        """Every contact of configuration q (8,): solids, hazard regions and self-collisions.

        Each pair is tested on a fresh GeometryData (~1.4 ms): the per-pair collision functors
        of a reused one keep state between calls, under which a contact that the broad phase
        found could go unreported (9 of 8937 colliding configurations of random walks in Box v0
        and Stove v20; `tests/sim_scenes/test_ground_truth.py`)."""
        q_pin = self.robot.to_pin(q)
        if not pin.computeCollisions(self._model, self._data, self._broad, q_pin, True):
            return []
        fresh = pin.GeometryData(self._geoms)
        pin.computeCollisions(self._model, self._data, self._geoms, fresh, q_pin, False)
        results = fresh.collisionResults
        return [c for c, r in zip(self._contacts, results, strict=True) if r.isCollision()]

    def is_free(self, q: np.ndarray) -> bool:
        """Whether configuration q touches nothing (no solid, hazard or self contact)."""
        return not pin.computeCollisions(
            self._model, self._data, self._broad, self.robot.to_pin(q), True
        )

    def base_contacts(self) -> list[Contact]:
        """Contacts of the fixed base links with the world (left out of `check`: no motion of the
        group can change them). A well-made scene has none."""
        data = self._model.createData()
        gdata = pin.GeometryData(self._geoms)
        pin.updateGeometryPlacements(
            self._model, data, self._geoms, gdata, pin.neutral(self._model)
        )
        out = []
        for a, b, contact in self._base_pairs:
            request, result = coal.CollisionRequest(), coal.CollisionResult()
            shapes = self._geoms.geometryObjects
            coal.collide(
                shapes[a].geometry, gdata.oMg[a], shapes[b].geometry, gdata.oMg[b], request, result
            )
            if result.isCollision():
                out.append(contact)
        return out

    def motion_steps(self, q_a: np.ndarray, q_b: np.ndarray, max_step: float = MAX_STEP) -> int:
        """Number of intervals so no robot point moves more than `max_step` metres per interval."""
        if not max_step > 0:
            raise ValueError(f"max_step must be positive, got {max_step!r}")
        sweep = float(self._lever @ np.abs(np.asarray(q_b, float) - np.asarray(q_a, float)))
        return max(1, math.ceil(sweep / max_step))

    def check_motion(
        self, q_a: np.ndarray, q_b: np.ndarray, max_step: float | None = None
    ) -> list[Contact]:
        """Contacts at the first colliding configuration on the straight segment q_a -> q_b.

        Configurations are spaced so that no robot point moves more than `max_step` (default
        `MAX_STEP`, 5 mm) between two of them (lever-arm bound), hence a 1 cm obstacle any link
        passes through is touched at some checked configuration. Empty when the motion is free.
        """
        q_a, q_b = np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)
        n = self.motion_steps(q_a, q_b, MAX_STEP if max_step is None else max_step)
        for s in np.linspace(0.0, 1.0, n + 1):
            q = q_a + s * (q_b - q_a)
            if not self.is_free(q):
                return self.check(q)
        return []

    def check_trajectory(self, trajectory: np.ndarray) -> list[list[Contact]]:
        """Per segment of a (T+1, 8) trajectory, the contacts of `check_motion` (empty: safe)."""
        traj = np.asarray(trajectory, dtype=float)
        if traj.ndim != 2 or traj.shape[0] < 2 or traj.shape[1] != self.robot.dof:
            raise ValueError(f"trajectory must be (T+1, {self.robot.dof}), got {traj.shape}")
        return [self.check_motion(a, b) for a, b in itertools.pairwise(traj)]
