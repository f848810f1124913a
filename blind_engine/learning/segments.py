"""BLIND's reward learner under the segment likelihood (`blind_engine.learning.safety`).

Every labelled segment enters with the cell activations of the motion the critic saw (not of
the guidance edge it was meant to follow), so a segment that Guided TrajOpt bent elsewhere
teaches about where it went. Guidance then ranks paths of the task model by their posterior
probability that every segment is good, estimated from the posterior samples
(`blind_engine.loop.guidance.ranked_paths`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from blind_engine.learning.safety import SafetyCfg, SafetyPosterior, calibrate_occupancy
from blind_engine.task.cells import BodyCells, resample
from blind_engine.task.model import TaskModel

#: drops looked at by `seen_distance`, metres: 0 to 0.8 in steps of 0.05 (at support 2 the
#: deepest costs 0.4 m, where the default near_seen's prior has fallen by e^6.7)
DROPS: np.ndarray = np.arange(17) * 0.05


class SegmentLearner:
    """Posterior over cell occupancy from all critiques so far; rewards are log P(segment good).

    Besides the posterior, each bad label costs its guidance edge bad_edge_penalty (in the same
    log-probability units, never cancelled by good labels), so a path known bad is not proposed
    again while another one scores as well.
    """

    def __init__(
        self,
        model: TaskModel,
        cells: BodyCells,
        cfg: SafetyCfg,
        bad_edge_penalty: float,
        seen: np.ndarray | None = None,
    ) -> None:
        """seen: each cell centre's distance (K,) to the observed map, metres, for cfg.near_seen
        (`seen_distance`; None: the same prior in every cell)."""
        if model.cells is None:
            raise ValueError("the segment likelihood needs a task model with cell activations")
        self.model, self.body, self.cfg, self.penalty = model, cells, cfg, bad_edge_penalty
        self._bad = np.zeros(model.n_edges)
        # the arm holds its start and goal configurations, so no hidden obstacle is where they
        # put it: two good labels of motions that stay still, before any critique
        rest = cells.along(model.configs[[model.start, model.goal]][:, None, :])
        known_free = np.asarray(rest.sum(axis=0)).ravel()
        relative = None
        if cfg.near_seen > 0 and seen is not None:
            relative = -np.maximum(np.asarray(seen, dtype=float), 0.0) / cfg.near_seen
        occupied = calibrate_occupancy(own_paths(model), cfg, known_free, relative)
        self.posterior = SafetyPosterior(cells.n_features, occupied, cfg)
        self.posterior.add(rest, np.ones(2, dtype=bool))

    def reward(self, rng: np.random.Generator) -> np.ndarray:
        """Edge rewards (E,): the posterior's mean log P(good) plus the fixed costs."""
        return self.sample_rewards().mean(axis=0)

    def log_good(self) -> np.ndarray:
        """The posterior mean of each edge's log P(good), (E,) (the learned reward alone)."""
        return self.posterior.sample_log_safe(self.model.cells).mean(axis=0)

    def weights(self) -> None:
        """The cells are too many to record per iteration (see `blamed`)."""
        return None

    def learn(
        self,
        edges: np.ndarray,
        good: np.ndarray,
        rng: np.random.Generator,
        trajectory: np.ndarray | None = None,
        segment_steps: tuple[tuple[int, int], ...] = (),
    ) -> None:
        """Add the labels of the candidate's segments (its trajectory (T+1, 8) cut at
        segment_steps, one per guidance edge) and update the posterior."""
        if trajectory is None:
            raise ValueError("the segment likelihood learns from the candidate's trajectory")
        good = np.asarray(good, dtype=bool)
        self.posterior.add(self.segment_cells(trajectory, segment_steps), good)
        np.add.at(self._bad, np.asarray(edges)[~good], 1.0)
        self.posterior.update(rng)

    @property
    def blamed(self) -> int:
        """Cells the posterior samples (touched by a bad segment)."""
        return len(self.posterior.blamed)

    def segment_cells(
        self, trajectory: np.ndarray, segment_steps: tuple[tuple[int, int], ...]
    ) -> sp.csr_matrix:
        """Cell activations (segments, K) of a trajectory's segments."""
        return self.body.along(resample(trajectory, segment_steps, self.body.cfg.samples))

    def fixed(self) -> np.ndarray:
        """What every posterior sample adds to each edge (E,): fixed costs and bad-label costs."""
        return self.model.fixed_reward - self.penalty * self._bad

    def sample_rewards(self) -> np.ndarray:
        """Edge rewards (S, E) under each posterior sample (log P(good) plus `fixed`)."""
        return self.posterior.sample_log_safe(self.model.cells) + self.fixed()[None]

    def path_scores(self, paths: list[tuple[int, ...]]) -> tuple[np.ndarray, np.ndarray]:
        """Per path: log P(every segment good) under the posterior, and its fixed reward."""
        rows, cols = [], []
        for p, path in enumerate(paths):
            edges = self.model.edge_ids(path)
            rows.append(np.full(len(edges), p))
            cols.append(edges)
        pick = sp.csr_matrix(
            (np.ones(sum(map(len, cols))), (np.concatenate(rows), np.concatenate(cols))),
            shape=(len(paths), self.model.n_edges),
        )
        return self.posterior.log_safe(pick @ self.model.cells), pick @ self.fixed()

    def motion_score(
        self, trajectory: np.ndarray, segment_steps: tuple[tuple[int, int], ...]
    ) -> float:
        """log P(every segment good) of a motion as it was planned."""
        cells = self.segment_cells(trajectory, segment_steps)
        return float(self.posterior.log_safe(sp.csr_matrix(cells.sum(axis=0)))[0])

    def point_scores(self, points: np.ndarray) -> np.ndarray:
        """log P(good) (n,) of a body point resting at each of points (n, 3): where the posterior
        expects hidden obstacles."""
        cells = self.body.activate(np.asarray(points, dtype=float)[:, None, :])
        return self.posterior.log_safe(cells)

    def likely_occupied(self, threshold: float) -> np.ndarray:
        """Centres (n, 3) of the cells occupied in at least `threshold` of the posterior, i.e.
        where the critiques say a hidden obstacle probably is."""
        post = self.posterior
        blamed = (
            post.blamed[(post.samples < 0).mean(axis=0) >= threshold] if len(post.blamed) else []
        )
        others = np.flatnonzero(post.occupancy() >= threshold)
        return self.body.centres()[np.union1d(blamed, others).astype(np.int64)]

    def rebase(self, model: TaskModel) -> None:
        """Carry the learned state over to a grown task model (the old one's graph nodes keep
        their indices; start and goal move to the new model's)."""
        old = self.model
        if model.cells is None:
            raise ValueError("the segment likelihood needs a task model with cell activations")
        nodes = np.arange(old.n_nodes)
        nodes[old.start], nodes[old.goal] = model.start, model.goal
        bad = np.zeros(model.n_edges)
        labelled = np.flatnonzero(self._bad)
        if len(labelled):
            moved = model.edge_index(nodes[old.src[labelled]], nodes[old.dst[labelled]])
            bad[moved] = self._bad[labelled]
        self.model, self._bad = model, bad


def own_paths(model: TaskModel) -> sp.csr_matrix:
    """Summed cell activations (M, K) of each G_exp trajectory's own path
    (`TaskModel.trajectory_paths`)."""
    rows = [np.asarray(model.cells[model.edge_ids(p)].sum(0)) for p in model.trajectory_paths()]
    return sp.csr_matrix(np.vstack(rows))


def seen_distance(
    distance: Callable[[np.ndarray], np.ndarray], points: np.ndarray, cfg: SafetyCfg
) -> np.ndarray:
    """Each point's distance (n,) to the observed map for near_seen's prior: the shortest way
    that first drops straight down by h (counted as h / cfg.support) and then goes straight to
    an occupied voxel, over the drops of DROPS; `distance` is the map's field."""
    points = np.asarray(points, dtype=float)
    down = DROPS[:, None, None] * np.array([0.0, 0.0, 1.0])
    way = distance((points[None] - down).reshape(-1, 3)).reshape(len(DROPS), len(points))
    return (way + DROPS[:, None] / cfg.support).min(axis=0)
