"""`blind bench ...`: benchmarks. `blind bench trajopt` times TrajOpt and Guided TrajOpt on the
observed maps of a task's variations and calibrates the worlds (how often the planner, blind to
unsensed faces and hazards, is truly safe; how often it succeeds when it sees everything), with
OMPL's RRT-Connect plus simplification on the same maps as a peer."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from clients import bench_blind, bench_posterior, bench_sessions, bench_transport

#: methods of `blind bench trajopt`, in the order they are printed
METHODS: tuple[str, ...] = (
    "trajopt",
    "guided_trajopt",
    "trajopt_random",
    "trajopt_full_world",
    "ompl_rrtconnect",
)
#: guidance targets taken from a collision-free trajectory
N_TARGETS: int = 7
#: initialisations tried by TrajOpt on the full world before a variation counts as infeasible:
#: the straight line, then random via-points as TRAJOPT's (the schedule of the figure before the
#: planning-speed work, which the target of >= 0.95 compares with)
FULL_WORLD_ATTEMPTS: int = 12


def world_grid(scene: Any, resolution: float = 0.025) -> Any:
    """Every solid and hazard of a scene voxelised: the map of a planner that sees the full
    world."""
    from sim_scenes.voxels import geometry_grid

    return geometry_grid(scene, resolution, sensed_only=False, hazards=True)


def _targets(planner: Any, trajectory: np.ndarray) -> list[Any]:
    """N_TARGETS gripper poses evenly spaced along a trajectory; the middle one with rotation."""
    from blind_engine.trajopt.poses import PoseTarget

    n = len(trajectory) - 1
    steps = np.linspace(0, n, N_TARGETS + 2).round().astype(int)[1:-1]
    targets = []
    for i, step in enumerate(steps):
        position, rotation, _ = planner.frames.pose_jacobian(trajectory[step])
        keep = rotation if i == len(steps) // 2 else None
        targets.append(PoseTarget(int(step), position, keep))
    return targets


def _timed(solve: Any, *args: Any) -> tuple[Any, float]:
    """A solve's result and the CPU time it took, ms (wall time suffers on a shared machine)."""
    t0 = time.process_time()
    result = solve(*args)
    return result, 1e3 * (time.process_time() - t0)


def _record(result: Any, safe: bool, cpu_ms: float) -> dict[str, Any]:
    p = result.profile
    return {
        "success": bool(result.success),
        "safe": bool(safe),
        "ms": 1e3 * result.solve_time,
        "cpu_ms": cpu_ms,
        "iterations": result.iterations,
        "qp_ms": 1e3 * p.qp,
        "fk_ms": 1e3 * p.fk,
        "distance_ms": 1e3 * p.distance,
        "other_ms": 1e3 * p.other,
        "sampling_ms": 1e3 * p.sampling,
        "targets_met": list(result.targets_met),
        "status": result.status,
        "path_length": result.path_length,
        "init": result.init,
    }


def _path_record(path: np.ndarray | None, safe: bool, cpu_ms: float, ms: float) -> dict[str, Any]:
    """A sampling-based planner's path as a benchmark record (its time is all sampling)."""
    found = path is not None
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if found else None
    return {
        "success": found,
        "safe": bool(found and safe),
        "ms": ms,
        "cpu_ms": cpu_ms,
        "iterations": 0,
        "qp_ms": 0.0,
        "fk_ms": 0.0,
        "distance_ms": 0.0,
        "other_ms": 0.0,
        "sampling_ms": ms,
        "targets_met": [],
        "status": "found" if found else "not found",
        "path_length": length,
        "init": "sampled",
    }


