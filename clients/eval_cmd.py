"""`blind eval`: the scripted oracle evaluation of the paper's Tables I and II."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from clients.cli_args import parse_names

if TYPE_CHECKING:
    from clients.eval_pool import Engine


def parse_variations(text: str) -> tuple[int, ...]:
    """Variation numbers from a count (`20` = 0..19) or a list of numbers and ranges (`0,3,5-7`).

    A single variation is written as a range of one (`7-7`); ranges include both ends.
    """
    text = text.strip()
    if text.isdigit():
        count = int(text)
        if count < 1:
            raise ValueError(f"--variations count must be at least 1, got {text!r}")
        return tuple(range(count))
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        low, sep, high = part.partition("-")
        if not (low.isdigit() and (not sep or high.isdigit())):
            raise ValueError(
                f"--variations takes a count (20) or numbers and ranges (0,3,5-7, 100-119); "
                f"cannot read {part!r} in {text!r}"
            )
        first, last = int(low), int(high) if sep else int(low)
        if last < first:
            raise ValueError(f"--variations range {part!r} ends before it starts")
        out.extend(range(first, last + 1))
    if len(set(out)) != len(out):
        twice = sorted({v for v in out if out.count(v) > 1})
        raise ValueError(f"--variations {text!r} names variations {twice} more than once")
    return tuple(sorted(out))


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `eval` subcommand; options not given take `EvalCfg`'s defaults."""
    parser = subparsers.add_parser(
        "eval",
        help="run every method on every world with the oracle critic; write tables and plots",
        description=(
            "Runs tasks x methods x variations x runs episodes with the oracle critic in worker "
            "processes, appends one JSON record per episode to DIR/episodes.jsonl (an interrupted "
            "run resumes from it), and writes summary.json, table1.md, table2.md, CSVs and plots. "
            "With --check RECORDS it instead replays the selected recorded episodes and exits 1, "
            "naming the first differing field of each, unless every one replays exactly."
        ),
    )
    parser.add_argument("--tasks", help="comma-separated tasks, or 'all' (default box,stove)")
    parser.add_argument("--methods", help="comma-separated method names, or 'all' (default)")
    parser.add_argument(
        "--variations",
        help="a count N meaning 0..N-1 (default 20), or numbers and ranges: 100-119, 0,3,5-7",
    )
    parser.add_argument("--runs", type=int, help="runs per variation (default 5)")
    parser.add_argument(
        "--workers", type=int, help="worker processes (default: the number of CPUs); 1: in here"
    )
    parser.add_argument("--out", type=Path, help="output directory (default eval)")
    parser.add_argument("--features", help="reward feature set (default: the best)")
    parser.add_argument("--seed", type=int, help="base seed of every episode (default 0)")
    parser.add_argument("--budget", type=int, help="query budget N_q per episode (default 20)")
    parser.add_argument(
        "--graphs",
        choices=("run", "shared"),
        help="experience graphs: one per world and run, each from its own seed (default), or one "
        "per world shared by its runs",
    )
    parser.add_argument(
        "--experience-dir",
        type=Path,
        help="folder of the experience graphs (default OUT/experience); evaluations with the same "
        "seed and protocol may share one",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--via",
        choices=("inprocess", "zenoh"),
        default="inprocess",
        help="run episodes in worker processes (default) or as sessions of started services",
    )
    parser.add_argument("--planners", type=int, help="with --via zenoh: planner processes")
    parser.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="in-process episodes run in this machine's worker processes (default) or on the "
        "workers of a running Dask cluster (--scheduler)",
    )
    parser.add_argument("--scheduler", help="with --engine dask: the scheduler's address")
    parser.add_argument(
        "--check",
        type=Path,
        metavar="RECORDS",
        help="replay the episodes of RECORDS (episodes.jsonl[.gz]) chosen by --tasks, --methods, "
        "--variations and --runs (default: all of them) and compare them with their records",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.0,
        help="with --check: floats may differ by this relative amount (default 0: bit-identical; "
        "discrete fields always match exactly)",
    )
    parser.set_defaults(func=main)


