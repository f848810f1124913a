"""BIRL's PolicyWalk sampler (Ramachandran & Amir 2007) over the critique likelihood (Sec. V-B),
with several chains run side by side: one batched DP serves every chain's proposal at once."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blind_engine.learning.likelihood import CritiqueLikelihood, QSolver
from blind_engine.task.model import TaskModel


@dataclass(frozen=True)
class BirlCfg:
    """PolicyWalk on a grid of weights; the critique-learning work the paper builds on ([9])
    used alpha 100 and 10^4 steps of 0.05 on [-1, 1] with an exact oracle. Our chains are
    shorter: DP is exact and cheap, and each BLIND iteration resumes every chain where it ended
    in the previous one, so 16 chains of 125 proposals (one batched DP per step) cover what one
    chain of 2000 did at a quarter of its time."""

    #: rationality alpha of the critic in p_i ~ exp(alpha Q(s_i, a_i))
    alpha: float = 20.0
    #: proposals per chain
    chain_length: int = 125
    #: grid step delta of the weights
    step: float = 0.05
    #: proposals of each chain discarded before samples are kept
    burn_in: int = 25
    #: keep every thin-th state of each chain after burn-in
    thin: int = 4
    #: weights live in [-bound, bound]^k
    bound: float = 1.0
    #: independent chains, run side by side (their samples are pooled)
    chains: int = 16

    def __post_init__(self) -> None:
        if not (self.alpha > 0 and self.step > 0 and self.bound > 0):
            raise ValueError(f"alpha, step and bound must be positive, got {self}")
        if not (0 <= self.burn_in < self.chain_length and self.thin >= 1 and self.chains >= 1):
            raise ValueError(
                f"need 0 <= burn_in ({self.burn_in}) < chain_length ({self.chain_length}), "
                f"thin >= 1 ({self.thin}), chains >= 1 ({self.chains})"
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
    #: kept samples of all chains, shape (s, k)
    samples: np.ndarray
    #: share of proposals accepted
    acceptance_rate: float
    #: each chain's last state, shape (chains, k) (where the next run's chains resume)
    final: np.ndarray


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
    cfg.chains chains step together, their rewards (chains, E) solved by one batched DP.
    init (k,) for every chain, or (chains, k), snapped to the grid, defaults to all zeros.
    """
    k, C, L = model.features.shape[1], cfg.chains, cfg.chain_length
    # feature columns as rows: a proposal gathers C of them contiguously
    columns = np.ascontiguousarray(model.features.T)
    loglik = CritiqueLikelihood(QSolver(model), edges, good, cfg.alpha)

    def evaluate(rewards: np.ndarray) -> np.ndarray:
        """(C,) log-likelihoods of edge-major rewards (E, C); one chain takes the 1-D DP."""
        return np.array([loglik(rewards[:, 0])]) if C == 1 else loglik(rewards)

    limit = int(np.floor(cfg.bound / cfg.step + 1e-9))
    start = np.zeros(k) if init is None else np.asarray(init, dtype=float) / cfg.step
    m = np.clip(np.rint(np.broadcast_to(start, (C, k))).astype(np.int64), -limit, limit)
    reward = np.stack([model.reward(row * cfg.step) for row in m], axis=1)
    lp = evaluate(reward)
    best_m, best_lp = m.copy(), lp.copy()
    coords = rng.integers(k, size=(L, C))
    signs = rng.choice(np.array([-1, 1]), size=(L, C))
    log_u = np.log(rng.random((L, C)))
    chains = np.arange(C)
    samples, accepted = [], 0
    for t in range(L):
        i, sgn = coords[t], signs[t]
        proposal = reward + columns[i].T * (sgn * cfg.step)
        lp_new = evaluate(proposal)
        take = (np.abs(m[chains, i] + sgn) <= limit) & (log_u[t] < lp_new - lp)
        if take.any():
            m[chains[take], i[take]] += sgn[take]
            np.copyto(reward, proposal, where=take[None, :])
            lp[take] = lp_new[take]
            accepted += int(take.sum())
            better = take & (lp > best_lp)
            best_m[better], best_lp[better] = m[better], lp[better]
        if t >= cfg.burn_in and (t - cfg.burn_in) % cfg.thin == 0:
            samples.append(m * cfg.step)
    samples_arr = np.concatenate(samples)
    return BirlResult(
        informative=len(loglik.edges),
        mean=samples_arr.mean(axis=0),
        map=best_m[np.argmax(best_lp)] * cfg.step,
        samples=samples_arr,
        acceptance_rate=accepted / (L * C),
        final=m * cfg.step,
    )
