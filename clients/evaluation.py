"""The scripted evaluation of the paper's Tables I and II: each method on each world, oracle-judged.

Episodes are tasks x methods x variations x runs, each seeded from (task, method, variation, run)
through `np.random.SeedSequence`, run in worker processes, appended to `episodes.jsonl` as each
finishes (so an interrupted evaluation resumes), and summarised by `clients.eval_report`. Each
world's experience graph is planned once beforehand and kept in `experience/` for every worker.
"""

from __future__ import annotations

import json
import os
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, fields
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.loop.episode import BlindCfg, IterationRecord
from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import plan_experience
from blind_engine.methods.problem import Problem
from blind_engine.methods.registry import (
    METHOD_NAMES,
    make_method,
    no_experience_result,
)
from blind_engine.methods.world import World
from blind_engine.task.experience import ExperienceGraph, NoExperienceError, task_model
from blind_engine.task.features import DEFAULT_FEATURES, FEATURE_SETS, make_features
from clients.oracle import GOAL_TOLERANCE, OracleCritic
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from sim_scenes.scene import Scene, make_scene
from sim_scenes.sensing import observe

#: file names inside the output directory
RECORDS_FILE = "episodes.jsonl"
ERRORS_FILE = "errors.jsonl"
EXPERIENCE_DIR = "experience"
EXPERIENCE_LOG = "experience.jsonl"


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode())


def episode_seed(base: int, task: str, method: str, variation: int, run: int) -> int:
    """The seed of one episode's generator, a function of the base seed and the episode alone."""
    spawn_key = (_name_key(task), _name_key(method), variation, run)
    return int(np.random.SeedSequence(base, spawn_key=spawn_key).generate_state(1, np.uint64)[0])


