"""Every variation of both tasks is solvable: RRT-Connect (OMPL) on the full world finds a path.

The planner sees everything (every solid and the hot zone) through `GroundTruth.is_free`; each
path it returns is re-checked segment by segment with `GroundTruth.check_motion` before it counts.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from blind_engine.trajopt.sampled import joint_space
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.scene import N_VARIATIONS, make_scene

#: CPU seconds of this thread RRT-Connect may take per attempt (not wall time: the machine is
#: shared; not process time: octomap's OpenMP threads spin), and attempts per problem: restarts
#: beat one long run, solve times are heavy-tailed (0.5-3.3 s, median 1.2 s on the 20 Stoves)
TIME_LIMIT = 3.0
ATTEMPTS = 8
#: OMPL's state-validity resolution along edges, as a fraction of the space's extent (~13 rad);
#: coarse for speed: a path whose edges skip a contact fails the exact re-check and is re-planned
RESOLUTION = 0.005


def plan(truth: GroundTruth, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """A joint path (n, 8) from start to goal that `check_trajectory` passes, or None."""
    robot = truth.robot
    space = joint_space(robot)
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
        deadline = time.thread_time() + TIME_LIMIT
        done = ob.PlannerTerminationCondition(lambda d=deadline: time.thread_time() > d)
        if not (setup.solve(done) and setup.haveExactSolutionPath()):
            continue
        found = setup.getSolutionPath()
        path = np.array(
            [[found.getState(k)[i] for i in range(robot.dof)] for k in range(found.getStateCount())]
        )
        if not any(truth.check_trajectory(path)):
            return path
    return None


@pytest.mark.slow
@pytest.mark.parametrize("task", ["box", "stove"])
def test_every_variation_has_a_collision_free_path(task: str) -> None:
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(7)  # OMPL's sampler is otherwise seeded from the clock
    unsolved = []
    for variation in range(N_VARIATIONS):
        scene = make_scene(task, variation)
        truth = GroundTruth(scene)
        path = plan(truth, scene.start_q, scene.goal_q)
        if path is None:
            unsolved.append(variation)
        else:
            assert np.allclose(path[0], scene.start_q) and np.allclose(path[-1], scene.goal_q)
    assert unsolved == []
