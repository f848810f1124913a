"""BIRL's PolicyWalk sampler (Ramachandran & Amir 2007) over the critique likelihood (Sec. V-B)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.learning.likelihood import CritiqueLikelihood, QSolver
from blind_engine.task.model import TaskModel


@dataclass(frozen=True)
class BirlCfg:
    """PolicyWalk on a grid of weights; the critique-learning work the paper builds on ([9])
    used alpha 100 and 10^4 steps of 0.05 on [-1, 1] with an exact oracle. Our chains are
    shorter: DP is exact and cheap, and each BLIND iteration warm-starts from the previous MAP."""

    #: rationality alpha of the critic in p_i ~ exp(alpha Q(s_i, a_i))
    alpha: float = 20.0
    #: proposals per run of the chain
    chain_length: int = 2000
    #: grid step delta of the weights
    step: float = 0.05
    #: proposals discarded before samples are kept
    burn_in: int = 400
    #: keep every thin-th state after burn-in
    thin: int = 4
    #: weights live in [-bound, bound]^k
    bound: float = 1.0

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and self.step > 0 and self.bound > 0):
            raise ValueError(f"alpha, step and bound must be positive, got {self}")
        if not (0 <= self.burn_in < self.chain_length and self.thin >= 1):
            raise ValueError(
                f"need 0 <= burn_in ({self.burn_in}) < chain_length ({self.chain_length}), "
                f"thin >= 1 ({self.thin})"
            )


@dataclass(frozen=True, eq=False)
class BirlResult:
    """Posterior summary of one PolicyWalk run (a chain always yields one: no success flag)."""

    #: labelled edges that say something about the reward (their source has several actions)
    informative: int
    #: posterior mean of the weights, shape (k,) (the reward used for guidance)
    mean: np.ndarray
    #: highest-posterior weights visited, shape (k,)
    map: np.ndarray
    #: kept samples, shape (s, k)
    samples: np.ndarray
    #: share of proposals accepted
    acceptance_rate: float


def policy_walk(
    model: TaskModel,
    edges: np.ndarray,
    good: np.ndarray,
    cfg: BirlCfg,
    rng: np.random.Generator,
    init: np.ndarray | None = None,
) -> BirlResult:
    """BIRL by PolicyWalk with a uniform prior on the grid delta * Z^k within [-bound, bound]^k.

    Each proposal moves one coordinate by +-delta and is accepted with probability
    min(1, exp(logpost' - logpost)); outside the box the prior is zero, so it is rejected.
    init (snapped to the grid) defaults to all zeros.
    """
    k = model.features.shape[1]
    solver = QSolver(model)
    loglik = CritiqueLikelihood(solver, edges, good, cfg.alpha)
    limit = int(np.floor(cfg.bound / cfg.step + 1e-9))
    m = np.zeros(k, dtype=np.int64) if init is None else np.rint(np.asarray(init) / cfg.step)
    m = np.clip(m.astype(np.int64), -limit, limit)
    reward = model.reward(m * cfg.step)
    lp = loglik(reward)
    best_m, best_lp = m.copy(), lp
    coords = rng.integers(k, size=cfg.chain_length)
    signs = rng.choice(np.array([-1, 1]), size=cfg.chain_length)
    log_u = np.log(rng.random(cfg.chain_length))
    samples, accepted = [], 0
    for t in range(cfg.chain_length):
        i, sgn = coords[t], signs[t]
        if abs(m[i] + sgn) <= limit:
            proposal = reward + (sgn * cfg.step) * model.features[:, i]
            lp_new = loglik(proposal)
            if log_u[t] < lp_new - lp:
                m[i] += sgn
                reward, lp = proposal, lp_new
                accepted += 1
                if lp > best_lp:
                    best_m, best_lp = m.copy(), lp
        if t >= cfg.burn_in and (t - cfg.burn_in) % cfg.thin == 0:
            samples.append(m * cfg.step)
    samples_arr = np.array(samples)
    return BirlResult(
        informative=len(loglik.edges),
        mean=samples_arr.mean(axis=0),
        map=best_m * cfg.step,
        samples=samples_arr,
        acceptance_rate=accepted / cfg.chain_length,
    )