def run_variation(task: str, variation: int, seed: int) -> dict[str, dict[str, Any]]:
    """One variation: every method's solve, timed, and judged by the exact checker."""
    from blind_engine.map.distance_field import DistanceField
    from blind_engine.trajopt.guided import GuidedTrajOpt
    from blind_engine.trajopt.sampled import sampled_path
    from blind_engine.trajopt.solver import TrajOpt, random_initial_trajectory
    from sim_scenes.ground_truth import GroundTruth
    from sim_scenes.robot import planning_geometry
    from sim_scenes.scene import make_scene
    from sim_scenes.sensing import observe

    scene = make_scene(task, variation)
    geometry = planning_geometry(scene.head)
    robot = geometry.robot
    truth = GroundTruth(scene)
    field = DistanceField(observe(scene).to_grid())
    seen = TrajOpt(geometry, field)
    guided = GuidedTrajOpt(geometry, field, seen.cfg)
    full = TrajOpt(geometry, DistanceField(world_grid(scene)), seen.cfg)

    def safe(trajectory: np.ndarray) -> bool:
        return not any(truth.check_trajectory(trajectory))

    start, goal = scene.start_q, scene.goal_q
    out = {}
    plain, cpu = _timed(seen.solve, start, goal)
    out["trajopt"] = _record(plain, safe(plain.trajectory), cpu)
    rng = np.random.default_rng([seed, variation])
    init = random_initial_trajectory(start, goal, seen.cfg.n_steps, robot.lower, robot.upper, rng)
    randomised, cpu = _timed(seen.solve, start, goal, init)
    out["trajopt_random"] = _record(randomised, safe(randomised.trajectory), cpu)
    # the world is feasible if TrajOpt that sees all of it finds a safe motion from one of a few
    # initialisations (the straight line, then random via-points); time and iterations are
    # those of the last attempt
    for attempt in range(FULL_WORLD_ATTEMPTS):
        init = "straight"
        if attempt:
            init = random_initial_trajectory(
                start, goal, seen.cfg.n_steps, robot.lower, robot.upper, rng
            )
        world, cpu = _timed(full.solve, start, goal, init)
        world_safe = world.success and safe(world.trajectory)
        if world_safe:
            break
    out["trajopt_full_world"] = _record(world, world_safe, cpu) | {"attempts": attempt + 1}
    source = world.trajectory if world_safe else plain.trajectory
    result, cpu = _timed(guided.solve, start, goal, _targets(guided, source))
    out["guided_trajopt"] = _record(result, safe(result.trajectory), cpu)
    # the peer: RRT-Connect and simplification on the observed map, the validity TrajOpt's
    # sampled initialisation uses
    t0, wall = time.process_time(), time.perf_counter()
    seen.constraints.prepare(start, goal)
    path = sampled_path(seen.constraints, start, goal, seen.cfg.sampling)
    cpu, wall = 1e3 * (time.process_time() - t0), 1e3 * (time.perf_counter() - wall)
    out["ompl_rrtconnect"] = _path_record(path, path is not None and safe(path), cpu, wall)
    return out


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates, median and p90 solve times, iterations and the profile of a method's solves."""
    ms = np.array([r["ms"] for r in records])
    qp = np.array([r["qp_ms"] for r in records])
    iterations = np.array([r["iterations"] for r in records])
    total = ms.sum()
    met = [m for r in records for m in r["targets_met"]]
    lengths = [r["path_length"] for r in records if r.get("path_length") is not None]
    return {
        "solves": len(records),
        "success_rate": float(np.mean([r["success"] for r in records])),
        "truly_safe_rate": float(np.mean([r["safe"] for r in records])),
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "median_cpu_ms": float(np.median([r["cpu_ms"] for r in records])),
        "p90_cpu_ms": float(np.percentile([r["cpu_ms"] for r in records], 90)),
        "median_iterations": float(np.median(iterations)),
        "median_qp_ms_per_iteration": float(np.median(qp / np.maximum(iterations, 1))),
        "qp_share": float(qp.sum() / total),
        "profile_share": {
            part: float(sum(r.get(f"{part}_ms", 0.0) for r in records) / total)
            for part in ("fk", "distance", "qp", "other", "sampling")
        },
        "targets_met_rate": float(np.mean(met)) if met else None,
        "median_attempts": float(np.median([r.get("attempts", 1) for r in records])),
        "median_path_length": float(np.median(lengths)) if lengths else None,
        "sampled_init_rate": float(np.mean([r.get("init") == "sampled" for r in records])),
        "statuses": sorted({r["status"] for r in records}),
    }


