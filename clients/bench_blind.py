"""`blind bench blind`: what one BLIND iteration and one experience graph cost, in CPU time.

Each variation's G_exp is planned as the evaluation plans it (its first run's seed; its CPU time
is the planning alone), then one BLIND episode runs on it with the oracle critic, in this
process, one after another; the iterations' CPU times (guidance search, BIRL on the critiqued
ones, Guided TrajOpt) come from the episode's records.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from clients.eval_plan import EvalCfg

#: the tasks the benchmarks run on by default and accept (`sim_scenes.scene.TASK_NAMES` would
#: cost every `blind` command ~0.4 s of start-up to import for its argument parser)
BENCH_TASKS: tuple[str, ...] = ("box", "stove")

#: the parts of a BLIND iteration, as the records name their CPU seconds
SPLIT: dict[str, str] = {
    "guidance": "guidance_time",
    "birl": "learning_time",
    "guided_trajopt": "planning_time",
}


@contextmanager
def bench_evaluation(
    task: str, variations: int, seed: int, methods: tuple[str, ...]
) -> Iterator[EvalCfg]:
    """An evaluation of `methods` on the task's variations 0..N-1 (one run each, in this
    process), its experience graphs kept in a temporary folder for the benchmark's life."""
    from clients.eval_plan import EvalCfg

    with tempfile.TemporaryDirectory(prefix="blind-bench-") as folder:
        yield EvalCfg(
            out=Path(folder),
            tasks=(task,),
            methods=methods,
            variations=tuple(range(variations)),
            runs=1,
            workers=1,
            seed=seed,
            progress=False,
        )


def bench_task(task: str, variations: int, seed: int) -> dict[str, Any]:
    """Plan each variation's G_exp and run a BLIND episode on it; the task's figures."""
    from clients.eval_plan import graph_key, plan_episodes
    from clients.eval_worlds import build_experience_file
    from clients.evaluation import run_episode

    with bench_evaluation(task, variations, seed, ("blind",)) as cfg:
        graphs, iterations, episode_wall, efforts = [], [], 0.0, []
        for episode in plan_episodes(cfg):
            graphs.append(build_experience_file(graph_key(cfg, episode), cfg)["build_cpu_time"])
            t0 = time.perf_counter()
            record = run_episode(episode, cfg)
            episode_wall += time.perf_counter() - t0
            efforts.append(record["teaching_effort"])
            iterations += record["iterations"]
            print(
                f"{task} v{episode.variation}: G_exp {graphs[-1]:.1f} s CPU, "
                f"{len(record['iterations'])} iterations, {record['status']}",
                flush=True,
            )
    totals = [sum(it[name] for name in SPLIT.values()) for it in iterations]
    # BIRL runs only on critiqued iterations; its median is over those
    critiqued = [it for it in iterations if it["labels"] is not None] or [{"learning_time": 0.0}]
    split = {
        part: float(np.median([it[key] for it in (critiqued if part == "birl" else iterations)]))
        for part, key in SPLIT.items()
    }
    return {
        "iteration_median_cpu_s": float(np.median(totals)),
        "iteration_p90_cpu_s": float(np.percentile(totals, 90)),
        "split": split,
        "graph_median_cpu_s": float(np.median(graphs)),
        "episodes_per_min": 60.0 * len(efforts) / episode_wall,
        "iterations": len(iterations),
        "mean_teaching_effort": float(np.mean(efforts)),
    }


def table(results: dict[str, dict[str, Any]]) -> str:
    """The figures as a fixed-width table."""
    lines = [
        f"{'task':<7}{'iter med':>10}{'iter p90':>10}{'guidance':>10}{'birl':>8}{'guided':>8}"
        f"{'G_exp med':>11}{'ep/min':>8}{'iters':>7}{'effort':>8}",
        f"{'':<7}{'CPU s':>10}{'CPU s':>10}{'med s':>10}{'med s':>8}{'med s':>8}"
        f"{'CPU s':>11}{'wall':>8}",
    ]
    for task, r in results.items():
        s = r["split"]
        lines.append(
            f"{task:<7}{r['iteration_median_cpu_s']:>10.3f}{r['iteration_p90_cpu_s']:>10.3f}"
            f"{s['guidance']:>10.3f}{s['birl']:>8.3f}{s['guided_trajopt']:>8.3f}"
            f"{r['graph_median_cpu_s']:>11.1f}{r['episodes_per_min']:>8.1f}"
            f"{r['iterations']:>7}{r['mean_teaching_effort']:>8.2f}"
        )
    return "\n".join(lines)


def bench_blind(args: argparse.Namespace) -> int:
    """`blind bench blind`: print the figures (and, with --json, one JSON line last)."""
    tasks = (args.task,) if args.task else BENCH_TASKS
    results = {task: bench_task(task, args.variations, args.seed) for task in tasks}
    print(table(results), flush=True)
    if args.json:
        print(json.dumps(results))
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    """Add `blind bench blind`."""
    parser = commands.add_parser(
        "blind", help="CPU time of a BLIND iteration (and its parts) and of an experience graph"
    )
    parser.add_argument("--task", choices=BENCH_TASKS, default=None, help="default: all")
    parser.add_argument("--variations", type=int, default=5, help="variations 0..N-1")
    parser.add_argument("--seed", type=int, default=0, help="the evaluation's base seed")
    parser.add_argument("--json", action="store_true", help="the figures as JSON, last line")
    parser.set_defaults(func=bench_blind)
