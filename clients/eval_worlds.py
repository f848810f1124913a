"""What every episode on one world shares: its scene, observed map, ground truth and planners'
world, made once per worker process, and its experience graphs (one per run, or one shared by
the runs), each planned once per evaluation and kept in `experience/` for every worker and every
resume.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import plan_experience
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.experience import ExperienceGraph, NoExperienceError
from clients.eval_plan import EvalCfg, GraphKey, method_cfg, world_seed
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from sim_scenes.scene import Scene, make_scene
from sim_scenes.sensing import observe

EXPERIENCE_DIR = "experience"

EXPERIENCE_LOG = "experience.jsonl"


@dataclass(frozen=True, eq=False)
class PreparedWorld:
    """What every episode on one (task, variation) shares: the scene, the map, the truth, and
    the planners' world on that map."""

    scene: Scene
    #: the robot's observed map, from one scan at the start configuration
    grid: OccupancyGrid
    truth: GroundTruth
    #: distance field and planners on the map, shared by every method
    planning: World
    #: seconds the preparation took
    prepare_time: float

    def problem(
        self, experience: ExperienceGraph | None = None, no_experience: str | None = None
    ) -> Problem:
        """The world's planning problem, with a G_exp planned in it earlier (or why none can
        be) or neither."""
        s = self.scene
        return Problem(
            s.start_q,
            s.goal_q,
            s.start_pose,
            s.goal_pose,
            self.grid,
            s.planning,
            experience,
            no_experience,
        )


@lru_cache(maxsize=4)
def prepare_world(task: str, variation: int) -> PreparedWorld:
    """Scene, observation, grid and ground truth of a world, made once per worker process."""
    start = time.perf_counter()
    scene = make_scene(task, variation)
    grid = observe(scene).to_grid()
    return PreparedWorld(
        scene=scene,
        grid=grid,
        truth=GroundTruth(scene),
        planning=World(planning_geometry(scene.head), grid, MethodCfg().trajopt),
        prepare_time=time.perf_counter() - start,
    )


def experience_path(cfg: EvalCfg, key: GraphKey) -> Path:
    """Where the evaluation keeps a G_exp (named by world, run if it has its own, base seed)."""
    task, variation, run = key
    folder = cfg.experience_dir or cfg.out / EXPERIENCE_DIR
    per_run = "" if run is None else f"_r{run}"
    return folder / f"{task}_v{variation}{per_run}_s{cfg.seed}.npz"


def no_experience_path(cfg: EvalCfg, key: GraphKey) -> Path:
    """Where the evaluation notes why a G_exp could not be planned: its graph methods'
    episodes are failures, on resume too."""
    return experience_path(cfg, key).with_suffix(".none")


def build_experience_file(key: GraphKey, cfg: EvalCfg) -> dict[str, Any]:
    """Plan a G_exp (Algorithm 1, line 2) from its own seed and save it, or note why it could
    not be planned.

    Every graph method of the world (and run, if the runs do not share it) reuses it, as
    Algorithm 1 allows reuse of G_exp in the same world; the file makes it the same in every
    worker and on resume.
    """
    task, variation, run = key
    world = prepare_world(task, variation)
    seed = world_seed(cfg.seed, task, variation, run)
    start, start_cpu = time.perf_counter(), time.process_time()
    path = experience_path(cfg, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        graph = plan_experience(
            world.planning, world.problem(), method_cfg(cfg), np.random.default_rng(seed)
        )
    except NoExperienceError as err:
        graph, path, content = None, no_experience_path(cfg, key), str(err).encode()
    else:
        content = graph.to_npz_bytes()
    build_time, build_cpu_time = time.perf_counter() - start, time.process_time() - start_cpu
    partial = path.with_suffix(f".{os.getpid()}.part")
    partial.write_bytes(content)
    partial.replace(path)
    return {
        "task": task,
        "variation": variation,
        "run": run,
        "seed": seed,
        "build_time": build_time,
        "build_cpu_time": build_cpu_time,
        "world_time": world.prepare_time,
        "nodes": 0 if graph is None else len(graph.configs),
        "trajectories": 0 if graph is None else len(graph.trajectories),
        "met_trajectories": 0 if graph is None else int(np.sum(graph.shortfalls == 0)),
        "safe_trajectories": 0 if graph is None else safe_trajectories(world, graph),
    }


def safe_trajectories(world: PreparedWorld, graph: ExperienceGraph) -> int:
    """How many of G_exp's trajectories the oracle would accept as they are (no contact along
    any segment): none means the graph holds no path known to be safe, whatever is learned."""
    return sum(not any(world.truth.check_trajectory(t)) for t in graph.trajectories)


@lru_cache(maxsize=4)
def load_experience(path: Path) -> ExperienceGraph:
    """A saved G_exp, read once per worker process."""
    return ExperienceGraph.from_npz_bytes(path.read_bytes())


def experience_planned(cfg: EvalCfg, key: GraphKey) -> bool:
    """Whether a G_exp was planned: saved, or noted as impossible."""
    return experience_path(cfg, key).exists() or no_experience_path(cfg, key).exists()


def experience_of(cfg: EvalCfg, key: GraphKey) -> tuple[ExperienceGraph | None, str | None]:
    """A G_exp, planned first if no worker has, or None and why it cannot be planned."""
    if not experience_planned(cfg, key):
        build_experience_file(key, cfg)
    path = experience_path(cfg, key)
    if path.exists():
        return load_experience(path), None
    return None, no_experience_path(cfg, key).read_text()
