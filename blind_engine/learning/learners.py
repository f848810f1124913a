"""Reward learners of Algorithm 1, line 11: BIRL (BLIND), constant penalties (PBLIND), random
weights (RBLIND)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from blind_engine.learning.birl import BirlCfg, BirlResult, policy_walk
from blind_engine.task.model import TaskModel


class RewardLearner(Protocol):
    """Turns critiques into edge rewards for the guidance search (Algorithm 1, line 11)."""

    def reward(self, rng: np.random.Generator) -> np.ndarray:
        """Edge rewards (E,) for this iteration's guidance search."""
        ...

    def weights(self) -> np.ndarray | None:
        """The weights behind the last reward, (k,), or None if it has none."""
        ...

    def learn(
        self,
        edges: np.ndarray,
        good: np.ndarray,
        rng: np.random.Generator,
        trajectory: np.ndarray | None = None,
        segment_steps: tuple[tuple[int, int], ...] = (),
    ) -> None:
        """Take in the labels of the critiqued edges (all critiques so far are kept), and the
        candidate's trajectory (T+1, 8) with its segments, one per edge."""
        ...


class BirlLearner:
    """BLIND's learner: PolicyWalk over all critiques so far, each chain resumed where it ended.

    The guidance reward is w . phi at the BIRL estimate minus bad_edge_penalty for every bad
    label an edge got, never cancelled by good ones (BlindCfg.bad_edge_penalty); the likelihood
    is the paper's.
    """

    def __init__(
        self, model: TaskModel, cfg: BirlCfg, estimate: str = "mean", bad_edge_penalty: float = 0.0
    ) -> None:
        self.model, self.cfg, self.estimate = model, cfg, estimate
        self.bad_edge_penalty = bad_edge_penalty
        self._w = np.zeros(model.features.shape[1])
        self._edges: list[int] = []
        self._good: list[bool] = []
        self._bad = np.zeros(model.n_edges)
        self.last: BirlResult | None = None

    def reward(self, rng: np.random.Generator) -> np.ndarray:
        """w . phi at the current estimate (all zeros before the first critique), minus the
        penalties of the bad labels."""
        return self.model.reward(self._w) - self.bad_edge_penalty * self._bad

    def weights(self) -> np.ndarray:
        """The current estimate, (k,)."""
        return self._w.copy()

    def learn(
        self,
        edges: np.ndarray,
        good: np.ndarray,
        rng: np.random.Generator,
        trajectory: np.ndarray | None = None,
        segment_steps: tuple[tuple[int, int], ...] = (),
    ) -> None:
        """Add the labels and rerun PolicyWalk (the paper's likelihood sees edges only)."""
        self._edges += [int(e) for e in edges]
        self._good += [bool(g) for g in good]
        np.add.at(self._bad, np.asarray(edges)[~np.asarray(good, dtype=bool)], 1.0)
        init = None if self.last is None else self.last.final
        self.last = policy_walk(
            self.model, np.array(self._edges), np.array(self._good), self.cfg, rng, init
        )
        self._w = self.last.mean if self.estimate == "mean" else self.last.map


class PenaltyLearner:
    """PBLIND: an edge loses a constant reward each time it is critiqued bad; no BIRL."""

    def __init__(self, model: TaskModel, penalty: float) -> None:
        self.model, self.penalty = model, penalty
        self._bad = np.zeros(model.n_edges)

    def reward(self, rng: np.random.Generator) -> np.ndarray:
        """The length term minus the accumulated penalties."""
        return self.model.reward(np.zeros(self.model.features.shape[1])) - self._bad

    def weights(self) -> None:
        """PBLIND has no feature weights."""
        return None

    def learn(
        self,
        edges: np.ndarray,
        good: np.ndarray,
        rng: np.random.Generator,
        trajectory: np.ndarray | None = None,
        segment_steps: tuple[tuple[int, int], ...] = (),
    ) -> None:
        """Penalise the edges labelled bad."""
        np.add.at(self._bad, np.asarray(edges)[~np.asarray(good, dtype=bool)], self.penalty)


class RandomLearner:
    """RBLIND: fresh uniform weights in [-bound, bound]^k every iteration; critiques are ignored."""

    def __init__(self, model: TaskModel, bound: float) -> None:
        self.model, self.bound = model, bound
        self._w = np.zeros(model.features.shape[1])

    def reward(self, rng: np.random.Generator) -> np.ndarray:
        """w . phi for newly drawn w."""
        self._w = rng.uniform(-self.bound, self.bound, size=self._w.shape)
        return self.model.reward(self._w)

    def weights(self) -> np.ndarray:
        """The weights drawn last, (k,)."""
        return self._w.copy()

    def learn(
        self,
        edges: np.ndarray,
        good: np.ndarray,
        rng: np.random.Generator,
        trajectory: np.ndarray | None = None,
        segment_steps: tuple[tuple[int, int], ...] = (),
    ) -> None:
        """Nothing is learned."""
