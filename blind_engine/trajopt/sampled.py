"""A collision-free initial trajectory from a sampling-based planner: OMPL's RRT-Connect plus its
path simplification, on the planner's own map and body (Kuffner & LaValle 2000; OMPL, Sucan et
al. 2012).

TrajOpt started from a straight line through an obstacle must first find its way out, which on
the Stove took 22 SQP iterations and ended at the penalty limit in 4 of 5 solves; started from a
path that already keeps its distances, it only smooths. A state is valid when it keeps the
distances TrajOpt requires of waypoints (d_s to the map, self_distance between links, relaxed to
an endpoint's own where that is closer); an edge when its states at `edge_step` do (checked by
the compiled kernel through a Python `MotionValidator`, every fourth state first). The path is
laid onto T + 1 waypoints along its own edges, so the trajectory's segments lie on checked edges.

OMPL draws its samples from a process-wide seed generator that its Python bindings cannot seed
per planner; reseeding it (`RNG.setSeed`) right before each planner is made gives every call the
same samples for the same seed, so a solve is reproducible given its seed.
"""

from __future__ import annotations

import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from blind_engine.robot.spec import RobotSpec
from blind_engine.trajopt.config import SamplingCfg
from blind_engine.trajopt.constraints import TrajectoryConstraints


class _Edges(ob.MotionValidator):
    """OMPL's motion validator: the states of an edge checked in one batch."""

    def __init__(self, si: ob.SpaceInformation, check: _Checker) -> None:
        super().__init__(si)
        self._check = check

    def checkMotion(self, a: ob.State, b: ob.State) -> bool:  # noqa: N802 (OMPL's name)
        return self._check.edge(self._check.vector(a), self._check.vector(b))


class _Checker:
    """Validity of states and edges under a problem's prepared constraints."""

    def __init__(self, constraints: TrajectoryConstraints, cfg: SamplingCfg) -> None:
        self.constraints, self.cfg = constraints, cfg
        self.dof = constraints.robot.dof

    def vector(self, state: ob.State) -> np.ndarray:
        return np.array([state[i] for i in range(self.dof)])

    def state(self, state: ob.State) -> bool:
        """Whether a state keeps its distances."""
        c = self.cfg
        return bool(
            self.constraints.clearance.keeps(self.vector(state), c.clearance, c.self_clearance)[0]
        )

    def edge(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the states from a (excluded) to b (included) at `edge_step` keep clear."""
        c = self.cfg
        n = max(int(np.ceil(np.abs(b - a).max() / c.edge_step)), 1)
        return self.constraints.clearance.keeps_edge(a, b, n, c.clearance, c.self_clearance)


def joint_space(robot: RobotSpec) -> ob.RealVectorStateSpace:
    """OMPL's space of the planning group's joint values, bounded by its limits."""
    space = ob.RealVectorStateSpace(robot.dof)
    bounds = ob.RealVectorBounds(robot.dof)
    for i in range(robot.dof):
        bounds.setLow(i, float(robot.lower[i]))
        bounds.setHigh(i, float(robot.upper[i]))
    space.setBounds(bounds)
    return space


def sampled_path(
    constraints: TrajectoryConstraints,
    start: np.ndarray,
    goal: np.ndarray,
    cfg: SamplingCfg,
) -> np.ndarray | None:
    """RRT-Connect and path simplification (OMPL, samples of seed cfg.seed) from start to goal
    under constraints prepared for them (`TrajectoryConstraints.prepare`): the path's vertices
    (n, dof), or None if none was found within the time limit."""
    robot = constraints.robot
    space = joint_space(robot)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # reseeding after the first planner logs an error by design
    try:
        ou.RNG.setSeed(int(cfg.seed))
        setup = og.SimpleSetup(space)
        info = setup.getSpaceInformation()
        checker = _Checker(constraints, cfg)
        setup.setStateValidityChecker(checker.state)
        edges = _Edges(info, checker)
        info.setMotionValidator(edges)
        ends = []
        for q in (start, goal):
            state = space.allocState()
            for i, value in enumerate(q):
                state[i] = float(value)
            ends.append(state)
        setup.setStartAndGoalStates(*ends)
        planner = og.RRTConnect(info)
        if cfg.max_edge:
            planner.setRange(cfg.max_edge)
        setup.setPlanner(planner)
        if not (setup.solve(_deadline(cfg.time_limit)) and setup.haveExactSolutionPath()):
            return None
        if cfg.simplify_time:
            setup.simplifySolution(_deadline(cfg.simplify_time))
        found = setup.getSolutionPath()
        path = np.array([checker.vector(found.getState(k)) for k in range(found.getStateCount())])
    finally:
        ou.setLogLevel(level)
    path[0], path[-1] = start, goal
    return path


def _deadline(seconds: float) -> ob.PlannerTerminationCondition:
    """OMPL's termination after `seconds` of this thread's CPU time (the machine is shared)."""
    end = time.thread_time() + seconds
    return ob.PlannerTerminationCondition(lambda: time.thread_time() > end)


def along_path(path: np.ndarray, n_steps: int) -> np.ndarray:
    """A trajectory (n_steps + 1, dof) on a path's edges: every vertex a waypoint and each edge
    cut into steps in proportion to its length (largest joint change), so that no step cuts a
    corner; by equal arc length if the path has more edges than steps."""
    steps = np.abs(np.diff(path, axis=0)).max(axis=1)
    path, steps = path[np.append(True, steps > 0)], steps[steps > 0]
    if len(steps) == 0:
        return np.repeat(path[:1], n_steps + 1, axis=0)
    if len(steps) > n_steps:
        arc = np.concatenate([[0.0], np.cumsum(steps)])
        grid = np.linspace(0.0, arc[-1], n_steps + 1)
        return np.stack([np.interp(grid, arc, path[:, d]) for d in range(path.shape[1])], 1)
    share = steps / steps.sum() * (n_steps - len(steps))
    count = 1 + np.floor(share).astype(int)
    extra = n_steps - count.sum()
    count[np.argsort(-(share - np.floor(share)), kind="stable")[:extra]] += 1
    out = [path[:1]]
    for a, b, k in zip(path[:-1], path[1:], count, strict=True):
        out.append(a + (np.arange(1, k + 1)[:, None] / k) * (b - a))
    return np.vstack(out)
