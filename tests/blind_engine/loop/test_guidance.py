"""Guidance search: Bellman-Ford agrees with DP on the DAG; paths become timed targets."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.learning.likelihood import QSolver
from blind_engine.loop.guidance import bellman_ford_path, make_guidance, pin_steps
from blind_engine.task.experience import ExperienceCfg
from tests.blind_engine.task_models import dp_path, make_graph, make_model


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bellman_ford_agrees_with_dp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = make_model(
        make_graph(seed, ExperienceCfg(waypoints=7), n_trajectories=6),
        np.full(8, -0.5),
        np.full(8, 0.5),
    )
    reward = model.reward(rng.uniform(-1, 1, model.features.shape[1]))
    bf, dp = bellman_ford_path(model, reward), dp_path(model, reward)
    total = {p: reward[model.edge_ids(p)].sum() for p in (bf, dp)}
    _, V = QSolver(model).solve(reward)
    assert total[bf] == pytest.approx(V[model.start]) and total[dp] == pytest.approx(V[model.start])
    assert bf == dp
    assert bf[0] == model.start and bf[-1] == model.goal


def test_guidance_pins_nodes_to_waypoints_by_time() -> None:
    model = make_model(make_graph(), np.full(8, -0.5), np.full(8, 0.5))
    path = dp_path(model, model.reward(np.zeros(model.features.shape[1])))
    g = make_guidance(model, path, 42)
    assert g.steps[0] == 0 and g.steps[-1] == 42 and np.all(np.diff(g.steps) > 0)
    np.testing.assert_allclose(g.steps, np.rint(model.times[list(path)] * 42))
    assert len(g.segment_steps) == len(path) - 1 == len(g.edges)
    np.testing.assert_allclose(g.positions[-1], model.positions[model.goal])


def test_pin_steps_keeps_order_when_times_crowd() -> None:
    np.testing.assert_array_equal(pin_steps(np.array([0.0, 0.01, 0.02, 1.0]), 10), [0, 1, 2, 10])
    np.testing.assert_array_equal(pin_steps(np.array([0.0, 0.98, 0.99, 1.0]), 10), [0, 8, 9, 10])
    with pytest.raises(ValueError, match="at least 3 steps"):
        pin_steps(np.linspace(0, 1, 4), 2)
