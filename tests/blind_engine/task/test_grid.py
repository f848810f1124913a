"""The grid task model: a goal-descending DAG of free workspace cells around an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.learning.likelihood import QSolver
from blind_engine.loop.guidance import bellman_ford_path
from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import FREE, OCCUPIED, OccupancyGrid
from blind_engine.task.features import make_features
from blind_engine.task.grid import GridCfg, grid_task_model


def wall_world() -> OccupancyGrid:
    """2 m cube of 0.05 m voxels, free but for a wall at x = 1.0 m, y < 1.0 m."""
    states = np.full((40, 40, 40), FREE, dtype=np.uint8)
    states[19:21, :20, :] = OCCUPIED
    return OccupancyGrid(np.zeros(3), 0.05, states)


def pose(p: list[float]) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = p
    return out


def build(cfg: GridCfg | None = None):
    grid = wall_world()
    field = DistanceField(grid)
    return grid_task_model(
        field,
        np.zeros(8),
        np.ones(8),
        pose([0.6, 0.6, 1.0]),
        pose([1.4, 0.6, 1.0]),
        lambda p: make_features("rbf", grid, p, 8),
        0.05,
        cfg or GridCfg(resolution=0.1, margin=0.7),
    ), field


def test_grid_model_is_a_goal_descending_dag_around_the_wall() -> None:
    model, field = build()
    assert model.rotations is None and model.times is None
    assert np.all(field.distance(model.positions[:-2]) >= 0.05)
    cells = model.src != model.start
    into_goal = model.dst == model.goal
    step = np.linalg.norm(model.positions[model.dst] - model.positions[model.src], axis=1)
    assert np.all(step[cells & ~into_goal] <= np.sqrt(3) * 0.1 + 1e-9)
    assert np.all(model.height[model.src] > model.height[model.dst])
    np.testing.assert_allclose(model.configs[model.goal], np.ones(8))
    reward = model.reward(np.zeros(model.features.shape[1]))
    path = bellman_ford_path(model, reward)
    route = model.positions[list(path)]
    assert route[:, 1].max() > 1.0  # the shortest way goes round the wall's end
    _, V = QSolver(model).solve(reward)
    assert reward[model.edge_ids(path)].sum() == pytest.approx(V[model.start])


def test_start_inside_an_obstacle_is_rejected() -> None:
    grid = wall_world()
    with pytest.raises(ValueError, match="no free cell"):
        grid_task_model(
            DistanceField(grid),
            np.zeros(8),
            np.ones(8),
            pose([1.0, 0.5, 1.0]),
            pose([1.4, 0.6, 1.0]),
            lambda p: make_features("rbf", grid, p, 8),
            0.05,
            GridCfg(resolution=0.05, margin=0.3, clearance=0.1),
        )


def test_margin_widens_until_the_start_reaches_the_goal() -> None:
    model, _ = build(GridCfg(resolution=0.1, margin=0.3, max_margin=1.0))
    # within 0.3 m the wall (y < 1.0) cuts the box; the widened grid goes round its end
    assert model.positions[:, 1].max() > 1.0
    path = bellman_ford_path(model, model.reward(np.zeros(model.features.shape[1])))
    assert model.positions[list(path), 1].max() > 1.0
    with pytest.raises(ValueError, match=r"within a margin of 0\.3 m"):
        build(GridCfg(resolution=0.1, margin=0.3, max_margin=0.3))


def test_grid_cfg_rejects_a_margin_above_its_maximum() -> None:
    with pytest.raises(ValueError, match="max_margin"):
        GridCfg(margin=0.5, max_margin=0.4)
