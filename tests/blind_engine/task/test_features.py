"""Edge features: the paper's set and the RBF set, on a real occupancy grid."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.map.occupancy import FREE, UNKNOWN, OccupancyGrid
from blind_engine.task.features import (
    FEATURE_SETS,
    farthest_points,
    linear_reward,
    make_features,
    segment_points,
)


def half_unknown_grid() -> OccupancyGrid:
    """1 m cube at the origin, 0.05 m voxels; x > 0.5 unknown, the rest free."""
    states = np.full((20, 20, 20), FREE, dtype=np.uint8)
    states[10:] = UNKNOWN
    return OccupancyGrid(np.zeros(3), 0.05, states)


POINTS = np.array([[0.1, 0.1, 0.1], [0.9, 0.9, 0.9], [0.2, 0.8, 0.5], [0.7, 0.3, 0.4]])


def test_segment_points_lie_on_the_segment() -> None:
    pts = segment_points(np.zeros((1, 3)), np.ones((1, 3)), n=4)
    np.testing.assert_allclose(pts[0, :, 0], [0.125, 0.375, 0.625, 0.875])


def test_paper_features_scale_position_and_measure_unknown_for_box_only() -> None:
    grid = half_unknown_grid()
    box = make_features("paper", grid, POINTS)
    stove = make_features("paper", grid, POINTS, unknown_space=False)
    assert box.names == ("x", "y", "z", "unknown") and stove.names == ("x", "y", "z")
    a = np.array([[0.1, 0.1, 0.1], [0.6, 0.5, 0.5], [0.2, 0.5, 0.5]])
    b = np.array([[0.1, 0.1, 0.1], [0.9, 0.5, 0.5], [0.8, 0.5, 0.5]])
    phi = box(a, b)
    np.testing.assert_allclose(phi[0, :3], 0.0, atol=1e-12)
    np.testing.assert_allclose(phi[:, 3], [0.0, 1.0, 0.6])
    assert stove(a, b).shape == (3, 3)


def test_rbf_features_are_local_and_see_unknown_nearby() -> None:
    grid = half_unknown_grid()
    rbf = make_features("rbf", grid, POINTS, n_centres=4)
    assert rbf.names[:3] == ("x", "y", "z") and rbf.names[-2:] == ("unknown", "unknown_near")
    assert len(rbf.names) == 9
    here = np.array([[0.1, 0.1, 0.1]])
    phi = rbf(here, here)
    np.testing.assert_allclose(phi[0, :3], make_features("paper", grid, POINTS)(here, here)[0, :3])
    own = int(np.flatnonzero(np.all(rbf.centres == here, axis=1))[0])
    assert phi[0, 3:7].argmax() == own and phi[0, 3 + own] == pytest.approx(1.0)
    near_edge = np.array([[0.4, 0.5, 0.5]])
    assert rbf(near_edge, near_edge)[0, -2] == 0.0 and rbf(near_edge, near_edge)[0, -1] > 0.0


def test_farthest_points_spread_and_reward_is_linear() -> None:
    line = np.column_stack([np.arange(11.0), np.zeros(11), np.zeros(11)])
    assert set(farthest_points(line, 3)[:, 0]) == {0.0, 5.0, 10.0}
    phi = np.array([[1.0, 2.0], [0.5, -1.0]])
    np.testing.assert_allclose(linear_reward(np.array([0.5, -1.0]), phi), [-1.5, 1.25])
    with pytest.raises(ValueError, match="shape"):
        linear_reward(np.zeros(3), phi)


def test_unknown_set_name_is_rejected() -> None:
    assert set(FEATURE_SETS) == {"paper", "rbf"}
    with pytest.raises(ValueError, match="unknown feature set 'nope'"):
        make_features("nope", half_unknown_grid(), POINTS)
