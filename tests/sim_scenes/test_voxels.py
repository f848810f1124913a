"""`geometry_grid`: solids (and hazards) voxelised, each tested only over its bounding box."""

from __future__ import annotations

import numpy as np

from blind_engine.map.occupancy import OCCUPIED
from blind_engine.robot.spheres import distance_outside
from sim_scenes.ground_truth import coal_geometry
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Hazard, Solid, pose_matrix
from sim_scenes.voxels import geometry_grid

BOUNDS = ((0.0, -0.6, 0.0), (1.2, 0.6, 1.5))


def _scene():
    tilted = Solid(
        "tilted", "box", np.array([0.3, 0.1, 0.5]), pose_matrix([0.6, 0.1, 0.7], [20.0, 35.0, 50.0])
    )
    drum = Solid("drum", "cylinder", np.array([0.12, 0.3]), pose_matrix([0.3, -0.35, 0.3]))
    glass = Solid("glass", "box", np.array([0.05, 0.4, 0.4]), pose_matrix([1.0, 0.0, 1.0]), False)
    hot = Hazard("hot", np.array([0.2, 0.2, 0.2]), pose_matrix([0.3, 0.3, 1.2]))
    q = np.zeros(8)
    return custom_scene((tilted, drum, glass), q, q, hazards=(hot,))


def test_bounding_box_voxelisation_equals_testing_every_voxel() -> None:
    scene = _scene()
    grid = geometry_grid(scene, 0.05, sensed_only=False, hazards=True, bounds=BOUNDS)
    centres = grid.centres(np.ones(grid.shape, dtype=bool))
    expected = np.zeros(len(centres), dtype=bool)
    items = [(s.shape, s) for s in scene.solids] + [("box", h) for h in scene.hazards]
    for kind, item in items:
        local = (centres - item.pose[:3, 3]) @ item.pose[:3, :3]
        expected |= distance_outside(coal_geometry(kind, item.size), local) < 0.4999 * 0.05
    assert expected.sum() > 100
    assert np.array_equal(grid.states.reshape(-1) == OCCUPIED, expected)


def test_sensed_only_leaves_out_unsensed_solids_and_hazards() -> None:
    scene = _scene()
    seen = geometry_grid(scene, 0.05, sensed_only=True, hazards=False, bounds=BOUNDS)
    full = geometry_grid(scene, 0.05, sensed_only=False, hazards=True, bounds=BOUNDS)
    for name in ("tilted", "drum"):
        assert seen.state_at(scene.solid(name).pose[:3, 3]) == OCCUPIED
    for point in ([1.0, 0.0, 1.0], [0.3, 0.3, 1.2]):
        assert seen.state_at(np.array(point)) != OCCUPIED
        assert full.state_at(np.array(point)) == OCCUPIED
