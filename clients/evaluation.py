"""The scripted evaluation of the paper's Tables I and II: each method on each world, judged by
the oracle critic, one JSON record per episode (`clients.eval_report` makes the tables).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from tqdm import tqdm

from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.loop.episode import IterationRecord
from blind_engine.methods.models import method_task_model
from blind_engine.methods.registry import make_method
from blind_engine.task.model import TaskModel
from clients.eval_plan import (
    RECORDS_FILE,
    Episode,
    EvalCfg,
    graph_key,
    load_records,
    method_cfg,
    plan_episodes,
)
from clients.eval_pool import Engine, LocalEngine, run_jobs
from clients.eval_worlds import (
    EXPERIENCE_LOG,
    build_experience_file,
    experience_of,
    experience_planned,
    prepare_world,
)
from clients.oracle import OracleCritic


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


def reward_graph(model: TaskModel, reward: np.ndarray) -> dict[str, list]:
    """A graph episode's task model with its learned reward on every edge, for the reward plot."""
    return {
        "positions": np.round(model.positions, 4).tolist(),
        "src": model.src.tolist(),
        "dst": model.dst.tolist(),
        "reward": np.round(reward, 6).tolist(),
        "start": model.start,
        "goal": model.goal,
    }


def run_episode(episode: Episode, cfg: EvalCfg) -> dict[str, Any]:
    """One episode with the oracle critic, as the JSON record the evaluation keeps."""
    mcfg = method_cfg(cfg)
    # this episode's wait for its world: the preparation when this worker makes it, else ~0
    start = time.perf_counter()
    world = prepare_world(episode.task, episode.variation)
    prepare_time = time.perf_counter() - start
    method = make_method(episode.method, mcfg)
    graph, reason = None, None
    if method.uses_experience:
        start = time.perf_counter()
        graph, reason = experience_of(cfg, graph_key(cfg, episode))
        prepare_time += time.perf_counter() - start
    scene = world.scene
    critic = VerdictLog(OracleCritic(world.truth, scene.goal_q, cfg.goal_tolerance))
    start = time.perf_counter()
    rng = np.random.default_rng(episode.seed)
    result = method.run(world.planning, world.problem(graph, reason), critic, rng)
    wall_time = time.perf_counter() - start
    record: dict[str, Any] = {
        "task": episode.task,
        "method": episode.method,
        "variation": episode.variation,
        "run": episode.run,
        "seed": episode.seed,
        "features": result.features,
        "budget": cfg.budget,
        "graphs": cfg.graphs,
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
        "fallback": result.fallback,
    }
    if episode.method == "blind" and graph is not None and result.records:
        weights = result.records[-1].weights
        if result.final_reward is not None and result.model is not None:
            record["reward_graph"] = reward_graph(result.model, result.final_reward)
        elif weights is not None:
            model = method_task_model(
                world.planning, world.problem(graph), graph, mcfg.blind, mcfg.grid
            )
            record["reward_graph"] = reward_graph(model, model.reward(np.asarray(weights)))
    return record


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


def run_evaluation(cfg: EvalCfg, engine: Engine | None = None) -> EvalResult:
    """Run the episodes of cfg not yet in its records, then write the report from all of them."""
    from clients.eval_report import write_report

    start = time.perf_counter()
    records, errors, ran, skipped = run_planned(cfg, plan_episodes(cfg), engine)
    summary = write_report(records, cfg.tasks, cfg.methods, cfg.out)
    return EvalResult(records, summary, errors, ran, skipped, time.perf_counter() - start)


def run_planned(
    cfg: EvalCfg, planned: Sequence[Episode], engine: Engine | None = None
) -> tuple[tuple[dict, ...], tuple[dict, ...], int, int]:
    """Run the planned episodes not yet in cfg's records: (records in plan order, errors, episodes
    run now, episodes skipped as their G_exp build raised).

    First the experience graphs that graph methods still need are planned, one graph per
    worker, so that no two workers plan the same one.
    """
    engine = engine or LocalEngine(cfg.workers)
    cfg.out.mkdir(parents=True, exist_ok=True)
    path = cfg.out / RECORDS_FILE
    done = load_records(path, planned, cfg)
    todo = [e for e in planned if e.key not in done]
    methods = sorted({e.method for e in planned})
    graph_methods = [m for m in methods if make_method(m).uses_experience]
    tasks = list(dict.fromkeys(e.task for e in planned))
    graphs = sorted(
        {graph_key(cfg, e) for e in todo if e.method in graph_methods},
        key=lambda k: (tasks.index(k[0]), k[1], -1 if k[2] is None else k[2]),
    )
    graphs = [k for k in graphs if not experience_planned(cfg, k)]
    bars = {"disable": not cfg.progress, "dynamic_ncols": True}
    with tqdm(total=len(graphs), unit="G_exp", desc="experience graphs", **bars) as bar:
        errors = run_jobs(build_experience_file, graphs, cfg, cfg.out / EXPERIENCE_LOG, bar, engine)
    no_graph = {tuple(e["item"]) for e in errors}
    runnable = [
        e for e in todo if not (e.method in graph_methods and graph_key(cfg, e) in no_graph)
    ]
    initial = len(planned) - len(todo)
    with tqdm(total=len(planned), initial=initial, unit="episode", desc="episodes", **bars) as bar:
        errors += run_jobs(run_episode, runnable, cfg, path, bar, engine)
    done = load_records(path, planned, cfg)
    records = tuple(done[e.key] for e in planned if e.key in done)
    return records, tuple(errors), len(runnable), len(todo) - len(runnable)
