"""`blind bench posterior`: whether BLIND's posterior is a posterior or its sampler's noise.

Per variation one episode runs with the oracle critic; its critiques are then replayed, one at a
time, into fresh learners with other seeds, and after each critique the guidance path each
learner would pick next is compared. Agreement is the share of seeds that pick the most common
path (1.0: the critiques alone decide the next candidate). Run for `blind` (the segment
likelihood) and `blind_paper` (Sec. V-B's), it shows what each likelihood's sampler leaves to
chance.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clients.bench_blind import BENCH_TASKS, bench_evaluation

#: methods whose posteriors are compared by default
METHODS: tuple[str, ...] = ("blind", "blind_paper")


@dataclass
class RecordingCritic:
    """A critic that keeps every candidate it was shown with its verdict."""

    inner: Any
    seen: list[tuple[Any, Any]] = field(default_factory=list)

    def review(self, candidate: Any) -> Any:
        """The inner critic's verdict, kept with the candidate."""
        verdict = self.inner.review(candidate)
        self.seen.append((candidate, verdict))
        return verdict


def agreements(method: Any, world: Any, problem: Any, seed: int, seeds: int) -> list[float]:
    """After each critique of one episode: the share of `seeds` fresh learners, fed the same
    critiques, that pick the most common next guidance path."""
    from blind_engine.loop.critique import Critique
    from clients.oracle import OracleCritic

    episode = method.episode(world.planning, problem, np.random.default_rng(seed))
    critic = RecordingCritic(OracleCritic(world.truth, world.scene.goal_q))
    episode.run(critic)
    critiques = [
        (record.path, verdict, candidate)
        for record, (candidate, verdict) in zip(episode.records, critic.seen, strict=True)
        if isinstance(verdict, Critique)
    ]
    replays = [
        method.episode(world.planning, problem, np.random.default_rng([seed, 1 + s]))
        for s in range(seeds)
    ]
    shares = []
    for path, verdict, candidate in critiques:
        picks = []
        for replay in replays:
            replay.learner.learn(
                replay.model.edge_ids(path),
                np.array(verdict.labels),
                replay.rng,
                trajectory=candidate.trajectory,
                segment_steps=candidate.segment_steps,
            )
            picks.append(replay.next_path())
        shares.append(Counter(picks).most_common(1)[0][1] / seeds)
    return shares


def bench_task(task: str, variations: int, seeds: int, methods: tuple[str, ...]) -> dict:
    """Agreement per method over the task's variations 0..N-1 (first run, evaluation seeds)."""
    from blind_engine.methods.registry import make_method
    from clients.eval_plan import graph_key, method_cfg, plan_episodes
    from clients.eval_worlds import experience_of, prepare_world

    results: dict[str, dict[str, Any]] = {}
    with bench_evaluation(task, variations, 0, methods) as cfg:
        shares: dict[str, list[float]] = {m: [] for m in methods}
        for episode in plan_episodes(cfg):
            graph, reason = experience_of(cfg, graph_key(cfg, episode))
            if graph is None:
                print(f"{task} v{episode.variation}: no G_exp ({reason})", flush=True)
                continue
            world = prepare_world(task, episode.variation)
            method = make_method(episode.method, method_cfg(cfg))
            got = agreements(method, world, world.problem(graph), episode.seed, seeds)
            shares[episode.method] += got
            mean = f"{np.mean(got):.2f}" if got else "-"
            print(
                f"{task} v{episode.variation} {episode.method}: {len(got)} critiques, "
                f"agreement {mean}",
                flush=True,
            )
        for name, got in shares.items():
            results[name] = {
                "agreement": float(np.mean(got)) if got else None,
                "unanimous": float(np.mean(np.array(got) == 1.0)) if got else None,
                "critiques": len(got),
                "seeds": seeds,
            }
    return results


def bench_posterior(args: argparse.Namespace) -> int:
    """`blind bench posterior`: print agreement per task and method (and, with --json, JSON)."""
    from blind_engine.methods.registry import METHOD_NAMES
    from clients.cli_args import parse_names

    methods = tuple(parse_names(args.methods, METHOD_NAMES, "method"))
    tasks = (args.task,) if args.task else BENCH_TASKS
    results = {t: bench_task(t, args.variations, args.seeds, methods) for t in tasks}
    print(f"{'task':<7}{'method':<14}{'critiques':>10}{'agreement':>11}{'unanimous':>11}")
    for task, by_method in results.items():
        for name, r in by_method.items():
            share = "-" if r["agreement"] is None else f"{r['agreement']:.2f}"
            whole = "-" if r["unanimous"] is None else f"{r['unanimous']:.2f}"
            print(f"{task:<7}{name:<14}{r['critiques']:>10}{share:>11}{whole:>11}")
    if args.json:
        print(json.dumps(results))
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    """Add `blind bench posterior`."""
    parser = commands.add_parser(
        "posterior", help="whether the same critiques give the same next path under other seeds"
    )
    parser.add_argument("--task", choices=BENCH_TASKS, default=None, help="default: all")
    parser.add_argument("--variations", type=int, default=5, help="variations 0..N-1")
    parser.add_argument("--seeds", type=int, default=5, help="fresh learners per critique")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated methods")
    parser.add_argument("--json", action="store_true", help="the figures as JSON, last line")
    parser.set_defaults(func=bench_posterior)
