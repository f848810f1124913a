"""The head depth camera and its OctoMap observations: occupied, free and unknown space."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from blind_engine.map.occupancy import FREE, OCCUPIED, UNKNOWN
from sim_scenes.scene import make_scene
from sim_scenes.sensing import CameraCfg, ObserveCfg, camera_pose, observe
from tests.sim_scenes.world_fixtures import WALL_X, inside, wall_scene


@pytest.fixture(scope="module")
def wall_grid():
    """The observed grid of the sensed wall and the camera position."""
    scene = wall_scene()
    return observe(scene).to_grid(), camera_pose(scene, scene.start_q)[:3, 3]


def test_camera_sits_on_the_head_and_looks_forward() -> None:
    scene = wall_scene()
    pose = camera_pose(scene, scene.start_q)
    assert 0.9 < pose[2, 3] < 1.6 and abs(pose[1, 3]) < 0.05 and 0.0 < pose[0, 3] < 0.4
    assert np.allclose(pose[:3, 0], [1.0, 0.0, 0.0], atol=1e-6)  # head (0, 0): straight ahead
    tilted = camera_pose(dataclasses.replace(scene, head=(0.0, 0.5)), scene.start_q)
    assert tilted[2, 0] < -0.4  # positive tilt looks down


def test_voxel_on_sensed_face_is_occupied_behind_unknown_between_free(wall_grid) -> None:
    grid, origin = wall_grid
    ahead = np.array([1.0, 0.0, 0.0])
    face = np.array([WALL_X + 0.5 * grid.resolution, origin[1], origin[2]])
    assert grid.state_at(face) == OCCUPIED
    assert grid.state_at(face + 0.2 * ahead) == UNKNOWN
    assert grid.state_at((origin + face) / 2) == FREE
    assert grid.state_at(face - 0.1 * ahead) == FREE


def test_unsensed_wall_leaves_no_occupied_voxels() -> None:
    grid = observe(wall_scene(sensed=False)).to_grid()
    assert not np.any(grid.states == OCCUPIED)
    assert not np.any(grid.states == FREE)  # no return, no beam: nothing is known


def test_same_seed_gives_byte_identical_observations() -> None:
    scene = wall_scene()
    cfg = ObserveCfg(camera=CameraCfg(range_noise=0.01))
    first = observe(scene, cfg, rng=np.random.default_rng(7))
    again = observe(scene, cfg, rng=np.random.default_rng(7))
    other = observe(scene, cfg, rng=np.random.default_rng(8))
    assert first.octomap == again.octomap
    assert first.octomap != other.octomap
    assert observe(scene).octomap == observe(scene).octomap


def test_noise_without_rng_is_refused() -> None:
    with pytest.raises(ValueError, match="range_noise"):
        observe(wall_scene(), ObserveCfg(camera=CameraCfg(range_noise=0.01)))


def test_nominal_box_map_misses_the_unsensed_faces() -> None:
    scene = make_scene("box", 0)
    grid = observe(scene).to_grid()
    seen = dataclasses.replace(
        scene, solids=tuple(dataclasses.replace(s, sensed=True) for s in scene.solids)
    )
    grid_all = observe(seen).to_grid()
    sensed = [s for s in scene.solids if s.sensed]
    unsensed = [s for s in scene.solids if not s.sensed]
    assert unsensed, "the Box must have glass faces"

    def only_in_unsensed(points: np.ndarray) -> int:
        near_sensed = np.any([inside(points, s, 0.03) for s in sensed], axis=0)
        in_unsensed = np.any([inside(points, s, 0.02) for s in unsensed], axis=0)
        return int(np.sum(in_unsensed & ~near_sensed))

    assert only_in_unsensed(grid.occupied_points()) == 0
    assert only_in_unsensed(grid_all.occupied_points()) > 200


def test_stove_hot_region_is_seen_through_never_occupied() -> None:
    for variation in (0, 1, 2):
        scene = make_scene("stove", variation)
        grid = observe(scene).to_grid()
        for hazard in scene.hazards:
            sensed = [s for s in scene.solids if s.sensed]
            occupied = grid.occupied_points()
            in_hazard = inside(occupied, hazard)
            near_solid = np.any([inside(occupied, s, 0.03) for s in sensed], axis=0)
            assert not np.any(in_hazard & ~near_solid), (variation, hazard.name)
            assert np.any(inside(grid.centres(grid.states == FREE), hazard)), "not in view"


def test_stove_is_given_its_geometry_inside_the_dishwasher_too() -> None:
    scene = make_scene("stove", 1)
    obs = observe(scene)
    grid = obs.to_grid()
    assert obs.metadata["sensor"] == "geometry"
    assert not np.any(grid.states == UNKNOWN)
    # the rack, which no head camera sees inside the dishwasher, is mapped; the heat is not
    assert grid.state_at(scene.solid("dishwasher_rack").pose[:3, 3]) == OCCUPIED
    for hazard in scene.hazards:
        assert grid.state_at(hazard.pose[:3, 3]) == FREE
    assert observe(scene).octomap == obs.octomap


def test_a_given_geometry_takes_no_sensor() -> None:
    scene = make_scene("stove", 0)
    with pytest.raises(ValueError, match="takes no sensor"):
        observe(scene, sensor=object())
