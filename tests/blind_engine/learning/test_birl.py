"""BIRL: exact Q* on the DAG, the critique likelihood in log space, PolicyWalk's behaviour."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.special import logsumexp

from blind_engine.learning.birl import BirlCfg, policy_walk
from blind_engine.learning.learners import BirlLearner
from blind_engine.learning.likelihood import CritiqueLikelihood, QSolver
from blind_engine.task.experience import ExperienceCfg
from blind_engine.task.model import TaskModel
from tests.blind_engine.task.test_grid import build as build_grid
from tests.blind_engine.task_models import dp_path, make_graph, make_model


def tiny_mdp() -> TaskModel:
    """Start 0 -> {1, 2, goal 3}; 1 -> {2, 3}; 2 -> 3; one feature per edge."""
    src, dst = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 2, 3, 2, 3, 3])
    return TaskModel(
        positions=np.zeros((4, 3)),
        rotations=None,
        configs=None,
        times=None,
        src=src,
        dst=dst,
        features=np.array([[0.5, 0.0], [0.0, 1.0], [0.2, 0.2], [1.0, 0.0], [0.0, 0.3], [0.7, 0.7]]),
        feature_names=("a", "b"),
        edge_length=np.ones(6),
        length_weight=0.1,
        start=0,
        goal=3,
    )


def trellis_model() -> TaskModel:
    """A task model on a G_exp of 6 trajectories of 6 waypoints."""
    start, goal = np.full(8, -0.5), np.full(8, 0.5)
    return make_model(make_graph(cfg=ExperienceCfg(waypoints=6), n_trajectories=6), start, goal)


def direct_q(model: TaskModel, reward: np.ndarray) -> dict[tuple[int, int], float]:
    """Q* by plain recursion over successors, for comparison."""
    R = {(int(s), int(d)): float(r) for s, d, r in zip(model.src, model.dst, reward, strict=True)}

    def value(v: int) -> float:
        return 0.0 if v == model.goal else max(r + value(d) for (s, d), r in R.items() if s == v)

    return {(s, d): r + value(d) for (s, d), r in R.items()}


def test_dp_matches_recursion_and_likelihood_matches_direct_formula() -> None:
    model = tiny_mdp()
    w = np.array([0.3, -0.6])
    reward = model.reward(w)
    Q, V = QSolver(model).solve(reward)
    q_direct = direct_q(model, reward)
    for e in range(model.n_edges):
        assert Q[e] == pytest.approx(q_direct[(int(model.src[e]), int(model.dst[e]))])
    assert V[model.start] == pytest.approx(max(Q[model.src == model.start]))

    alpha = 7.0
    labelled = [((0, 1), True), ((0, 2), False), ((1, 3), False), ((2, 3), True)]
    edges = np.array([model.edge_ids(pair)[0] for pair, _ in labelled])
    good = np.array([g for _, g in labelled])
    got = CritiqueLikelihood(QSolver(model), edges, good, alpha)(reward)
    expect = 0.0
    for (s, d), is_good in labelled:
        alts = [q for (s2, _), q in q_direct.items() if s2 == s]
        if len(alts) == 1:
            continue  # edge (2, 3) is the only action of 2: uninformative
        p = np.exp(alpha * q_direct[(s, d)] - logsumexp(alpha * np.array(alts)))
        expect += np.log(p) if is_good else np.log(1 - p)
    assert got == pytest.approx(expect, rel=1e-10)


def test_bad_likelihood_stays_finite_when_the_edge_dominates() -> None:
    model = tiny_mdp()
    e = model.edge_ids((0, 1))
    lik = CritiqueLikelihood(QSolver(model), e, np.array([False]), alpha=1e4)
    value = lik(model.reward(np.array([1.0, -1.0])))
    assert np.isfinite(value) and value < -100


def test_bad_critique_makes_the_critiqued_edge_less_rewarding() -> None:
    model = trellis_model()
    k = model.features.shape[1]
    path = dp_path(model, model.reward(np.zeros(k)))
    edges = model.edge_ids(path)
    bad = edges[2]
    good = np.ones(len(edges), dtype=bool)
    good[2] = False
    cfg = BirlCfg(chain_length=500, burn_in=100)
    result = policy_walk(model, edges, good, cfg, np.random.default_rng(0))

    def advantage(w: np.ndarray) -> float:
        Q, _ = QSolver(model).solve(model.reward(w))
        others = (model.src == model.src[bad]) & (np.arange(model.n_edges) != bad)
        return float(Q[bad] - Q[others].max())

    assert advantage(result.mean) < advantage(np.zeros(k)) - 0.03
    assert bad not in model.edge_ids(dp_path(model, model.reward(result.mean)))
    assert 0.05 < result.acceptance_rate < 0.95


def test_policy_walk_is_reproducible_and_fast() -> None:
    start, goal = np.full(8, -0.5), np.full(8, 0.5)
    model = make_model(make_graph(cfg=ExperienceCfg(waypoints=8), n_trajectories=10), start, goal)
    path = dp_path(model, model.reward(np.zeros(model.features.shape[1])))
    edges = model.edge_ids(path)
    good = np.arange(len(edges)) % 2 == 0
    cfg = BirlCfg()
    t0 = time.perf_counter()
    a = policy_walk(model, edges, good, cfg, np.random.default_rng(5))
    elapsed = time.perf_counter() - t0
    b = policy_walk(model, edges, good, cfg, np.random.default_rng(5))
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.map, b.map)
    kept = (cfg.chain_length - cfg.burn_in + cfg.thin - 1) // cfg.thin
    assert len(a.samples) == cfg.chains * kept
    assert np.all(np.abs(a.samples) <= cfg.bound + 1e-12)
    assert elapsed < 1.0, f"PolicyWalk took {elapsed:.2f} s on {model.n_nodes} nodes"


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="burn_in"):
        BirlCfg(chain_length=10, burn_in=10)


def test_batched_dp_and_likelihood_match_one_reward_at_a_time() -> None:
    model = trellis_model()
    solver = QSolver(model)
    rewards = np.random.default_rng(1).normal(size=(5, model.n_edges))
    Q, V = solver.solve(rewards)
    path = dp_path(model, rewards[0])
    edges = model.edge_ids(path)
    good = np.arange(len(edges)) % 3 != 1
    lik = CritiqueLikelihood(solver, edges, good, alpha=9.0)
    batched = lik(np.ascontiguousarray(rewards.T))
    for c, reward in enumerate(rewards):
        q, v = solver.solve(reward)
        np.testing.assert_allclose(Q[c], q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(V[c], v, rtol=0, atol=1e-12)
        assert batched[c] == pytest.approx(lik(reward), rel=1e-12)


def numpy_q_values(model: TaskModel, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q (E, C) and V (n, C) of edge-major rewards by numpy, one pass per source height (a
    reshaped maximum where the sources have equal widths, else a segmented one)."""
    src, dst = model.src, model.dst
    heights = model.height[src]
    V = np.zeros((model.n_nodes, reward.shape[1]))
    Q = np.empty_like(reward)
    for h in np.unique(heights):
        sl = slice(*np.flatnonzero(heights == h)[[0, -1]] + [0, 1])
        first = np.flatnonzero(np.concatenate([[True], src[sl][1:] != src[sl][:-1]]))
        widths = np.diff(np.append(first, sl.stop - sl.start))
        Q[sl] = reward[sl] + V[dst[sl]]
        nodes = src[sl][first]
        if np.all(widths == widths[0]):
            V[nodes] = Q[sl].reshape(len(nodes), widths[0], -1).max(axis=1)
        else:
            V[nodes] = np.maximum.reduceat(Q[sl], first, axis=0)
    return Q, V


