"""Small task models for the tests of the task model, BIRL, guidance and the episode loop: G_exp
of a toy arm planned by straight lines through random via points, and the exact DP's best path
(the reference the Bellman-Ford guidance search is checked against)."""

from __future__ import annotations

import numpy as np

from blind_engine.learning.likelihood import QSolver
from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.task.cells import BodyCells, CellCfg, fit_cells
from blind_engine.task.experience import (
    Attempt,
    ExperienceCfg,
    ExperienceGraph,
    build_experience_graph,
    task_model,
)
from blind_engine.task.features import make_features
from blind_engine.task.model import TaskModel

START, GOAL = np.full(8, -0.5), np.full(8, 0.5)


def via_point_planner(j: int, rng: np.random.Generator) -> Attempt:
    """A real, simple planner: straight lines in joint space through a random via point, from a
    start and to a goal perturbed for j >= 1 (on a map without obstacles: always met)."""
    start = START + (rng.normal(0.0, 0.05, 8) if j else 0.0)
    goal = GOAL + (rng.normal(0.0, 0.05, 8) if j else 0.0)
    via = 0.5 * (start + goal) + rng.normal(0.0, 0.3, size=start.shape)
    s = np.linspace(0.0, 1.0, 21)[:, None]
    first, second = start + 2 * s[:11] * (via - start), via + (2 * s[11:] - 1) * (goal - via)
    return Attempt(np.vstack([first, second]))


def toy_ee(qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End effector of a toy arm: position from the first three joints, identity rotation."""
    qs = np.atleast_2d(qs)
    return 0.5 * qs[:, :3] + np.array([0.8, 0.0, 0.8]), np.repeat(np.eye(3)[None], len(qs), 0)


def make_graph(
    seed: int = 0, cfg: ExperienceCfg | None = None, n_trajectories: int = 5
) -> ExperienceGraph:
    cfg = cfg or ExperienceCfg(waypoints=6)
    rng = np.random.default_rng(seed)
    return build_experience_graph(via_point_planner, toy_ee, n_trajectories, cfg, rng, 0.0)


def free_grid() -> OccupancyGrid:
    return OccupancyGrid(np.zeros(3), 0.1, np.zeros((20, 20, 20), dtype=np.uint8))


def toy_body(qs: np.ndarray) -> np.ndarray:
    """Body points (n, 2, 3) of the toy arm: its end effector and a point halfway to the base."""
    ee = toy_ee(qs)[0]
    return np.stack([ee, 0.5 * (ee + np.array([0.8, 0.0, 0.8]))], axis=1)


def toy_cells(graph: ExperienceGraph) -> BodyCells:
    """Workspace cells over the toy graph's body points."""
    return fit_cells(graph.configs, toy_body, CellCfg(spacing=0.1, margin=0.2))


def make_model(
    graph: ExperienceGraph,
    start: np.ndarray,
    goal: np.ndarray,
    cells: BodyCells | None = None,
    switch_cost: float = 0.0,
) -> TaskModel:
    pose = np.eye(4)
    start_pose, goal_pose = pose.copy(), pose.copy()
    start_pose[:3, 3], goal_pose[:3, 3] = toy_ee(start)[0][0], toy_ee(goal)[0][0]
    return task_model(
        graph,
        start,
        goal,
        start_pose,
        goal_pose,
        lambda p: make_features("rbf", free_grid(), p),
        length_weight=0.05,
        switch_cost=switch_cost,
        edge_cells=None if cells is None else cells.motions,
    )


def dp_path(model: TaskModel, reward: np.ndarray) -> tuple[int, ...]:
    """Highest-reward node path start -> goal by following argmax Q* of the exact DP."""
    Q, _ = QSolver(model).solve(np.asarray(reward, dtype=float))
    path = [model.start]
    while path[-1] != model.goal:
        out = np.flatnonzero(model.src == path[-1])
        path.append(int(model.dst[out[np.argmax(Q[out])]]))
    return tuple(path)
