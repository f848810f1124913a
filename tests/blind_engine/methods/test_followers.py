"""Guided TrajOpt's initialisation through a graph path: along G_exp's trajectories, straight
across a switch."""

from __future__ import annotations

import dataclasses

import numpy as np

from blind_engine.loop.guidance import make_guidance
from blind_engine.methods.followers import path_init
from tests.blind_engine.task_models import START, make_graph, make_model

N_STEPS = 40


def test_an_own_path_starts_from_its_trajectory_shifted_to_the_problems_ends() -> None:
    graph = make_graph(seed=5)
    model = make_model(graph, START, graph.trajectories[2][-1])
    path = model.trajectory_paths()[2]
    steps = make_guidance(model, path, N_STEPS).steps
    init = path_init(model, path, steps)
    assert init.shape == (N_STEPS + 1, 8)
    np.testing.assert_allclose(init[steps], model.configs[list(path)], atol=1e-12)
    # between two waypoints the init is the trajectory itself (here waypoints 3 and 4, around
    # the toy planner's via point at time 0.5, where it bends)
    trajectory = graph.trajectories[2]
    first, second = int(steps[3]), int(steps[4])
    times = np.interp(np.arange(first, second + 1), steps[3:5], model.times[list(path[3:5])])
    s = times * (len(trajectory) - 1)
    i = np.floor(s).astype(int)
    expected = trajectory[i] + (s - i)[:, None] * (trajectory[i + 1] - trajectory[i])
    np.testing.assert_allclose(init[first : second + 1], expected, atol=1e-12)
    chord = np.linspace(init[first], init[second], second - first + 1)
    assert np.abs(init[first : second + 1] - chord).max() > 1e-2
    # trajectory 2 starts from a perturbed start: the init starts from the task's
    np.testing.assert_allclose(init[0], START)
    assert np.abs(trajectory[0] - START).max() > 1e-3


def test_a_switch_is_crossed_in_a_straight_line_and_without_trajectories_every_edge_is() -> None:
    graph = make_graph(seed=5)
    model = make_model(graph, START, graph.trajectories[0][-1])
    own = model.trajectory_paths()
    path = (*own[0][:4], *own[1][4:])  # trajectory 0's first three waypoints, then trajectory 1's
    steps = make_guidance(model, path, N_STEPS).steps
    init = path_init(model, path, steps)
    a, b = int(steps[3]), int(steps[4])
    chord = np.linspace(model.configs[path[3]], model.configs[path[4]], b - a + 1)
    np.testing.assert_allclose(init[a : b + 1], chord, atol=1e-12)
    bare = path_init(dataclasses.replace(model, trajectories=None), path, steps)
    for k in range(len(path) - 1):
        lo, hi = int(steps[k]), int(steps[k + 1])
        chord = np.linspace(model.configs[path[k]], model.configs[path[k + 1]], hi - lo + 1)
        np.testing.assert_allclose(bare[lo : hi + 1], chord, atol=1e-12)
