"""The signed-distance field of the observed map against exact distances to its voxel boxes."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from blind_engine.map.distance_field import FAR, HALF_DIAGONAL, DistanceField
from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

RES = 0.025


def speckled_grid(rng: np.random.Generator) -> OccupancyGrid:
    """A thin wall, a slab and scattered single voxels in unknown space."""
    states = np.full((40, 40, 40), UNKNOWN, dtype=np.uint8)
    states[10:12, 5:35, 5:35] = OCCUPIED
    states[22:30, 15:25, 8:11] = OCCUPIED
    idx = rng.integers(0, 40, (40, 3))
    states[idx[:, 0], idx[:, 1], idx[:, 2]] = OCCUPIED
    return OccupancyGrid(np.array([0.1, -0.5, 0.2]), RES, states)


def exact_distance(grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """Brute force: distance from each point to the union of the occupied voxel boxes."""
    centres = grid.occupied_points()
    gap = np.maximum(np.abs(points[:, None] - centres[None]) - grid.resolution / 2, 0.0)
    return np.sqrt((gap**2).sum(axis=2)).min(axis=1)


def test_matches_exact_distance_to_voxel_boxes_near_obstacles() -> None:
    rng = np.random.default_rng(0)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    points = grid.origin + rng.uniform(0, 40 * RES, (4000, 3))
    value = field.distance(points)
    truth = exact_distance(grid, points)
    near = (truth > 0) & (truth < 0.06)
    assert near.sum() > 500
    assert np.abs(value[near] - truth[near]).max() < 1e-9
    # farther out the candidate boxes may miss the nearest one: never an underestimate, rarely off
    mid = (truth > 0) & (truth < 0.15)
    error = value[mid] - truth[mid]
    assert error.min() > -1e-9
    assert np.mean(error > 1e-9) < 0.01
    assert error.max() < 0.2 * RES


def test_agrees_with_coal_octree_distances() -> None:
    rng = np.random.default_rng(1)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    tree = coal.CollisionObject(coal.makeOctree(grid.occupied_points(), RES), coal.Transform3s())
    points = grid.origin + rng.uniform(0, 40 * RES, (200, 3))
    probe = coal.Sphere(1e-4)
    truth = []
    for p in points:
        obj = coal.CollisionObject(probe, coal.Transform3s(np.eye(3), p))
        truth.append(coal.distance(obj, tree, coal.DistanceRequest(), coal.DistanceResult()))
    truth = np.array(truth) + 1e-4
    outside = truth > 1e-3
    assert np.abs(field.distance(points[outside]) - truth[outside]).max() < 1e-6


def test_negative_inside_and_gradient_points_out() -> None:
    rng = np.random.default_rng(2)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    inside = np.array([[0.1 + 10.5 * RES, -0.5 + 20 * RES, 0.2 + 20 * RES]])
    value, grad = field.query(inside)
    assert value[0] == pytest.approx(-0.5 * RES)
    assert grad[0] == pytest.approx([-1.0, 0.0, 0.0])


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    points = grid.origin + rng.uniform(0, 40 * RES, (300, 3))
    value, grad = field.query(points)
    points, grad = points[np.abs(value) > 0.005], grad[np.abs(value) > 0.005]
    eps = 1e-6
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = eps
        fd = (field.distance(points + step) - field.distance(points - step)) / (2 * eps)
        # the field is exact, so it is smooth away from ties between nearest boxes
        assert np.median(np.abs(fd - grad[:, axis])) < 1e-6


def test_unknown_space_is_free_and_far_points_are_lower_bounds() -> None:
    states = np.full((20, 20, 20), UNKNOWN, dtype=np.uint8)
    states[:, :, :2] = FREE
    empty = DistanceField(OccupancyGrid(np.zeros(3), RES, states))
    assert np.all(empty.distance(np.random.default_rng(4).uniform(-1, 1, (50, 3))) >= FAR)
    rng = np.random.default_rng(5)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    points = grid.origin + rng.uniform(-0.5, 1.5, (2000, 3))
    bound, _ = field.query(points, near=0.05)
    exact = exact_distance(grid, points)
    assert np.all(bound <= exact + 1e-9)
    close = (exact > 0) & (exact < 0.05)
    assert np.abs(bound[close] - exact[close]).max() < 1e-9


def test_table_is_within_its_stated_error_of_the_exact_field() -> None:
    """The float32 table's first-order reading is within twice half a voxel diagonal of the exact
    value (the field is 1-Lipschitz), typically far closer (exact along voxel faces), and its
    gradient is a unit vector, mostly the exact one (the speckles make many corners)."""
    rng = np.random.default_rng(6)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    points = grid.origin + rng.uniform(0, 40 * RES, (4000, 3))
    exact, exact_grad = field.query(points)
    value, grad = field.table_query(points)
    near = (exact > -RES) & (exact < 0.1)
    assert near.sum() > 1000
    error = np.abs(value[near] - exact[near])
    assert error.max() <= 2 * HALF_DIAGONAL * RES + 1e-6
    assert np.median(error) < 0.01 * RES and np.percentile(error, 90) < 0.1 * RES
    np.testing.assert_allclose(np.linalg.norm(grad[near], axis=1), 1.0, atol=1e-6)
    agree = np.einsum("ka,ka->k", grad[near], exact_grad[near]) > 0.99
    assert np.mean(agree) > 0.7


def test_refinement_is_exact_below_its_threshold_and_tabled_above() -> None:
    rng = np.random.default_rng(7)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    points = grid.origin + rng.uniform(0, 40 * RES, (4000, 3))
    exact, exact_grad = field.query(points)
    table, _ = field.table_query(points)
    refine = rng.uniform(0.0, 0.06, len(points))
    value, grad = field.query(points, refine=refine)
    below = exact < refine
    assert below.sum() > 200 and (~below).sum() > 2000
    np.testing.assert_array_equal(value[below], exact[below])
    np.testing.assert_array_equal(grad[below], exact_grad[below])
    # the rest is read from the table unless the table's lower bound cannot rule it out
    tabled = value == table
    assert np.all(tabled | (value == exact))
    assert np.mean(tabled[~below]) > 0.5


def test_sphere_query_answers_as_lower_bounds_then_queries() -> None:
    """Spheres grouped under bounding spheres: the group's lower bound where it is far enough,
    else the point query at near raised by the largest such radius, bit for bit."""
    rng = np.random.default_rng(8)
    grid = speckled_grid(rng)
    field = DistanceField(grid)
    m, h, k = 200, 40, 60  # enough hubs outside for the last bit of their bound to show
    # some hubs beyond the padded grid (its lower bound there is the distance outside)
    hubs = grid.origin + rng.uniform(-0.6, 1.6, (m, h, 3))
    hub_radius = rng.uniform(0.05, 0.15, h)
    group = rng.integers(0, h, k)
    centres = hubs[:, group] + rng.uniform(-0.05, 0.05, (m, k, 3))
    radius = rng.uniform(0.01, 0.05, k)
    refine = rng.uniform(-0.02, 0.08, (m, k))
    near = 0.1
    for fine in (None, refine):
        value = (field.lower_bound(hubs) - hub_radius)[:, group]
        grad = np.zeros((m, k, 3))
        i, j = np.nonzero(value < near)
        assert 0 < len(i) < m * k
        assert np.any(value > 0.3)
        raised = near + radius[j].max()
        v, g = field.query(centres[i, j], raised, None if fine is None else fine[i, j] + radius[j])
        value[i, j], grad[i, j] = v - radius[j], g
        got = field.sphere_query(hubs, hub_radius, group, centres, radius, near, fine)
        np.testing.assert_array_equal(got[0], value)
        np.testing.assert_array_equal(got[1], grad)
    with pytest.raises(ValueError, match="misshapen"):
        field.sphere_query(hubs, hub_radius, group, centres[:, :-1], radius, near)
    with pytest.raises(ValueError, match="out of range"):
        field.sphere_query(hubs, hub_radius, group + h, centres, radius, near)