def world_seed(base: int, task: str, variation: int) -> int:
    """The seed of a world's preparation (the experience graph), shared by all its episodes."""
    spawn_key = (_name_key(task), variation)
    return int(np.random.SeedSequence(base, spawn_key=spawn_key).generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class EvalCfg:
    """What to evaluate and where to write it."""

    #: output directory for the records, tables, CSVs and plots
    out: Path = Path("eval")
    #: task names (sim_scenes/tasks/*.toml)
    tasks: tuple[str, ...] = ("box", "stove")
    #: method names of blind_engine.methods.METHOD_NAMES
    methods: tuple[str, ...] = METHOD_NAMES
    #: variation numbers of each task
    variations: tuple[int, ...] = tuple(range(20))
    #: independent runs per variation (paper: 5)
    runs: int = 5
    #: worker processes; 1 runs the episodes in this process
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    #: feature set of the reward (blind_engine.features.FEATURE_SETS)
    features: str = DEFAULT_FEATURES
    #: base seed of every episode and world seed
    seed: int = 0
    #: query budget N_q: a failure when more candidates would be needed
    budget: int = BlindCfg.budget
    #: joint tolerance of the oracle's goal check, rad or m
    goal_tolerance: float = GOAL_TOLERANCE
    #: draw a progress bar with an ETA on stderr
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for name in ("runs", "workers", "budget"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.features not in FEATURE_SETS:
            raise ValueError(
                f"unknown feature set {self.features!r}; choose one of {sorted(FEATURE_SETS)}"
            )
        if not self.tasks or not self.methods or not self.variations:
            raise ValueError(
                f"nothing to evaluate: tasks {self.tasks}, methods {self.methods}, "
                f"variations {self.variations}"
            )


@dataclass(frozen=True)
class Episode:
    """One method on one world for one run, with its seed."""

    task: str
    method: str
    variation: int
    run: int
    seed: int

    @property
    def key(self) -> tuple[str, str, int, int]:
        """What identifies the episode in the records."""
        return (self.task, self.method, self.variation, self.run)


def plan_episodes(cfg: EvalCfg) -> list[Episode]:
    """Every episode of the evaluation, ordered world by world so that workers reuse worlds."""
    return [
        Episode(task, method, variation, run, episode_seed(cfg.seed, task, method, variation, run))
        for task in cfg.tasks
        for variation in cfg.variations
        for run in range(cfg.runs)
        for method in cfg.methods
    ]


def load_records(
    path: Path, planned: Sequence[Episode], cfg: EvalCfg
) -> dict[tuple[str, str, int, int], dict]:
    """Finished episodes of an earlier, interrupted evaluation in `path`, by episode key.

    A last line cut short by the interruption is dropped (the file is rewritten without it).
    Raises ValueError when a planned episode was recorded with another seed, feature set or
    budget, since the two would not be the same experiment.
    """
    if not path.exists():
        return {}
    seeds = {e.key: e.seed for e in planned}
    lines = path.read_text().splitlines()
    records: dict[tuple[str, str, int, int], dict] = {}
    kept: list[str] = []
    for number, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as err:
            if number == len(lines):
                continue
            raise ValueError(
                f"{path}:{number} is not a JSON record ({err}); fix or remove it"
            ) from err
        key = (rec["task"], rec["method"], int(rec["variation"]), int(rec["run"]))
        if key in seeds:
            ours = {"seed": seeds[key], "features": cfg.features, "budget": cfg.budget}
            theirs = {name: rec[name] for name in ours}
            if ours != theirs:
                raise ValueError(
                    f"{path}:{number}: episode {key} was recorded with {theirs}, this evaluation "
                    f"runs it with {ours}; use another --out"
                )
        records[key] = rec
        kept.append(line)
    if len(kept) != len(lines):
        path.write_text("".join(line + "\n" for line in kept))
    return records


def method_cfg(cfg: EvalCfg) -> MethodCfg:
    """The methods' settings for an evaluation: defaults with its budget and feature set."""
    return MethodCfg(blind=BlindCfg(budget=cfg.budget, features=cfg.features))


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

    def problem(self, experience: ExperienceGraph | None = None) -> Problem:
        """The world's planning problem, with a G_exp planned in it earlier or none."""
        s = self.scene
        return Problem(
            s.start_q, s.goal_q, s.start_pose, s.goal_pose, self.grid, s.planning, experience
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


def experience_path(cfg: EvalCfg, task: str, variation: int) -> Path:
    """Where the evaluation keeps the G_exp of a world (named by its base seed)."""
    return cfg.out / EXPERIENCE_DIR / f"{task}_v{variation}_s{cfg.seed}.npz"


def no_experience_path(cfg: EvalCfg, task: str, variation: int) -> Path:
    """Where the evaluation notes why a world's G_exp could not be planned: its graph methods'
    episodes are failures, on resume too."""
    return experience_path(cfg, task, variation).with_suffix(".none")


def build_experience_file(world_key: tuple[str, int], cfg: EvalCfg) -> dict[str, Any]:
    """Plan G_exp of a world (Algorithm 1, line 2) from the world's own seed and save it, or
    note why it could not be planned.

    Every graph method and run on the world reuses it, as Algorithm 1 allows reuse of G_exp in
    the same world; the file makes it the same in every worker and on resume.
    """
    task, variation = world_key
    world = prepare_world(task, variation)
    seed = world_seed(cfg.seed, task, variation)
    start = time.perf_counter()
    path = experience_path(cfg, task, variation)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        graph = plan_experience(
            world.planning, world.problem(), method_cfg(cfg), np.random.default_rng(seed)
        )
    except NoExperienceError as err:
        graph, path, content = None, no_experience_path(cfg, task, variation), str(err).encode()
    else:
        content = graph.to_npz_bytes()
    partial = path.with_suffix(f".{os.getpid()}.part")
    partial.write_bytes(content)
    partial.replace(path)
    return {
        "task": task,
        "variation": variation,
        "seed": seed,
        "build_time": time.perf_counter() - start,
        "world_time": world.prepare_time,
        "nodes": 0 if graph is None else len(graph.configs),
        "trajectories": 0 if graph is None else len(graph.trajectories),
    }


@lru_cache(maxsize=4)
def load_experience(path: Path) -> ExperienceGraph:
    """A saved G_exp, read once per worker process."""
    return ExperienceGraph.from_npz_bytes(path.read_bytes())


def experience_planned(cfg: EvalCfg, task: str, variation: int) -> bool:
    """Whether a world's G_exp was planned: saved, or noted as impossible."""
    return (
        experience_path(cfg, task, variation).exists()
        or no_experience_path(cfg, task, variation).exists()
    )


def experience_of(
    cfg: EvalCfg, task: str, variation: int
) -> tuple[ExperienceGraph | None, str | None]:
    """A world's G_exp, planned first if no worker has, or None and why it cannot be planned."""
    if not experience_planned(cfg, task, variation):
        build_experience_file((task, variation), cfg)
    path = experience_path(cfg, task, variation)
    if path.exists():
        return load_experience(path), None
    return None, no_experience_path(cfg, task, variation).read_text()


class VerdictLog:
    """The oracle critic, noting for each candidate which segments were bad and what they hit."""

    def __init__(self, oracle: OracleCritic) -> None:
        """Wrap `oracle`; `entries` holds one dict per reviewed candidate."""
        self.oracle = oracle
        self.entries: list[dict[str, Any]] = []

    def review(self, candidate: Candidate) -> Accept | Critique:
        """The oracle's verdict, logged with the first contact of every bad segment."""
        start = time.perf_counter()
        contacts = self.oracle.segment_contacts(candidate)
        reached = self.oracle.reaches_goal(candidate)
        self.entries.append(
            {
                "bad_segments": [k for k, hits in enumerate(contacts) if hits],
                "contacts": sorted({str(hits[0]) for hits in contacts if hits}),
                "reaches_goal": reached,
                "review_time": time.perf_counter() - start,
            }
        )
        return self.oracle.verdict(contacts, reached)


def _jsonable(value: Any) -> Any:
    """Numpy arrays and scalars, lists and tuples of them, as plain JSON values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _iteration(record: IterationRecord, verdict: dict[str, Any]) -> dict[str, Any]:
    """One iteration's record with the oracle's notes and its total time."""
    out = {f.name: _jsonable(getattr(record, f.name)) for f in fields(record)}
    out["total"] = record.guidance_time + record.planning_time + record.learning_time
    return {**out, **verdict}


def reward_graph(
    world: PreparedWorld, graph: ExperienceGraph, weights: np.ndarray, mcfg: MethodCfg
) -> dict[str, list]:
    """The task model of a graph episode with w . phi on every edge, for the reward plot."""
    c = mcfg.blind
    scene = world.scene
    model = task_model(
        graph,
        scene.start_q,
        scene.goal_q,
        scene.start_pose,
        scene.goal_pose,
        lambda points: make_features(
            c.features, world.grid, points, c.n_centres, scene.planning.unknown_space_feature
        ),
        c.length_weight,
    )
    return {
        "positions": np.round(model.positions, 4).tolist(),
        "src": model.src.tolist(),
        "dst": model.dst.tolist(),
        "reward": np.round(model.reward(weights), 6).tolist(),
        "start": model.start,
        "goal": model.goal,
    }


def run_episode(episode: Episode, cfg: EvalCfg) -> dict[str, Any]:
    """One episode with the oracle critic, as the JSON record the evaluation keeps."""
    mcfg = method_cfg(cfg)
    misses = prepare_world.cache_info().misses
    world = prepare_world(episode.task, episode.variation)
    prepare_time = world.prepare_time if prepare_world.cache_info().misses > misses else 0.0
    method = make_method(episode.method, mcfg)
    graph, reason = None, None
    if method.uses_experience:
        start = time.perf_counter()
        graph, reason = experience_of(cfg, episode.task, episode.variation)
        prepare_time += time.perf_counter() - start
    scene = world.scene
    critic = VerdictLog(OracleCritic(world.truth, scene.goal_q, cfg.goal_tolerance))
    start = time.perf_counter()
    if reason is None:
        rng = np.random.default_rng(episode.seed)
        result = method.run(world.planning, world.problem(graph), critic, rng)
    else:
        result = no_experience_result(episode.method, mcfg, reason)
    wall_time = time.perf_counter() - start
    record: dict[str, Any] = {
        "task": episode.task,
        "method": episode.method,
        "variation": episode.variation,
        "run": episode.run,
        "seed": episode.seed,
        "features": result.features,
        "budget": cfg.budget,
        "success": result.success,
        "status": result.status,
        "teaching_effort": result.teaching_effort,
        "path_length": result.path_length,
        "wall_time": wall_time,
        "prepare_time": prepare_time,
        "iterations": [
            _iteration(r, v) for r, v in zip(result.records, critic.entries, strict=True)
        ],
        "trajectory": _jsonable(result.trajectory),
    }
    weights = result.records[-1].weights if result.records else None
    if episode.method == "blind" and graph is not None and weights is not None:
        record["reward_graph"] = reward_graph(world, graph, weights, mcfg)
    return record


def _attempt(job: Callable[[Any, EvalCfg], dict], item: Any, cfg: EvalCfg) -> dict[str, Any]:
    """Run one job in a worker; a crash becomes an error entry, logged and retried on resume."""
    try:
        return {"done": job(item, cfg)}
    except Exception as err:
        return {
            "error": {
                "job": job.__name__,
                "item": asdict(item) if isinstance(item, Episode) else list(item),
                "error": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(),
            }
        }


def _execute(
    job: Callable[[Any, EvalCfg], dict], items: Sequence[Any], cfg: EvalCfg
) -> Iterator[dict[str, Any]]:
    """Outcomes of job(item, cfg) as they finish, from cfg.workers processes (or this one)."""
    if cfg.workers == 1 or len(items) <= 1:
        for item in items:
            yield _attempt(job, item, cfg)
        return
    pool = ProcessPoolExecutor(
        max_workers=min(cfg.workers, len(items)), mp_context=get_context("spawn")
    )
    try:
        pending = {pool.submit(_attempt, job, item, cfg) for item in items}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def record_outcomes(
    outcomes: Iterable[dict], log: Path, cfg: EvalCfg, bar: tqdm, label: str
) -> list[dict]:
    """Append each finished outcome's record to `log` and each failure to the errors file, as
    they arrive (so an interrupted run resumes); return the error entries."""
    errors: list[dict] = []
    with open(log, "a") as f:
        for outcome in outcomes:
            if "done" in outcome:
                f.write(json.dumps(outcome["done"]) + "\n")
                f.flush()
            else:
                error = outcome["error"]
                errors.append(error)
                with open(cfg.out / ERRORS_FILE, "a") as err_file:
                    err_file.write(json.dumps(error) + "\n")
                bar.write(f"{label}{error['item']} failed: {error['error']}")
            bar.update()
    return errors


def _run_jobs(
    job: Callable[[Any, EvalCfg], dict],
    items: Sequence[Any],
    cfg: EvalCfg,
    log: Path,
    bar: tqdm,
) -> list[dict]:
    """Run the jobs in the worker pool, recording each outcome as it finishes."""
    return record_outcomes(_execute(job, items, cfg), log, cfg, bar, job.__name__)


@dataclass(frozen=True)
class EvalResult:
    """What an evaluation produced: its records, the summary, and the jobs that crashed."""

    #: one record per finished episode of the plan, in plan order
    records: tuple[dict, ...]
    #: `{task: {method: {"episodes", "teaching_effort", "success_rate", "path_length"}}}`
    summary: dict
    #: error entries of G_exp builds and episodes that raised (also in errors.jsonl); rerun
    #: to retry them
    errors: tuple[dict, ...]
    #: episodes run now (the rest came from the records of an earlier run)
    ran: int
    #: episodes not run because planning their world's G_exp raised (see errors; a G_exp that
    #: no TrajOpt solve yields makes its episodes failures, not skipped ones)
    skipped: int
    #: wall time of this call, seconds
    wall_time: float


def run_evaluation(cfg: EvalCfg) -> EvalResult:
    """Run the episodes of cfg not yet in its records, then write the report from all of them."""
    from clients.eval_report import write_report

    start = time.perf_counter()
    records, errors, ran, skipped = run_planned(cfg, plan_episodes(cfg))
    summary = write_report(records, cfg.tasks, cfg.methods, cfg.out)
    return EvalResult(records, summary, errors, ran, skipped, time.perf_counter() - start)


def run_planned(
    cfg: EvalCfg, planned: Sequence[Episode]
) -> tuple[tuple[dict, ...], tuple[dict, ...], int, int]:
    """Run the planned episodes not yet in cfg's records: (records in plan order, errors, episodes
    run now, episodes skipped as their G_exp build raised).

    First the experience graphs of the worlds that graph methods still need are planned, one
    world per worker, so that no two workers plan the same one.
    """
    cfg.out.mkdir(parents=True, exist_ok=True)
    path = cfg.out / RECORDS_FILE
    done = load_records(path, planned, cfg)
    todo = [e for e in planned if e.key not in done]
    methods = sorted({e.method for e in planned})
    graph_methods = [m for m in methods if make_method(m).uses_experience]
    tasks = list(dict.fromkeys(e.task for e in planned))
    worlds = sorted(
        {(e.task, e.variation) for e in todo if e.method in graph_methods},
        key=lambda w: (tasks.index(w[0]), w[1]),
    )
    worlds = [w for w in worlds if not experience_planned(cfg, *w)]
    bars = {"disable": not cfg.progress, "dynamic_ncols": True}
    with tqdm(total=len(worlds), unit="G_exp", desc="experience graphs", **bars) as bar:
        errors = _run_jobs(build_experience_file, worlds, cfg, cfg.out / EXPERIENCE_LOG, bar)
    no_graph = {tuple(e["item"]) for e in errors}
    runnable = [
        e for e in todo if not (e.method in graph_methods and (e.task, e.variation) in no_graph)
    ]
    initial = len(planned) - len(todo)
    with tqdm(total=len(planned), initial=initial, unit="episode", desc="episodes", **bars) as bar:
        errors += _run_jobs(run_episode, runnable, cfg, path, bar)
    done = load_records(path, planned, cfg)
    records = tuple(done[e.key] for e in planned if e.key in done)
    return records, tuple(errors), len(runnable), len(todo) - len(runnable)
