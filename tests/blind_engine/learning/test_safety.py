"""The segment likelihood: critiques move the probability of the critiqued region the right
way, the posterior does not depend on the sampler's seed, and guidance follows it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import expit, logit

from blind_engine.learning.safety import (
    SafetyCfg,
    SafetyPosterior,
    calibrate_occupancy,
    log1mexp,
)
from blind_engine.learning.segments import SegmentLearner, own_paths, seen_distance
from blind_engine.loop.guidance import best_paths, ranked_paths
from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import OCCUPIED, UNKNOWN, OccupancyGrid
from blind_engine.task.cells import CellCfg, fit_cells
from blind_engine.task.experience import ExperienceCfg
from tests.blind_engine.task_models import dp_path, make_graph, make_model, toy_cells


def line_body(qs: np.ndarray) -> np.ndarray:
    return np.asarray(qs)[:, None, :3]


CELLS = fit_cells(np.array([[0.0, 0, 0], [1.0, 1, 1]]), line_body, CellCfg(spacing=0.1, margin=0))


def across(y: float, z: float = 0.5) -> sp.csr_matrix:
    """Activations of a motion along x at height z and offset y."""
    return CELLS.motions(np.array([[0.1, y, z]]), np.array([[0.9, y, z]]))


def test_log1mexp_is_accurate_near_zero_and_far_below() -> None:
    x = np.array([-1e-8, -0.1, -0.69, -0.7, -5.0, -50.0])
    got = log1mexp(x)
    np.testing.assert_allclose(got[:5], np.log(-np.expm1(x[:5])), rtol=1e-12)
    assert got[5] == pytest.approx(-np.exp(-50.0), rel=1e-12), "log(1 - e^x) ~ -e^x far below"
    assert log1mexp(np.array([0.0]))[0] == -np.inf


def test_a_bad_critique_lowers_the_critiqued_region_only_and_good_ones_raise_theirs() -> None:
    post = SafetyPosterior(CELLS.n_features, occupied=0.02, cfg=SafetyCfg())
    prior = post.log_safe(sp.vstack([across(0.2), across(0.8)]).tocsr())
    post.add(across(0.2), np.array([False]))
    post.add(across(0.8), np.array([True]))
    post.update(np.random.default_rng(0))
    after = post.log_safe(sp.vstack([across(0.2), across(0.8), across(0.5)]).tocsr())
    assert after[0] < prior[0] - 1.0, "the bad motion's region became less likely safe"
    assert after[1] > prior[1], "the good motion's region became more likely safe"
    assert np.exp(after[0]) < 0.5 < np.exp(after[1])
    assert after[2] > after[0] + 0.5, "a motion 0.3 m away keeps most of its prior probability"


def test_the_prior_rate_makes_the_best_candidate_as_likely_good_as_asked() -> None:
    totals = sp.vstack([across(0.2), across(0.5, 0.9)]).tocsr()
    cfg = SafetyCfg(prior_success=0.4)
    post = SafetyPosterior(CELLS.n_features, calibrate_occupancy(totals, cfg), cfg)
    assert np.exp(post.log_safe(totals).max()) == pytest.approx(0.4, rel=1e-3)


def test_cells_near_what_the_camera_saw_are_a_priori_likelier_occupied() -> None:
    """With near_seen, prior log-odds fall with the distance to the nearest observed obstacle,
    and the best candidate is still as likely good as asked; a motion along the seen surface is
    less likely good than one as long a way from it."""
    totals = sp.vstack([across(0.2), across(0.5, 0.9)]).tocsr()
    seen = np.abs(CELLS.centres()[:, 2] - 0.5)  # a surface observed at z 0.5
    cfg = SafetyCfg(prior_success=0.4, near_seen=0.2)
    occupied = calibrate_occupancy(totals, cfg, relative=-seen / cfg.near_seen)
    # the odds fall by e every near_seen metres from the surface
    np.testing.assert_allclose(logit(occupied) - logit(occupied).max(), -seen / 0.2, atol=1e-9)
    post = SafetyPosterior(CELLS.n_features, occupied, cfg)
    log_safe = post.log_safe(totals)
    assert np.exp(log_safe.max()) == pytest.approx(0.4, rel=1e-3)
    assert log_safe[0] < log_safe[1], "the motion along the surface is the riskier"
    uniform = calibrate_occupancy(totals, SafetyCfg(prior_success=0.4))
    assert np.ptp(uniform) == 0, "without near_seen every cell has the same prior"


def test_what_rests_on_a_seen_surface_counts_as_near_it() -> None:
    """A cell above an observed floor is nearer to it, for the prior, by the support factor of
    its height; one beside an observed wall keeps its Euclidean distance; support 1 is the
    Euclidean distance everywhere. On the real distance field of a map with a floor and a wall."""
    states = np.full((60, 60, 60), UNKNOWN, dtype=np.uint8)
    states[:, :, :2] = OCCUPIED  # a floor: z 0 to 0.05
    states[:2, :, 30:] = OCCUPIED  # a wall standing off the floor: x 0 to 0.05, z 0.75 up
    field = DistanceField(OccupancyGrid(np.zeros(3), 0.025, states))
    above = np.array([[1.0, 0.75, 0.45]])  # 0.4 m over the floor, far from the wall
    beside = np.array([[0.45, 0.75, 1.2]])  # 0.4 m from the wall, 1.15 m over the floor
    points = np.vstack([above, beside])
    euclid = field.distance(points)
    np.testing.assert_allclose(euclid, [0.4, 0.4], atol=0.01)
    plain = seen_distance(field.distance, points, SafetyCfg(support=1.0))
    np.testing.assert_allclose(plain, euclid)
    rested = seen_distance(field.distance, points, SafetyCfg(support=2.0))
    np.testing.assert_allclose(rested, [0.2, 0.4], atol=0.01)
    with pytest.raises(ValueError, match="support >= 1"):
        SafetyCfg(support=0.5)


def toy_learner(seed: int, chains: int = 16) -> tuple[SegmentLearner, object]:
    graph = make_graph(4, ExperienceCfg(waypoints=6), n_trajectories=7)
    cells = toy_cells(graph)
    model = make_model(graph, np.full(8, -0.5), np.full(8, 0.5), cells)
    learner = SegmentLearner(model, cells, SafetyCfg(chains=chains), bad_edge_penalty=100.0)
    return learner, model


def test_batched_best_paths_are_the_dp_optimum_of_each_reward() -> None:
    _, model = toy_learner(0)
    rewards = np.random.default_rng(3).normal(size=(6, model.n_edges))
    assert best_paths(model, rewards) == [dp_path(model, r) for r in rewards]


def critique_first_path(learner: SegmentLearner, model) -> tuple[tuple[int, ...], np.ndarray]:
    """Label the first path's fourth segment bad, as a hidden obstacle there would. (After it
    the best next path leads the second by about 0.1 in log-probability; a critique that
    leaves two paths within the sampler's noise, about 0.01, may split the seeds.)"""
    path = ranked_paths(model, learner)[0].path
    configs = model.configs[list(path)]
    steps = 4
    s = np.linspace(0, 1, steps + 1)[:-1, None]
    trajectory = np.vstack(
        [*(a + s * (b - a) for a, b in itertools.pairwise(configs)), configs[-1:]]
    )
    segments = tuple((k * steps, (k + 1) * steps) for k in range(len(path) - 1))
    good = np.ones(len(path) - 1, dtype=bool)
    good[3] = False
    return path, (trajectory, segments, good)


