"""Observations: OctoMap bytes decode to the planner's grid and to coal geometry."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from blind_engine.map.occupancy import FREE, UNKNOWN
from sim_scenes.observation import Observation, build_octomap
from sim_scenes.sensing import observe
from tests.sim_scenes.world_fixtures import WALL_X, wall_scene


def test_octomap_bytes_decode_to_the_same_grid() -> None:
    obs = observe(wall_scene())
    tree = obs.tree()
    occupied = obs.to_grid().occupied_points()
    assert tree.getResolution() == pytest.approx(obs.resolution)
    assert len(occupied) > 100
    assert all(tree.isNodeOccupied(tree.search(p)) for p in occupied[::50])
    free = obs.to_grid().centres(obs.to_grid().states == FREE)
    assert len(free) > 1000
    assert not any(tree.isNodeOccupied(tree.search(p)) for p in free[::200])


def test_occupied_voxels_become_a_coal_octree() -> None:
    octree = observe(wall_scene()).to_coal()
    sphere = coal.Sphere(0.05)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    place = coal.Transform3s(np.eye(3), np.array([WALL_X - 0.3, 0.0, 1.2]))
    distance = coal.distance(sphere, place, octree, coal.Transform3s(), request, result)
    assert distance == pytest.approx(0.25, abs=0.03)


def test_empty_scan_is_all_unknown_and_bad_bytes_are_refused() -> None:
    empty = Observation(build_octomap(np.zeros((0, 3)), np.zeros(3), 0.025, 4.0), np.eye(4), 0.025)
    grid = empty.to_grid(((0.0, 0.0, 0.0), (0.5, 0.5, 0.5)))
    assert grid.shape == (20, 20, 20) and np.all(grid.states == UNKNOWN)
    with pytest.raises(ValueError, match="do not decode"):
        Observation(b"not an octomap", np.eye(4), 0.025).tree()
    with pytest.raises(ValueError, match="min < max"):
        empty.to_grid(((0.0, 0.0, 0.0), (0.0, 1.0, 1.0)))
