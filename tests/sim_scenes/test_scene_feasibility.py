"""Every variation of both tasks is solvable: RRT-Connect (OMPL) on the full world finds a path.

The planner sees everything (every solid and the hot zone) through `GroundTruth.is_free`; the
path it returns is then re-checked segment by segment with `GroundTruth.check_motion`.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from sim_scenes.ground_truth import GroundTruth
from sim_scenes.scene import N_VARIATIONS, make_scene

#: CPU seconds RRT-Connect may take per attempt (CPU, not wall time: the machine is shared), and
#: attempts per problem (restarts beat one long run: solve times here are heavy-tailed; measured
#: 0.3-4.7 s, median 1.3 s, on the 20 Stove variations)
TIME_LIMIT = 3.0
ATTEMPTS = 3
#: OMPL's state-validity resolution along edges, as a fraction of the space's extent (~13 rad)
RESOLUTION = 0.002


def plan(truth: GroundTruth, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """A collision-free joint path (n, 8) from start to goal, or None in the time limit."""
    robot = truth.robot
    space = ob.RealVectorStateSpace(robot.dof)
    bounds = ob.RealVectorBounds(robot.dof)
    for i in range(robot.dof):
        bounds.setLow(i, float(robot.lower[i]))
        bounds.setHigh(i, float(robot.upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(
        lambda state: truth.is_free(np.array([state[i] for i in range(robot.dof)]))
    )
    setup.getSpaceInformation().setStateValidityCheckingResolution(RESOLUTION)
    states = []
    for q in (start, goal):
        state = space.allocState()
        for i, value in enumerate(q):
            state[i] = float(value)
        states.append(state)
    setup.setStartAndGoalStates(*states)
    for _ in range(ATTEMPTS):
        setup.clear()
        setup.setPlanner(og.RRTConnect(setup.getSpaceInformation()))
        deadline = time.process_time() + TIME_LIMIT
        done = ob.PlannerTerminationCondition(lambda d=deadline: time.process_time() > d)
        if setup.solve(done) and setup.haveExactSolutionPath():
            break
    else:
        return None
    path = setup.getSolutionPath()
    return np.array(
        [[path.getState(k)[i] for i in range(robot.dof)] for k in range(path.getStateCount())]
    )


@pytest.mark.slow
@pytest.mark.parametrize("task", ["box", "stove"])
def test_every_variation_has_a_collision_free_path(task: str) -> None:
    ou.setLogLevel(ou.LOG_ERROR)
    unsolved = []
    for variation in range(N_VARIATIONS):
        scene = make_scene(task, variation)
        truth = GroundTruth(scene)
        path = plan(truth, scene.start_q, scene.goal_q)
        if path is None or any(truth.check_trajectory(path)):
            unsolved.append(variation)
        else:
            assert np.allclose(path[0], scene.start_q) and np.allclose(path[-1], scene.goal_q)
    assert unsolved == []
