"""CreateTaskModel (Algorithm 1, line 3) for a method: on the experience graph or the workspace
grid, built once per world, graph and settings and reused by every episode on them."""

from __future__ import annotations

import numpy as np

from blind_engine.loop.config import BlindCfg
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.cells import BodyCells, fit_cells
from blind_engine.task.experience import ExperienceGraph, task_model
from blind_engine.task.features import FeatureMap, make_features
from blind_engine.task.grid import GridCfg, grid_task_model
from blind_engine.task.model import TaskModel


def method_task_model(
    world: World, problem: Problem, graph: ExperienceGraph | None, cfg: BlindCfg, grid: GridCfg
) -> TaskModel:
    """The task model G on `graph` (None: on the workspace grid), from the world's cache.

    The key holds everything the model depends on: the graph object (kept by the cache, so its
    identity cannot be reused), the problem's start and goal, the feature and cost settings.
    """
    key = (
        "grid" if graph is None else id(graph),
        problem.start.tobytes(),
        problem.goal.tobytes(),
        cfg.features,
        cfg.n_centres,
        cfg.length_weight,
        cfg.switch_cost,
        problem.task.unknown_space_feature,
        grid if graph is None else None,
        cfg.cells if graph is not None and cfg.likelihood == "segment" else None,
    )

    def features(points: np.ndarray) -> FeatureMap:
        unknown = problem.task.unknown_space_feature
        return make_features(cfg.features, problem.grid, points, cfg.n_centres, unknown)

    def build() -> TaskModel:
        if graph is None:
            return grid_task_model(
                world.field,
                problem.start,
                problem.goal,
                problem.start_pose,
                problem.goal_pose,
                features,
                cfg.length_weight,
                grid,
            )
        cells = graph_cells(world, graph, cfg) if cfg.likelihood == "segment" else None
        return task_model(
            graph,
            problem.start,
            problem.goal,
            problem.start_pose,
            problem.goal_pose,
            features,
            cfg.length_weight,
            cfg.switch_cost,
            None if cells is None else cells.motions,
        )

    return world.cached(key, graph, build)


def graph_cells(world: World, graph: ExperienceGraph, cfg: BlindCfg) -> BodyCells:
    """The workspace cells of the segment likelihood over a graph's configurations, once per
    world and graph (a grown graph keeps its first graph's cells)."""
    return world.cached(
        ("cells", id(graph), cfg.cells),
        graph,
        lambda: fit_cells(graph.configs, world.body_points, cfg.cells),
    )
