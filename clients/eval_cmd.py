"""`blind eval`: the scripted oracle evaluation of the paper's Tables I and II."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `eval` subcommand."""
    parser = subparsers.add_parser(
        "eval",
        help="run every method on every world with the oracle critic; write tables and plots",
        description=(
            "Runs tasks x methods x variations x runs episodes with the oracle critic in worker "
            "processes, appends one JSON record per episode to DIR/episodes.jsonl (an interrupted "
            "run resumes from it), and writes summary.json, table1.md, table2.md, CSVs and plots."
        ),
    )
    parser.add_argument("--tasks", default="box,stove", help="comma-separated tasks, or 'all'")
    parser.add_argument(
        "--methods", default="all", help="comma-separated method names, or 'all' (default)"
    )
    parser.add_argument(
        "--variations",
        default="20",
        help="a count N meaning 0..N-1 (default 20), or numbers and ranges: 100-119, 0,3,5-7",
    )
    parser.add_argument("--runs", type=int, default=5, help="runs per variation (default 5)")
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes (default: the number of CPUs); 1 runs in this process",
    )
    parser.add_argument("--out", type=Path, default=Path("eval"), help="output directory")
    parser.add_argument("--features", default=None, help="reward feature set (default: the best)")
    parser.add_argument(
        "--seed", type=int, default=0, help="base seed of every episode (default 0)"
    )
    parser.add_argument(
        "--budget", type=int, default=20, help="query budget N_q per episode (default 20)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Validate the arguments, run the evaluation, print where the tables went."""
    from blind_engine.features import DEFAULT_FEATURES
    from blind_engine.methods import METHOD_NAMES
    from clients.evaluation import EvalCfg, parse_names, parse_variations, run_evaluation
    from sim_scenes.scene import TASK_NAMES

    try:
        cfg = EvalCfg(
            out=args.out,
            tasks=parse_names(args.tasks, TASK_NAMES, "task"),
            methods=parse_names(args.methods, METHOD_NAMES, "method"),
            variations=parse_variations(args.variations),
            runs=args.runs,
            workers=args.workers,
            features=args.features or DEFAULT_FEATURES,
            seed=args.seed,
            budget=args.budget,
            progress=not args.no_progress,
        )
    except ValueError as err:
        print(f"blind eval: {err}", file=sys.stderr)
        return 2
    try:
        result = run_evaluation(cfg)
    except ValueError as err:
        print(f"blind eval: {err}", file=sys.stderr)
        return 2
    print(
        f"{len(result.records)} episodes ({result.ran} run now) in {result.wall_time:.1f} s; "
        f"tables in {cfg.out}/table1.md and {cfg.out}/table2.md"
    )
    if result.errors:
        print(
            f"{len(result.errors)} episodes raised (see {cfg.out}/errors.jsonl); rerun to retry",
            file=sys.stderr,
        )
        return 1
    return 0
