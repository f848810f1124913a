"""BLIND and the baselines of Tables I and II behind one `Method` interface.

| name            | task model        | motion from the guidance | reward update     |
|-----------------|-------------------|--------------------------|-------------------|
| blind           | experience graph  | Guided TrajOpt           | BIRL              |
| grid_gto        | workspace grid    | Guided TrajOpt           | BIRL              |
| graph_cartesian | experience graph  | Cartesian planner (IK)   | BIRL              |
| grid_cartesian  | workspace grid    | Cartesian planner (IK)   | BIRL ([9]-ext.)   |
| pblind          | experience graph  | Guided TrajOpt           | constant penalty  |
| rblind          | experience graph  | Guided TrajOpt           | random weights    |
| trajopt         | none              | TrajOpt, random init     | none (one shot)   |
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from blind_engine.blind import (
    BirlLearner,
    BlindCfg,
    BlindEpisode,
    EpisodeResult,
    IterationRecord,
    Motion,
    PenaltyLearner,
    RandomLearner,
    RewardLearner,
    path_length,
)
from blind_engine.cartesian import CartesianCfg, CartesianPlanner
from blind_engine.critique import Accept, Candidate, Critic
from blind_engine.distance_field import DistanceField
from blind_engine.experience_graph import (
    ExperienceGraph,
    NoExperienceError,
    TaskModel,
    build_experience_graph,
    task_model,
)
from blind_engine.features import make_features
from blind_engine.grid_model import GridCfg, grid_task_model
from blind_engine.guidance import make_guidance
from blind_engine.guided_trajopt import GuidedTrajOpt, PoseTarget
from blind_engine.occupancy import OccupancyGrid
from blind_engine.robot_model import RobotSpec
from blind_engine.trajopt import TrajOptCfg, random_initial_trajectory

METHOD_NAMES: tuple[str, ...] = (
    "blind",
    "grid_gto",
    "graph_cartesian",
    "grid_cartesian",
    "pblind",
    "rblind",
    "trajopt",
)


@dataclass(frozen=True)
class MethodCfg:
    """Settings of every method: Algorithm 1's, TrajOpt's, the grid's and the IK planner's."""

    blind: BlindCfg = field(default_factory=BlindCfg)
    trajopt: TrajOptCfg = field(default_factory=TrajOptCfg)
    grid: GridCfg = field(default_factory=GridCfg)
    cartesian: CartesianCfg = field(default_factory=CartesianCfg)
    #: G_exp's workspace via points are drawn uniformly in the box of the start and goal
    #: gripper positions widened by this, metres
    via_margin: float = 0.3
    #: draw via points no lower than the higher of start and goal (lift, carry, lower): on the
    #: hidden hot plate of the tests 3 of 7 G_exp trajectories came out safe with it, 1 without
    via_above: bool = True
    #: std of the arm joints' noise on the start of G_exp's problems j >= 1, rad
    start_noise: float = 0.05
    #: std of the torso's noise on that start, m (a raised torso lifts the whole arm)
    torso_noise: float = 0.005
    #: heights above the goal of their pre-grasp waypoint (drawn uniformly), metres
    pregrasp: tuple[float, float] = (0.15, 0.4)
    #: share of the trajectory at which the pre-grasp waypoint is placed
    pregrasp_time: float = 0.8


@dataclass(frozen=True, eq=False)
class Problem:
    """One motion planning problem on the robot's observed map."""

    #: start configuration, shape (8,)
    start: np.ndarray
    #: goal configuration, shape (8,)
    goal: np.ndarray
    #: end-effector poses (4, 4) at the start and at the goal
    start_pose: np.ndarray
    goal_pose: np.ndarray
    #: the observed map
    grid: OccupancyGrid
    #: task name ("box", "stove", ...): picks M and the paper's feature set
    task: str
    #: a G_exp planned earlier in the same world, reused as Algorithm 1 allows; None: plan one
    experience: ExperienceGraph | None = None

    def __post_init__(self) -> None:
        for name in ("start", "goal"):
            q = np.asarray(getattr(self, name), dtype=float)
            if q.ndim != 1 or not np.all(np.isfinite(q)):
                raise ValueError(f"{name} must be a finite (dof,) configuration, got {q!r}")
            object.__setattr__(self, name, q)
        for name in ("start_pose", "goal_pose"):
            pose = np.asarray(getattr(self, name), dtype=float)
            if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                raise ValueError(f"{name} must be a finite 4x4 pose, got {pose!r:.200}")
            object.__setattr__(self, name, pose)