def _given(args: argparse.Namespace, **names: str) -> dict[str, object]:
    """The options among names (config field -> option) that were given on the command line."""
    return {
        field: getattr(args, option)
        for field, option in names.items()
        if getattr(args, option) is not None
    }


def main(args: argparse.Namespace) -> int:
    """Validate the arguments, run the evaluation (or the check), print where the tables went."""
    from blind_engine.methods.registry import METHOD_NAMES
    from clients.eval_plan import EvalCfg
    from clients.evaluation import run_evaluation
    from sim_scenes.scene import TASK_NAMES

    try:
        selected = {
            "tasks": None if args.tasks is None else parse_names(args.tasks, TASK_NAMES, "task"),
            "methods": None
            if args.methods is None
            else parse_names(args.methods, METHOD_NAMES, "method"),
            "variations": None if args.variations is None else parse_variations(args.variations),
        }
        if args.check is not None:
            return _check(args, selected)
        cfg = EvalCfg(
            **{k: v for k, v in selected.items() if v is not None},
            **_given(
                args,
                out="out",
                runs="runs",
                workers="workers",
                features="features",
                seed="seed",
                budget="budget",
                graphs="graphs",
                experience_dir="experience_dir",
            ),
            progress=not args.no_progress,
        )
    except ValueError as err:
        print(f"blind eval: {err}", file=sys.stderr)
        return 2
    try:
        if args.via == "zenoh":
            from clients.eval_zenoh import ZenohEvalCfg, run_zenoh_evaluation

            result = run_zenoh_evaluation(cfg, ZenohEvalCfg(**_given(args, planners="planners")))
        else:
            result = run_evaluation(cfg, _engine(args, cfg.workers))
    except ValueError as err:
        print(f"blind eval: {err}", file=sys.stderr)
        return 2
    for task, by_method in result.summary.items():
        for method, stats in by_method.items():
            effort, length = stats["teaching_effort"], stats["path_length"]
            print(
                f"{task:8} {method:16} episodes {stats['episodes']:4}  "
                f"success {stats['success_rate']:.2f}  "
                f"effort {'n/a' if effort is None else f'{effort:.2f}'}  "
                f"path {'n/a' if length is None else f'{length:.2f}'}"
            )
    print(
        f"{len(result.records)} episodes ({result.ran} run now) in {result.wall_time:.1f} s; "
        f"tables in {cfg.out}/table1.md and {cfg.out}/table2.md"
    )
    if result.errors:
        skipped = (
            f", {result.skipped} episodes skipped as their G_exp build raised"
            if result.skipped
            else ""
        )
        print(
            f"{len(result.errors)} jobs raised{skipped} (see {cfg.out}/errors.jsonl); "
            "rerun to retry",
            file=sys.stderr,
        )
        return 1
    return 0


def _engine(args: argparse.Namespace, workers: int) -> Engine:
    """The engine the options name; ValueError when dask lacks its scheduler."""
    from clients.eval_pool import DaskEngine, LocalEngine

    if args.engine == "dask":
        if not args.scheduler:
            raise ValueError("--engine dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        return DaskEngine(args.scheduler)
    if args.scheduler:
        raise ValueError("--scheduler is for --engine dask")
    return LocalEngine(workers)


def _check(args: argparse.Namespace, selected: dict[str, tuple | None]) -> int:
    """`--check RECORDS`: replay the selected episodes; 0 when every one matches its record."""
    from clients.eval_check import Selection, check
    from clients.eval_plan import EvalCfg

    defaults = EvalCfg()
    selection = Selection(**selected, runs=args.runs)
    replayed, mismatches = check(
        args.check,
        selection,
        defaults.seed if args.seed is None else args.seed,
        defaults.workers if args.workers is None else args.workers,
        not args.no_progress,
        args.tolerance,
    )
    for mismatch in mismatches:
        print(mismatch)
    print(
        f"{replayed - len(mismatches)} of {replayed} episodes of {args.check} replay exactly"
        + (f"; {len(mismatches)} differ" if mismatches else "")
    )
    return 1 if mismatches else 0