@pytest.mark.parametrize("shape", ["trellis", "grid"])
def test_compiled_dp_equals_numpys_passes_bit_for_bit(shape: str) -> None:
    model = trellis_model() if shape == "trellis" else build_grid()[0]
    rng = np.random.default_rng(3)
    # generic rewards, ties (values on a coarse grid), a column with NaN and one with -inf
    reward = rng.normal(size=(model.n_edges, 8))
    reward[:, 1:] = np.round(reward[:, 1:], 1)
    reward[rng.random(model.n_edges) < 0.002, 2] = np.nan
    reward[rng.random(model.n_edges) < 0.05, 3] = -np.inf
    Q, V = QSolver(model).solve_edge_major(reward)
    Q_np, V_np = numpy_q_values(model, reward)
    np.testing.assert_array_equal(Q, Q_np)
    np.testing.assert_array_equal(V, V_np)
    assert np.isnan(V[:, 2]).any() and not np.isnan(V[:, 2]).all()
    q, v = QSolver(model).solve(reward[:, 0])
    np.testing.assert_array_equal(q, Q_np[:, 0])
    np.testing.assert_array_equal(v, V_np[:, 0])


def test_chains_run_side_by_side_pool_their_samples_and_are_reproducible() -> None:
    model = trellis_model()
    edges = model.edge_ids(dp_path(model, model.reward(np.zeros(model.features.shape[1]))))
    good = np.arange(len(edges)) % 2 == 0
    cfg = BirlCfg(chains=4, chain_length=200, burn_in=40, thin=8)
    a = policy_walk(model, edges, good, cfg, np.random.default_rng(2))
    b = policy_walk(model, edges, good, cfg, np.random.default_rng(2))
    np.testing.assert_array_equal(a.samples, b.samples)
    assert a.samples.shape == (4 * 20, model.features.shape[1])
    per_chain = a.samples.reshape(20, 4, -1)[-1]
    assert len({row.tobytes() for row in per_chain}) > 1, "the chains did not move apart"


def test_bad_labels_accumulate_and_good_ones_do_not_cancel_them() -> None:
    model = trellis_model()
    edges = model.edge_ids(dp_path(model, model.reward(np.zeros(model.features.shape[1]))))
    learner = BirlLearner(model, BirlCfg(chain_length=50, burn_in=10), bad_edge_penalty=5.0)
    rng = np.random.default_rng(0)
    for good in (False, True, False):
        learner.learn(edges[3:4], np.array([good]), rng)
    penalty = model.reward(learner.weights()) - learner.reward(rng)
    assert penalty[edges[3]] == pytest.approx(10.0)
    assert np.count_nonzero(penalty) == 1