class Method(Protocol):
    """A way to find a trajectory the critic accepts."""

    #: one of METHOD_NAMES
    name: str

    def run(self, problem: Problem, critic: Critic, rng: np.random.Generator) -> EpisodeResult:
        """Propose candidates to the critic until it accepts or the budget is spent."""
        ...


class World:
    """What every method needs of a problem's world: the field, kinematics and the planners."""

    def __init__(self, robot: RobotSpec, grid: OccupancyGrid, cfg: MethodCfg) -> None:
        self.robot, self.cfg = robot, cfg
        self.field = DistanceField(grid)
        #: plain TrajOpt when solved without targets; one instance, since covering the robot
        #: with spheres takes about a second
        self.planner = GuidedTrajOpt(robot, self.field, cfg.trajopt)
        self.kinematics = self.planner.kinematics
        self.frames = self.planner.frames

    def clearance(self, q: np.ndarray) -> float:
        """Least signed distance (m) of the robot's moving spheres to the map at q (8,)."""
        s = self.kinematics.spheres
        moving = s.joint > 0
        centres = self.kinematics.evaluate(np.asarray(q, dtype=float)[None]).centres[0, moving]
        return float((self.field.distance(centres) - s.radius[moving]).min())

    def ee_poses(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector positions (n, 3) and rotations (n, 3, 3) at configurations (n, 8)."""
        poses = self.frames.poses(qs)
        return poses[:, :3, 3], poses[:, :3, :3]


@functools.lru_cache(maxsize=1)
def world_of(robot: RobotSpec, grid: OccupancyGrid, cfg: MethodCfg) -> World:
    """The World of a robot, map and settings, built once while the same objects come back (every
    episode on one world of an evaluation worker): its distance field takes ~0.4 s. Robots and
    grids compare by identity, and the cache holds them, so an entry never serves another map.
    One entry: the evaluation runs a world's episodes in a row, and a planner service, whose
    sessions bring new maps, keeps only the last World (~46 MB) alive."""
    return World(robot, grid, cfg)


def build_experience(
    robot: RobotSpec, problem: Problem, cfg: MethodCfg, rng: np.random.Generator
) -> ExperienceGraph:
    """CreateGexp for a problem: M solves on its observed map (build_experience_graph).

    Problem 0 is the task's own, solved by plain TrajOpt. TrajOpt's smoothness cost is convex,
    so where the observed map leaves room it falls back to the same line from any
    initialisation; problems j >= 1 therefore start from the task's start with joint noise
    (start_noise, torso_noise; none where that start would be nearer the map than the task's
    start and d_s) and ask Guided TrajOpt to pass the gripper through a workspace via
    point at mid-trajectory (uniform in the box around the start and goal gripper positions
    widened by via_margin, with via_above from the higher of the two up) and through a pre-grasp
    pose above the goal (goal orientation, height drawn from pregrasp) at pregrasp_time, before
    the task's goal; unreachable targets stay unmet. Where obstacles make several local optima
    (the Stove's kitchen) the initialisation picks one, so each problem starts from TRAJOPT's
    random via-point trajectory.
    """
    return plan_experience(world_of(robot, problem.grid, cfg), problem, rng)


def plan_experience(world: World, problem: Problem, rng: np.random.Generator) -> ExperienceGraph:
    """build_experience in an existing World of the problem."""
    robot, cfg = world.robot, world.cfg
    goal_pose = problem.goal_pose
    ends = np.vstack([problem.start_pose[:3, 3], goal_pose[:3, 3]])
    lower, upper = ends.min(axis=0) - cfg.via_margin, ends.max(axis=0) + cfg.via_margin
    lower[2] = ends[:, 2].max() if cfg.via_above else ends[:, 2].min() - cfg.via_margin
    noise = np.full(robot.dof, cfg.start_noise)
    noise[0] = cfg.torso_noise
    n = cfg.trajopt.n_steps
    keep_clear = min(world.clearance(problem.start), cfg.trajopt.safe_distance)

    def plan(j: int, g: np.random.Generator) -> np.ndarray | None:
        if j == 0:
            result = world.planner.solve(problem.start, problem.goal)
            return result.trajectory if result.success else None
        start = np.clip(problem.start + g.normal(0.0, noise), robot.lower, robot.upper)
        if world.clearance(start) < keep_clear:
            start = problem.start  # the noise would push the arm into what the map holds
        above = goal_pose[:3, 3] + np.array([0.0, 0.0, g.uniform(*cfg.pregrasp)])
        targets = [
            PoseTarget(step=n // 2, position=g.uniform(lower, upper)),
            PoseTarget(
                step=round(cfg.pregrasp_time * n),
                position=above,
                rotation=goal_pose[:3, :3],
                orientation_weight=1.0,
            ),
        ]
        init = random_initial_trajectory(start, problem.goal, n, robot.lower, robot.upper, g)
        result = world.planner.solve(start, problem.goal, targets, init)
        return result.trajectory if result.success else None

    return build_experience_graph(plan, world.ee_poses, cfg.blind.experience_for(problem.task), rng)


class GuidedFollower:
    """Guided TrajOpt (formulation (1)) through the poses of a guidance path."""

    def __init__(self, world: World, orientation_weight: float) -> None:
        self.world, self.orientation_weight = world, orientation_weight
        self.n_steps = world.cfg.trajopt.n_steps

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """Pose targets at the path's interior nodes; initialised through their configurations
        when the model has them (graph), else a straight line (grid)."""
        guidance = make_guidance(model, path, self.n_steps)
        use_rotation = self.orientation_weight > 0 and guidance.rotations is not None
        targets = [
            PoseTarget(
                step=int(guidance.steps[k]),
                position=guidance.positions[k],
                rotation=guidance.rotations[k] if use_rotation else None,
                orientation_weight=self.orientation_weight,
            )
            for k in range(1, len(path) - 1)
        ]
        init = None
        configs = model.configs[list(path)]
        if np.all(np.isfinite(configs)):
            t = np.arange(self.n_steps + 1)
            init = np.column_stack(
                [np.interp(t, guidance.steps, configs[:, j]) for j in range(configs.shape[1])]
            )
        start, goal = model.configs[model.start], model.configs[model.goal]
        result = self.world.planner.solve(start, goal, targets, init)
        return Motion(
            success=result.success,
            status=result.status,
            trajectory=result.trajectory,
            segment_steps=guidance.segment_steps,
            ee_positions=self.world.ee_poses(result.trajectory)[0],
            targets_met=tuple(result.targets_met),
        )


def no_experience_result(name: str, cfg: MethodCfg, reason: str) -> EpisodeResult:
    """A graph method's outcome in a world where G_exp could not be planned: nothing to show
    the critic, a failure counted at the budget."""
    return EpisodeResult(
        success=False,
        status=f"no experience graph: {reason}",
        teaching_effort=cfg.blind.budget,
        trajectory=None,
        path_length=None,
        records=(),
        method=name,
        features=cfg.blind.features,
    )


@dataclass(frozen=True)
class LoopMethod:
    """A method on Algorithm 1's loop: a task model, a motion generator and a reward learner."""

    name: str
    robot: RobotSpec
    cfg: MethodCfg
    #: "graph" (experience graph) or "grid" (workspace grid)
    model: str
    #: "guided" (Guided TrajOpt) or "cartesian" (sequential IK)
    motion: str
    #: "birl", "penalty" or "random"
    learner: str

    def run(self, problem: Problem, critic: Critic, rng: np.random.Generator) -> EpisodeResult:
        """Build the task model (planning G_exp if the problem has none), then run the loop."""
        c = self.cfg.blind
        world = world_of(self.robot, problem.grid, self.cfg)
        start_pose, goal_pose = problem.start_pose, problem.goal_pose

        def features(points: np.ndarray):
            return make_features(c.features, problem.task, problem.grid, points, c.n_centres)

        if self.model == "graph":
            try:
                graph = problem.experience or plan_experience(world, problem, rng)
            except NoExperienceError as err:
                return no_experience_result(self.name, self.cfg, str(err))
            model = task_model(
                graph, problem.start, problem.goal, start_pose, goal_pose, features, c.length_weight
            )
        else:
            model = grid_task_model(
                world.field,
                problem.start,
                problem.goal,
                start_pose,
                goal_pose,
                features,
                c.length_weight,
                self.cfg.grid,
            )
        if self.motion == "guided":
            follower = GuidedFollower(world, c.orientation_weight)
        else:
            follower = CartesianPlanner(
                world.kinematics, world.frames, world.field, self.cfg.cartesian
            )
        learner: RewardLearner
        if self.learner == "birl":
            learner = BirlLearner(model, c.birl, c.estimate, c.bad_edge_penalty)
        elif self.learner == "penalty":
            learner = PenaltyLearner(model, c.penalty)
        else:
            learner = RandomLearner(model, c.birl.bound)
        return BlindEpisode(model, follower, learner, c, rng, self.name).run(critic)


@dataclass(frozen=True)
class TrajOptMethod:
    """TRAJOPT: plain TrajOpt from a random initialisation; one candidate, success if accepted."""

    name: str
    robot: RobotSpec
    cfg: MethodCfg

    def run(self, problem: Problem, critic: Critic, rng: np.random.Generator) -> EpisodeResult:
        """Plan once on the observed map and let the critic judge the whole trajectory."""
        world = world_of(self.robot, problem.grid, self.cfg)
        n = self.cfg.trajopt.n_steps
        init = random_initial_trajectory(
            problem.start, problem.goal, n, self.robot.lower, self.robot.upper, rng
        )
        result = world.planner.solve(problem.start, problem.goal, (), init)
        candidate = Candidate(1, result.trajectory, ((0, n),), world.ee_poses(result.trajectory)[0])
        verdict = critic.review(candidate)
        accepted = isinstance(verdict, Accept)
        record = IterationRecord(
            iteration=1,
            weights=None,
            path=(),
            labels=None if accepted else verdict.labels,
            planner_status=result.status,
            targets_met=(),
            guidance_time=0.0,
            planning_time=result.solve_time,
            learning_time=0.0,
        )
        return EpisodeResult(
            success=accepted,
            status="accepted" if accepted else "rejected by the critic",
            teaching_effort=None,
            trajectory=result.trajectory if accepted else None,
            path_length=path_length(result.trajectory) if accepted else None,
            records=(record,),
            method=self.name,
            features=self.cfg.blind.features,
        )


_LOOPS = {
    "blind": ("graph", "guided", "birl"),
    "grid_gto": ("grid", "guided", "birl"),
    "graph_cartesian": ("graph", "cartesian", "birl"),
    "grid_cartesian": ("grid", "cartesian", "birl"),
    "pblind": ("graph", "guided", "penalty"),
    "rblind": ("graph", "guided", "random"),
}


def make_method(name: str, robot: RobotSpec, cfg: MethodCfg | None = None) -> Method:
    """The method called `name` (one of METHOD_NAMES) for a robot."""
    cfg = cfg or MethodCfg()
    if name == "trajopt":
        return TrajOptMethod(name, robot, cfg)
    if name not in _LOOPS:
        raise ValueError(f"unknown method {name!r}; choose one of {', '.join(METHOD_NAMES)}")
    model, motion, learner = _LOOPS[name]
    return LoopMethod(name, robot, cfg, model, motion, learner)
