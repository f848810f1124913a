"""Algorithm 1's loop with a real rule-based critic on a synthetic task model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from blind_engine.learning.birl import BirlCfg
from blind_engine.learning.learners import BirlLearner, PenaltyLearner, RandomLearner
from blind_engine.learning.safety import SafetyCfg
from blind_engine.learning.segments import SegmentLearner
from blind_engine.loop.config import BlindCfg
from blind_engine.loop.critique import Accept, Candidate, Critique
from blind_engine.loop.episode import BlindEpisode, Motion, path_length
from blind_engine.task.experience import ExperienceCfg
from blind_engine.task.model import TaskModel
from tests.blind_engine.task_models import make_graph, make_model, toy_cells, toy_ee

STEPS_PER_EDGE = 4


class NodeInterpolation:
    """Follows a path by straight joint-space motions between its nodes' configurations."""

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        qs = model.configs[list(path)]
        s = np.linspace(0.0, 1.0, STEPS_PER_EDGE + 1)[:-1, None]
        parts = [a + s * (b - a) for a, b in itertools.pairwise(qs)]
        trajectory = np.vstack([*parts, qs[-1:]])
        steps = tuple((k * STEPS_PER_EDGE, (k + 1) * STEPS_PER_EDGE) for k in range(len(path) - 1))
        return Motion(True, "interpolated", trajectory, steps, toy_ee(trajectory)[0], ())


class BoxCritic:
    """Bad where the end effector enters an axis-aligned box; accepts a safe candidate."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower, self.upper = lower, upper
        self.reviews = 0

    def review(self, candidate: Candidate) -> Accept | Critique:
        self.reviews += 1
        inside = np.all(
            (candidate.ee_positions >= self.lower) & (candidate.ee_positions <= self.upper), axis=1
        )
        labels = tuple(not inside[a : b + 1].any() for a, b in candidate.segment_steps)
        return Accept() if all(labels) else Critique(labels)


def problem() -> TaskModel:
    graph = make_graph(4, ExperienceCfg(waypoints=6), n_trajectories=7)
    return make_model(graph, np.full(8, -0.5), np.full(8, 0.5), toy_cells(graph))


def segment_learner(model: TaskModel) -> SegmentLearner:
    """BLIND's learner under the segment likelihood on the toy model's cells."""
    graph = make_graph(4, ExperienceCfg(waypoints=6), n_trajectories=7)
    return SegmentLearner(model, toy_cells(graph), SafetyCfg(), bad_edge_penalty=100.0)


def first_path_box(model: TaskModel) -> tuple[np.ndarray, np.ndarray]:
    """A small box around the middle of the first guidance path's end-effector route."""
    episode = BlindEpisode(
        model, NodeInterpolation(), PenaltyLearner(model, 1.0), BlindCfg(), np.random.default_rng(0)
    )
    mid = episode.propose().ee_positions[12]
    return mid - 0.06, mid + 0.06


@pytest.mark.parametrize("learner_name", ["birl", "penalty", "segment"])
def test_loop_learns_to_avoid_the_box_and_is_accepted(learner_name: str) -> None:
    model = problem()
    lower, upper = first_path_box(model)
    learners = {
        "birl": lambda: BirlLearner(model, BirlCfg(chain_length=1000, burn_in=200)),
        "penalty": lambda: PenaltyLearner(model, 1.0),
        "segment": lambda: segment_learner(model),
    }
    learner = learners[learner_name]()
    critic = BoxCritic(lower, upper)
    cfg = BlindCfg(budget=20)
    result = BlindEpisode(model, NodeInterpolation(), learner, cfg, np.random.default_rng(1)).run(
        critic
    )
    assert result.success, result.status
    assert 2 <= result.teaching_effort == critic.reviews == len(result.records) <= cfg.budget
    assert result.records[0].labels is not None and not all(result.records[0].labels)
    assert result.records[-1].labels is None
    assert result.path_length == pytest.approx(path_length(result.trajectory))
    inside = np.all(
        (toy_ee(result.trajectory)[0] >= lower) & (toy_ee(result.trajectory)[0] <= upper), axis=1
    )
    assert not inside.any()
    if learner_name == "birl":
        assert result.records[1].weights is not None and np.any(result.records[1].weights != 0)
    if learner_name != "penalty":
        assert result.records[0].learning_time > 0


def test_loop_stops_at_the_budget_with_failure() -> None:
    model = problem()
    everywhere = BoxCritic(np.full(3, -10.0), np.full(3, 10.0))
    cfg = BlindCfg(budget=3, birl=BirlCfg(chain_length=300, burn_in=100))
    episode = BlindEpisode(
        model, NodeInterpolation(), RandomLearner(model, 1.0), cfg, np.random.default_rng(2)
    )
    result = episode.run(everywhere)
    assert not result.success and result.trajectory is None and result.path_length is None
    assert result.teaching_effort == 3 == everywhere.reviews
    assert "budget of 3" in result.status
    with pytest.raises(RuntimeError, match="propose"):
        episode.propose()


def test_wrong_number_of_labels_is_rejected() -> None:
    model = problem()
    episode = BlindEpisode(
        model, NodeInterpolation(), PenaltyLearner(model, 1.0), BlindCfg(), np.random.default_rng(0)
    )
    candidate = episode.propose()
    with pytest.raises(ValueError, match="labels for a candidate with"):
        episode.tell(Critique((True,) * (candidate.n_segments + 1)))


class RecordingInterpolation(NodeInterpolation):
    """NodeInterpolation that remembers the guidance paths it followed."""

    def __init__(self) -> None:
        self.paths: list[tuple[int, ...]] = []

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        self.paths.append(path)
        return super().follow(model, path, rng)


class DeadEndCritic:
    """Bad on every way out of the third node of the first path (a dead end behind good
    segments); accepts any other path."""

    def __init__(self, follower: RecordingInterpolation) -> None:
        self.follower = follower

    def review(self, candidate: Candidate) -> Accept | Critique:
        dead_end = self.follower.paths[0][2]
        labels = tuple(a != dead_end for a in self.follower.paths[-1][:-1])
        return Accept() if all(labels) else Critique(labels)


@pytest.mark.parametrize("likelihood", ["paper", "segment"])
def test_blind_leaves_a_dead_end_and_never_repeats_a_bad_edge(likelihood: str) -> None:
    model = problem()
    cfg = BlindCfg(budget=20, birl=BirlCfg(chain_length=400, burn_in=100))
    follower = RecordingInterpolation()
    learner = (
        BirlLearner(model, cfg.birl, bad_edge_penalty=cfg.bad_edge_penalty)
        if likelihood == "paper"
        else segment_learner(model)
    )
    episode = BlindEpisode(model, follower, learner, cfg, np.random.default_rng(3))
    result = episode.run(DeadEndCritic(follower))
    repeats, bad_edges = 0, set()
    for record in result.records:
        edges = list(itertools.pairwise(record.path))
        repeats += bool(set(edges) & bad_edges)
        if record.labels is not None:
            bad_edges |= {e for e, good in zip(edges, record.labels, strict=True) if not good}
    assert result.success, result.status
    assert repeats == 0
    assert follower.paths[0][2] not in result.records[-1].path