def test_same_critiques_give_the_same_next_path_whatever_the_seed() -> None:
    nexts = []
    for seed in range(5):
        learner, model = toy_learner(0)
        path, (trajectory, segments, good) = critique_first_path(learner, model)
        rng = np.random.default_rng(seed)
        learner.learn(model.edge_ids(path), good, rng, trajectory, segments)
        nexts.append(ranked_paths(model, learner)[0].path)
    assert nexts.count(max(set(nexts), key=nexts.count)) >= 4, nexts
    bad_edges = set(model.edge_ids(path)[~good])
    assert not bad_edges & set(model.edge_ids(nexts[0])), "a segment told bad is not repeated"


def test_own_paths_follow_each_trajectory_from_start_to_goal() -> None:
    learner, model = toy_learner(0)
    totals = own_paths(model)
    assert totals.shape == (7, learner.body.n_features)
    path = ranked_paths(model, learner)[0].path
    assert totals.max() > 1.0, "a trajectory's segments add up their activations"
    assert len(path) == 8


def test_guidance_scores_every_trajectorys_own_path_exactly() -> None:
    """The per-sample search sums edges' log P(good), so its optimum need not be the likeliest
    path; every G_exp trajectory's own path is ranked too, and the top path is at least as
    likely good (plus fixed reward) as each of them."""
    learner, model = toy_learner(0)
    own = model.trajectory_paths()
    assert len(own) == 7 and all(len(p) == 8 and p[0] == model.start for p in own)
    ranked = ranked_paths(model, learner)
    assert set(own) <= {r.path for r in ranked}
    log_safe, fixed = learner.path_scores(own)
    assert ranked[0].score >= (log_safe + fixed).max() - 1e-12


def test_start_and_goal_configurations_are_known_free_before_any_critique() -> None:
    """The arm holds its start and goal, so their cells are exonerated as if by two good labels
    of motions that stay still; the prior rate still makes the best own path as likely good as
    asked."""
    learner, model = toy_learner(0)
    rest = learner.body.along(model.configs[[model.start, model.goal]][:, None, :])
    prior = expit(learner.posterior.prior_logit)
    bare = SafetyPosterior(learner.body.n_features, prior, SafetyCfg())
    assert np.all(learner.posterior.log_safe(rest) > bare.log_safe(rest))
    assert np.exp(learner.posterior.log_safe(own_paths(model)).max()) == pytest.approx(
        SafetyCfg().prior_success, rel=1e-3
    )
