"""What the web page draws and picks, without a page: the robot's real collision primitives, the
segment a click ray points at, and the visible part of the voxels."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from clients.web_geometry import pick_segment, robot_primitives, surface, visible_voxels, wxyz
from clients.web_scene import boundaries, interpolate
from sim_scenes.robot import planning_spec


def test_primitives_are_the_collision_model_in_full_extents() -> None:
    robot = planning_spec()
    primitives = robot_primitives(robot)
    assert len(primitives) == len(robot.collision_model.geometryObjects)
    kinds = {p.kind for p in primitives}
    assert kinds == {"box", "cylinder", "sphere"}
    for p, obj in zip(primitives, robot.collision_model.geometryObjects, strict=True):
        if p.kind == "box":
            np.testing.assert_allclose(p.size, 2 * obj.geometry.halfSide)
        elif p.kind == "cylinder":
            assert p.size == pytest.approx((obj.geometry.radius, 2 * obj.geometry.halfLength))
        assert p.joint == obj.parentJoint


def test_quaternions_are_w_first() -> None:
    np.testing.assert_allclose(wxyz(np.eye(3)), [1, 0, 0, 0])
    quarter = pin.utils.rotate("z", np.pi / 2)
    np.testing.assert_allclose(wxyz(quarter), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])


def test_a_click_ray_picks_the_segment_it_passes_nearest() -> None:
    ee = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], dtype=float)
    steps = np.array([[0, 2], [2, 3], [3, 4]])
    down = np.array([0.0, 0.0, -1.0])
    assert pick_segment(np.array([0.5, 0.01, 5.0]), down, ee, steps, 0.01) == 0
    assert pick_segment(np.array([1.99, 0.5, 5.0]), down, ee, steps, 0.01) == 1
    assert pick_segment(np.array([2.0, 1.7, 5.0]), down, ee, steps, 0.01) == 2
    assert pick_segment(np.array([1.0, 1.0, 5.0]), down, ee, steps, 0.01) is None
    assert pick_segment(np.array([0.5, 0.0, 5.0]), -down, ee, steps, 0.01) is None  # behind


def test_only_the_visible_voxels_are_drawn() -> None:
    states = np.full((10, 10, 10), FREE, dtype=np.uint8)
    states[2:7, 2:7, 2:7] = OCCUPIED  # a 5-voxel cube: 125 voxels, 98 on its faces
    states[:, :, 8:] = UNKNOWN  # two layers of unknown space; one borders free space
    grid = OccupancyGrid(np.zeros(3), 0.1, states)
    assert len(surface(grid, OCCUPIED, (FREE, UNKNOWN))) == 125 - 27
    assert len(surface(grid, UNKNOWN, (FREE,))) == 100
    occupied, border = visible_voxels(grid, unknown=True, limit=50)
    assert len(occupied) <= 50 and len(border) == 50
    assert len(visible_voxels(grid, unknown=False, limit=1000)[1]) == 0


def test_boundaries_and_motion_between_waypoints() -> None:
    assert boundaries(np.array([[0, 3], [3, 7]])) == [(0, -1), (3, 0), (7, 1)]
    trajectory = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0]])
    np.testing.assert_allclose(interpolate(trajectory, 0.5), [0.5, 1.0])
    np.testing.assert_allclose(interpolate(trajectory, 2.0), [3.0, 2.0])
    np.testing.assert_allclose(interpolate(trajectory, 9.0), [3.0, 2.0])
