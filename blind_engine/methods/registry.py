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
| blind_paper     | experience graph  | Guided TrajOpt           | BIRL, Sec. V-B    |

BIRL learns with `BlindCfg.likelihood` (the segment likelihood by default) where its task model
is the experience graph; `blind_paper` is BLIND with the paper's likelihood whatever that says,
the ablation that shows what the segment likelihood is worth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from blind_engine.learning.learners import BirlLearner, PenaltyLearner, RandomLearner, RewardLearner
from blind_engine.learning.segments import SegmentLearner, seen_distance
from blind_engine.loop.critique import Accept, Candidate, Critic
from blind_engine.loop.episode import (
    BlindEpisode,
    EpisodeEnd,
    EpisodeResult,
    IterationRecord,
    path_length,
)
from blind_engine.methods.cartesian import CartesianPlanner
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.experience import plan_experience
from blind_engine.methods.followers import GuidedFollower
from blind_engine.methods.growth import ExperienceGrower
from blind_engine.methods.models import graph_cells, method_task_model
from blind_engine.methods.problem import Problem
from blind_engine.methods.world import World
from blind_engine.task.experience import NoExperienceError
from blind_engine.task.features import make_features
from blind_engine.trajopt.solver import random_initial_trajectory

METHOD_NAMES: tuple[str, ...] = (
    "blind",
    "grid_gto",
    "graph_cartesian",
    "grid_cartesian",
    "pblind",
    "rblind",
    "trajopt",
    "blind_paper",
)


class Method(Protocol):
    """A way to find a trajectory the critic accepts."""

    #: one of METHOD_NAMES
    name: str
    cfg: MethodCfg

    @property
    def uses_experience(self) -> bool:
        """Whether the method plans on the experience graph (the others ignore it)."""
        ...

    def run(
        self, world: World, problem: Problem, critic: Critic, rng: np.random.Generator
    ) -> EpisodeResult:
        """Propose candidates to the critic until it accepts or the budget is spent."""
        ...


def _check_world(world: World, cfg: MethodCfg) -> None:
    """ValueError unless the world's planner has the method's TrajOpt settings."""
    if world.planner.cfg != cfg.trajopt:
        raise ValueError(
            "the world's planner was built with other TrajOpt settings than the method's"
        )


@dataclass(frozen=True)
class LoopMethod:
    """A method on Algorithm 1's loop: a task model, a motion generator and a reward learner."""

    name: str
    cfg: MethodCfg
    #: "graph" (experience graph) or "grid" (workspace grid)
    model: str
    #: "guided" (Guided TrajOpt) or "cartesian" (sequential IK)
    motion: str
    #: "birl" (with BlindCfg.likelihood), "birl_paper" (the paper's likelihood), "penalty" or
    #: "random"
    learner: str

    @property
    def uses_experience(self) -> bool:
        """Whether the task model is the experience graph."""
        return self.model == "graph"

    def run(
        self, world: World, problem: Problem, critic: Critic, rng: np.random.Generator
    ) -> EpisodeResult:
        """Build the task model (planning G_exp if the problem has none), then run the loop."""
        return self.episode(world, problem, rng).run(critic)

    def episode(self, world: World, problem: Problem, rng: np.random.Generator) -> BlindEpisode:
        """The loop ready to run, with a fresh learner (planning G_exp if the problem has none).

        Where no G_exp can be planned, a graph method runs on the workspace grid instead (as
        its grid counterpart does), so that the critic is still asked; the result says so.
        """
        _check_world(world, self.cfg)
        c = self.cfg.blind
        graph, fallback = None, problem.no_experience if self.model == "graph" else None
        if self.model == "graph" and fallback is None:
            try:
                graph = problem.experience or plan_experience(world, problem, self.cfg, rng)
            except NoExperienceError as err:
                fallback = str(err)
        model = method_task_model(world, problem, graph, c, self.cfg.grid)
        if self.motion == "guided":
            follower = GuidedFollower(world, c.orientation_weight)
        else:
            follower = CartesianPlanner(
                world.kinematics, world.frames, world.field, self.cfg.cartesian
            )
        learner: RewardLearner
        grower = None
        if self.learner == "birl" and c.likelihood == "segment" and graph is not None:
            cells = graph_cells(world, graph, c)
            seen = seen_distance(world.field.distance, cells.centres(), c.safety)
            learner = SegmentLearner(model, cells, c.safety, c.bad_edge_penalty, seen)
            if c.max_growths > 0 and self.motion == "guided":
                unknown = problem.task.unknown_space_feature
                features = make_features(
                    c.features, problem.grid, model.positions, c.n_centres, unknown
                )
                grower = ExperienceGrower(world, problem, graph, self.cfg, features, cells)
        elif self.learner in ("birl", "birl_paper"):
            learner = BirlLearner(model, c.birl, c.estimate, c.bad_edge_penalty)
        elif self.learner == "penalty":
            learner = PenaltyLearner(model, c.penalty)
        else:
            learner = RandomLearner(model, c.birl.bound)
        return BlindEpisode(model, follower, learner, c, rng, self.name, grower, fallback)


@dataclass(frozen=True)
class TrajOptMethod:
    """TRAJOPT: plain TrajOpt from a random initialisation; one candidate, success if accepted."""

    name: str
    cfg: MethodCfg
    #: TRAJOPT plans no experience graph
    uses_experience = False

    def run(
        self, world: World, problem: Problem, critic: Critic, rng: np.random.Generator
    ) -> EpisodeResult:
        """Plan once on the observed map and let the critic judge the whole trajectory."""
        _check_world(world, self.cfg)
        n = self.cfg.trajopt.n_steps
        robot = world.robot
        init = random_initial_trajectory(
            problem.start, problem.goal, n, robot.lower, robot.upper, rng
        )
        t0 = time.process_time()
        result = world.planner.solve(problem.start, problem.goal, (), init)
        planning_time = time.process_time() - t0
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
            planning_time=planning_time,
            learning_time=0.0,
        )
        return EpisodeResult(
            success=accepted,
            end=EpisodeEnd.ACCEPTED if accepted else EpisodeEnd.REJECTED,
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
    "blind_paper": ("graph", "guided", "birl_paper"),
}


def make_method(name: str, cfg: MethodCfg | None = None) -> Method:
    """The method called `name` (one of METHOD_NAMES) with its settings."""
    cfg = cfg or MethodCfg()
    if name == "trajopt":
        return TrajOptMethod(name, cfg)
    if name not in _LOOPS:
        raise ValueError(f"unknown method {name!r}; choose one of {', '.join(METHOD_NAMES)}")
    model, motion, learner = _LOOPS[name]
    return LoopMethod(name, cfg, model, motion, learner)