def bench_trajopt(args: argparse.Namespace) -> int:
    """Run the TrajOpt benchmark over the chosen tasks and variations; print or emit JSON."""
    tasks = [args.task] if args.task else list(bench_blind.BENCH_TASKS)
    report: dict[str, dict[str, Any]] = {}
    for task in tasks:
        runs = []
        for variation in range(args.variations):
            runs.append(run_variation(task, variation, args.seed))
            line = "  ".join(
                f"{m}: {runs[-1][m]['ms']:.0f} ms {'safe' if runs[-1][m]['safe'] else 'HIT'}"
                for m in METHODS
            )
            print(f"{task} variation {variation}: {line}", file=sys.stderr, flush=True)
        report[task] = {m: summarise([r[m] for r in runs]) for m in METHODS}
    if args.json:
        print(json.dumps(report))
    else:
        print(format_report(report))
    return 0


def format_report(report: dict[str, dict[str, Any]]) -> str:
    """The benchmark as a text table per task."""
    lines = []
    head = (
        f"{'method':<20}{'solves':>7}{'success':>9}{'safe':>7}{'median':>9}{'p90':>9}{'cpu':>9}"
        f"{'iters':>7}{'qp/it':>8}{'qp%':>6}{'fk%':>6}{'dist%':>7}{'other%':>8}{'smp%':>6}"
        f"{'met':>6}{'length':>8}"
    )
    for task, methods in report.items():
        lines += [f"== {task}", head]
        for name, s in methods.items():
            share = s["profile_share"]
            met = "" if s["targets_met_rate"] is None else f"{s['targets_met_rate']:.2f}"
            length = s.get("median_path_length")
            length = "" if length is None else f"{length:.2f}"
            lines.append(
                f"{name:<20}{s['solves']:>7}{s['success_rate']:>9.2f}{s['truly_safe_rate']:>7.2f}"
                f"{s['median_ms']:>7.0f}ms{s['p90_ms']:>7.0f}ms{s['median_cpu_ms']:>7.0f}ms"
                f"{s['median_iterations']:>7.0f}"
                f"{s['median_qp_ms_per_iteration']:>6.1f}ms{100 * share['qp']:>6.0f}"
                f"{100 * share['fk']:>6.0f}{100 * share['distance']:>7.0f}"
                f"{100 * share['other']:>8.0f}{100 * share.get('sampling', 0.0):>6.0f}"
                f"{met:>6}{length:>8}"
            )
        lines.append(
            "calibration: trajopt_random 'safe' is the TRAJOPT baseline's true safety (paper: "
            "0.46 box / 0.22 stove); trajopt_full_world 'safe' should be >= 0.95"
        )
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `bench` command group and its `trajopt` benchmark."""
    parser = subparsers.add_parser("bench", help="benchmarks of the planner's parts")
    commands = parser.add_subparsers(dest="bench_command", required=True, metavar="BENCHMARK")
    trajopt = commands.add_parser("trajopt", help="TrajOpt and Guided TrajOpt on observed maps")
    trajopt.add_argument(
        "--task", choices=bench_blind.BENCH_TASKS, default=None, help="default: all"
    )
    trajopt.add_argument("--variations", type=int, default=20, help="variations 0..N-1")
    trajopt.add_argument("--seed", type=int, default=0, help="seed of the random initialisations")
    trajopt.add_argument("--json", action="store_true", help="one JSON object on stdout")
    trajopt.set_defaults(func=bench_trajopt)
    bench_blind.register(commands)
    bench_posterior.register(commands)
    bench_transport.register(commands)
    bench_sessions.register(commands)
