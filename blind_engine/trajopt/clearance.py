"""The sampled initialisation's validity check: whether configurations keep their distances to
the map and between links, decided by the compiled kernel (`_clearance.cpp`) as the fields
decide, from the nearest voxel centre's value unless it lies within half a voxel diagonal of the
threshold, then exactly."""

from __future__ import annotations

import numpy as np

from blind_engine.map.distance_field import DistanceField
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.trajopt._clearance import Clearance


class ClearanceCheck:
    """Clearances of one robot on one map, each relaxed to a problem's endpoints' own distances
    where those are closer (`relax`, which `TrajectoryConstraints.prepare` calls)."""

    def __init__(self, geometry: RobotGeometry, moving: np.ndarray, field: DistanceField) -> None:
        s = geometry.kinematics.spheres
        pairs, body, body_joint, body_field, fields = geometry.self_collision.arrays()
        self._kernel = Clearance(
            *geometry.kinematics.chain,
            s.joint,
            s.local,
            s.radius,
            moving,
            pairs,
            body,
            body_joint,
            body_field,
            fields,
            field.arrays(),
        )
        self._end_map: np.ndarray | None = None
        self._end_self: np.ndarray | None = None
        #: the relaxed clearances per (clearance, self_clearance) asked for since `relax`
        self._relaxed: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    def relax(self, end_map: np.ndarray, end_self: np.ndarray) -> None:
        """The start's and goal's own distances: (2, moving spheres) to the map and (2, self
        contact keys) between links."""
        self._end_map, self._end_self = end_map.min(axis=0), end_self.min(axis=0)
        self._relaxed = {}

    def keeps(self, qs: np.ndarray, clearance: float, self_clearance: float) -> np.ndarray:
        """Whether each configuration (M, dof) keeps `clearance` from the map and
        `self_clearance` between links."""
        return self._kernel.keeps(np.atleast_2d(qs), *self._needs(clearance, self_clearance))

    def keeps_edge(
        self, a: np.ndarray, b: np.ndarray, n: int, clearance: float, self_clearance: float
    ) -> bool:
        """Whether the n configurations a + (k / n) (b - a), k = 1..n, all keep clear as `keeps`
        decides, checked until the first that does not."""
        return self._kernel.keeps_edge(a, b, n, *self._needs(clearance, self_clearance))

    def _needs(self, clearance: float, self_clearance: float) -> tuple[np.ndarray, np.ndarray]:
        """Clearance per moving sphere and per self contact, relaxed to the endpoints' own."""
        if self._end_map is None or self._end_self is None:
            raise RuntimeError("the clearance check needs a problem's endpoints first (relax)")
        key = (clearance, self_clearance)
        if key not in self._relaxed:
            self._relaxed[key] = (
                np.minimum(clearance, self._end_map),
                np.minimum(self_clearance, self._end_self),
            )
        return self._relaxed[key]
