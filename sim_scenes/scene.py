"""Concrete scenes: load a task description, apply a seeded variation, solve start and goal by IK.

Variation 0 is the nominal scene of the description. Variation v > 0 draws every hinge angle and
every move (shift in x, y and yaw) uniformly from its range with `np.random.default_rng((seed, v))`,
so the same (task, v) always gives the same world. Start and goal configurations are recomputed by
IK for every variation, collision-free (solids, hazards and self) in the full world.
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from blind_engine.methods.problem import TaskSettings
from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import roll_twins
from sim_scenes.scene_spec import (
    Hazard,
    Hinge,
    Move,
    Scene,
    Solid,
    TaskPose,
    TaskSpec,
    pose_matrix,
)

#: folder of the task descriptions, one TOML file per task
TASKS_DIR = Path(__file__).parent / "tasks"
#: IK solutions sought per task pose, each from its own seeds; of them and their roll twins the
#: one nearest (joint space) to the tuck pose (start) or to the start (goal) is kept, so start and
#: goal are alike rather than arbitrary
IK_CANDIDATES = 16
#: number of variations per task used by the tests and the evaluation (0 is nominal)
N_VARIATIONS = 20


class SceneError(ValueError):
    """A task description is malformed, or a variation has no valid start or goal."""


def available_tasks() -> tuple[str, ...]:
    """Names of the tasks described under `TASKS_DIR`."""
    return tuple(sorted(p.stem for p in TASKS_DIR.glob("*.toml")))


#: the shipped tasks, by name
TASK_NAMES: tuple[str, ...] = available_tasks()


def _pose(entry: Mapping[str, Any]) -> np.ndarray:
    return pose_matrix(entry["position"], entry.get("rpy_deg", (0.0, 0.0, 0.0)))


def _colour(entry: Mapping[str, Any], default: tuple[float, float, float]) -> tuple:
    return tuple(entry.get("colour", default))


def task_from_mapping(data: Mapping[str, Any]) -> TaskSpec:
    """A `TaskSpec` from the parsed contents of a task TOML file (see `tasks/box.toml`)."""
    try:
        solids = tuple(
            Solid(
                name=s["name"],
                shape=s["shape"],
                size=s["size"],
                pose=_pose(s),
                sensed=bool(s.get("sensed", True)),
                colour=_colour(s, (0.6, 0.6, 0.6)),
                group=s.get("group", ""),
            )
            for s in data.get("solids", ())
        )
        hazards = tuple(
            Hazard(
                name=h["name"],
                size=h["size"],
                pose=_pose(h),
                colour=_colour(h, (1.0, 0.5, 0.0)),
                group=h.get("group", ""),
            )
            for h in data.get("hazards", ())
        )
        moves = tuple(
            Move(
                groups=tuple(m["groups"]),
                pivot=tuple(m["pivot"]),
                x=tuple(m.get("x", (0.0, 0.0))),
                y=tuple(m.get("y", (0.0, 0.0))),
                yaw_deg=tuple(m.get("yaw_deg", (0.0, 0.0))),
            )
            for m in data.get("moves", ())
        )
        hinges = tuple(
            Hinge(
                solid=h["solid"],
                point=tuple(h["point"]),
                axis=tuple(h["axis"]),
                angle_deg=tuple(h["angle_deg"]),
                nominal_deg=float(h["nominal_deg"]),
            )
            for h in data.get("hinges", ())
        )
        return TaskSpec(
            name=data["name"],
            solids=solids,
            hazards=hazards,
            head=tuple(data["head"]),
            start=TaskPose(_pose(data["start"]), data["start"].get("group", "")),
            goal=TaskPose(_pose(data["goal"]), data["goal"].get("group", "")),
            moves=moves,
            hinges=hinges,
            seed=int(data.get("seed", 0)),
            sensing=data.get("sensing", "camera"),
            planning=_planning(data),
        )
    except KeyError as err:
        raise SceneError(f"task description {data.get('name', '?')!r} lacks key {err}") from err


def _planning(data: Mapping[str, Any]) -> TaskSettings:
    """The [planning] table of a task description (every key optional)."""
    table = data.get("planning", {})
    known = {f.name for f in dataclasses.fields(TaskSettings)} - {"name"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise SceneError(
            f"task description {data['name']!r}: unknown [planning] keys {unknown}; "
            f"known: {sorted(known)}"
        )
    return TaskSettings(data["name"], **table)


def load_task(path: Path) -> TaskSpec:
    """Read one task description from a TOML file."""
    with open(path, "rb") as f:
        return task_from_mapping(tomllib.load(f))


@functools.cache
def task_spec(task: str) -> TaskSpec:
    """The description of a task shipped under `TASKS_DIR`, by name."""
    path = TASKS_DIR / f"{task}.toml"
    if not path.is_file():
        raise SceneError(f"unknown task {task!r}; available: {available_tasks()}")
    return load_task(path)


def vary(spec: TaskSpec, variation: int) -> tuple[tuple[Solid, ...], tuple[Hazard, ...], dict]:
    """Solids, hazards and the group transforms of one variation (0: nominal, no sampling)."""
    if variation < 0:
        raise SceneError(f"variation must be >= 0, got {variation}")
    rng = np.random.default_rng((spec.seed, variation))
    hinged = {}
    for hinge in spec.hinges:
        angle = hinge.nominal_deg if variation == 0 else rng.uniform(*hinge.angle_deg)
        hinged[hinge.solid] = hinge.transform(angle)
    moved = {}
    for move in spec.moves:
        x, y, yaw = (
            (0.0, 0.0, 0.0)
            if variation == 0
            else (rng.uniform(*move.x), rng.uniform(*move.y), rng.uniform(*move.yaw_deg))
        )
        for group in move.groups:
            moved[group] = move.transform(x, y, yaw) @ moved.get(group, np.eye(4))
    solids = tuple(
        s.moved(moved.get(s.group, np.eye(4)) @ hinged.get(s.name, np.eye(4))) for s in spec.solids
    )
    hazards = tuple(h.moved(moved.get(h.group, np.eye(4))) for h in spec.hazards)
    return solids, hazards, moved


def scene_from_spec(spec: TaskSpec, variation: int = 0) -> Scene:
    """The concrete scene of one variation, with start and goal solved by collision-free IK.

    Of `IK_CANDIDATES` solutions (the first seeded from the reference, the others randomly) and
    their roll twins, the start is the one nearest the tuck pose and the goal the one nearest the
    start.
    """
    from sim_scenes.ground_truth import GroundTruth
    from sim_scenes.ik import solve_ik
    from sim_scenes.robot import TUCK, planning_spec

    solids, hazards, moved = vary(spec, variation)
    robot = planning_spec(head=spec.head)
    truth = GroundTruth.of_world(solids, hazards, spec.head)
    configs = []
    reference = TUCK
    for label, task_pose in (("start", spec.start), ("goal", spec.goal)):
        target = moved.get(task_pose.group, np.eye(4)) @ task_pose.pose
        results = [
            solve_ik(
                robot,
                target,
                truth.is_free,
                np.random.default_rng((spec.seed, variation, len(configs), k)),
                initial=(reference,) if k == 0 else (),
            )
            for k in range(IK_CANDIDATES)
        ]
        found = [
            twin
            for r in results
            if r.success
            for twin in roll_twins(robot, r.q)
            if truth.is_free(twin)
        ]
        if not found:
            raise SceneError(
                f"task {spec.name!r} variation {variation}: no collision-free IK for the {label} "
                f"pose at {np.round(target[:3, 3], 3).tolist()} ({results[0].status})"
            )
        reference = min(found, key=lambda q, ref=reference: float(np.abs(q - ref).sum()))
        configs.append(reference)
    frames = FrameKinematics(robot)
    start_q, goal_q = configs
    return Scene(
        task=spec.name,
        variation=variation,
        solids=solids,
        hazards=hazards,
        head=spec.head,
        start_q=start_q,
        goal_q=goal_q,
        start_pose=frames.pose(start_q),
        goal_pose=frames.pose(goal_q),
        sensing=spec.sensing,
        planning=spec.planning,
    )


@functools.lru_cache(maxsize=64)
def make_scene(task: str, variation: int) -> Scene:
    """The scene of a shipped task (`box`, `stove`, ...) for one variation; cached, read-only."""
    return scene_from_spec(task_spec(task), variation)


def custom_scene(
    solids: tuple[Solid, ...],
    start_q: np.ndarray,
    goal_q: np.ndarray,
    hazards: tuple[Hazard, ...] = (),
    head: tuple[float, float] = (0.0, 0.6),
    task: str = "custom",
) -> Scene:
    """A scene built in code from given configurations (e.g. a single wall between two arms)."""
    from sim_scenes.robot import planning_spec

    frames = FrameKinematics(planning_spec(head=head))
    start_pose, goal_pose = frames.pose(start_q), frames.pose(goal_q)
    return Scene(task, 0, solids, hazards, head, start_q, goal_q, start_pose, goal_pose)
