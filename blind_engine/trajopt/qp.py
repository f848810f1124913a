"""The convex subproblem of TrajOpt: a sparse QP over waypoints with l1-penalised linear rows.

Waypoints q_1..q_{T-1} are the variables (q_0 and q_T are fixed and eliminated). Each row
`lower <= a . q_a + b . q_b + sign * s <= upper` carries a slack s >= 0 whose weight enters the
cost linearly (Schulman et al.'s l1 penalty), so every subproblem is feasible. Variables are
ordered waypoint by waypoint with each row's slack stored next to its earliest waypoint, the
block-banded layout PIQP's `sparse_multistage` KKT solver needs (measured: 2 ms on a
TrajOpt-sized QP; slacks appended at the end make it ~500x slower).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp


@dataclass(frozen=True, eq=False)
class PenaltyRows:
    """K linear rows on up to two waypoints each, with l1 slacks (rows may share a slack)."""

    #: waypoint indices 0..T of the two terms, (K, 2); -1 marks an unused second term
    waypoint: np.ndarray
    #: coefficients of the two terms, (K, 2, dof)
    coef: np.ndarray
    #: row bounds (K,); -inf / +inf for one-sided rows
    lower: np.ndarray
    upper: np.ndarray
    #: which of this group's slacks the row uses, (K,) in 0..n-1 (unused slacks are dropped)
    slack: np.ndarray
    #: sign of the slack in the row, (K,): +1 for rows bounded below, -1 for rows bounded above
    sign: np.ndarray
    #: penalty weight of each slack, (n,)
    weight: np.ndarray


@dataclass(frozen=True, eq=False)
class QPSolution:
    """A solved subproblem: the new trajectory and the value of its model."""

    #: trajectory (T+1, dof) with the fixed endpoints
    trajectory: np.ndarray
    #: model merit: exact smoothness cost plus weighted slacks
    model_merit: float
    #: PIQP's status name
    status: str
    #: PIQP's own run time, seconds
    run_time: float


class TrajectoryQP:
    """One linearisation's QP, set up once; solved again for each trust-region size."""

    def __init__(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        n_steps: int,
        groups: Sequence[PenaltyRows],
        settings: dict[str, float | int] | None = None,
    ) -> None:
        dof = len(start)
        self.start, self.goal, self.n_steps, self.dof = start, goal, n_steps, dof
        nvar = n_steps - 1
        none = np.zeros(0)
        groups = [
            *groups,
            PenaltyRows(
                none.reshape(0, 2).astype(int),
                none.reshape(0, 2, dof),
                none,
                none,
                none.astype(int),
                none,
                none,
            ),
        ]
        waypoint = np.concatenate([g.waypoint for g in groups])
        coef = np.concatenate([g.coef for g in groups])
        lower = np.concatenate([g.lower for g in groups]).astype(float)
        upper = np.concatenate([g.upper for g in groups]).astype(float)
        offsets = np.cumsum([0] + [len(g.weight) for g in groups])
        slack = np.concatenate([g.slack + o for g, o in zip(groups, offsets, strict=False)])
        sign = np.concatenate([g.sign for g in groups]).astype(float)
        weight = np.concatenate([g.weight for g in groups]).astype(float)
        used, slack = np.unique(slack, return_inverse=True)  # slacks no row uses are dropped
        weight = weight[used]
        # fixed endpoints move to the bounds
        for fixed, q in ((0, start), (n_steps, goal)):
            hit = waypoint == fixed
            shift = np.einsum("kd,d->k", np.where(hit[..., None], coef, 0.0).sum(axis=1), q)
            lower, upper = lower - shift, upper - shift
            waypoint = np.where(hit, -1, waypoint)
        variable = (waypoint >= 1) & (waypoint <= nvar)
        # each slack lives in the block of the earliest variable waypoint of its rows
        first = np.where(variable, waypoint, n_steps + 1).min(axis=1)
        first = np.where(first > nvar, nvar, first)
        block = np.full(len(weight), n_steps + 1)
        np.minimum.at(block, slack, first)
        order = np.lexsort((np.arange(len(weight)), block))
        per_block = np.bincount(block, minlength=nvar + 1)[1 : nvar + 1]
        start_of = np.concatenate([[0], np.cumsum(dof + per_block)])
        slack_col = np.empty(len(weight), dtype=np.int64)
        rank = (
            np.arange(len(weight)) - np.concatenate([[0], np.cumsum(per_block)])[block[order] - 1]
        )
        slack_col[order] = start_of[block[order] - 1] + dof + rank
        self._q_cols = (start_of[:-1, None] + np.arange(dof)).reshape(-1)
        self._slack_cols = slack_col
        self._weight = weight
        n = int(start_of[-1])
        self.n_variables, self.n_rows = n, len(lower)

        rows_q, cols_q, vals_q = [], [], []
        k = np.arange(len(lower))
        for term in range(2):
            use = variable[:, term]
            w = waypoint[use, term]
            rows_q.append(np.repeat(k[use], dof))
            cols_q.append((start_of[w - 1, None] + np.arange(dof)).reshape(-1))
            vals_q.append(coef[use, term].reshape(-1))
        # rows in the order of their slacks' blocks, as the multistage factorisation expects
        row_order = np.argsort(slack_col[slack], kind="stable")
        position = np.empty_like(row_order)
        position[row_order] = k
        rows = position[np.concatenate([*rows_q, k])]
        cols = np.concatenate([*cols_q, slack_col[slack]])
        vals = np.concatenate([*vals_q, sign])
        G = sp.csc_matrix((vals, (rows, cols)), shape=(len(lower), n))
        lower, upper = lower[row_order], upper[row_order]
        #: the rows without their slacks, and each row's slack, for the exact model value
        n_q = len(np.concatenate(rows_q))
        self._rows_q = sp.csr_matrix((vals[:n_q], (rows[:n_q], cols[:n_q])), shape=(len(k), n))
        self._row_slack, self._row_sign = slack[row_order], sign[row_order]
        self._row_bounds = (lower, upper)

        # smoothness sum ||q_{t+1} - q_t||^2 over variable blocks, upper triangle only
        diag = np.zeros(n)
        diag[self._q_cols] = 4.0
        pr = [np.arange(n)]
        pc = [np.arange(n)]
        pv = [diag]
        if nvar > 1:
            a = self._q_cols[:-dof]
            b = self._q_cols[dof:]
            pr.append(a)
            pc.append(b)
            pv.append(np.full(len(a), -2.0))
        P = sp.csc_matrix((np.concatenate(pv), (np.concatenate(pr), np.concatenate(pc))), (n, n))
        c = np.zeros(n)
        c[slack_col] = weight
        c[self._q_cols[:dof]] -= 2 * start
        c[self._q_cols[-dof:]] -= 2 * goal
        self._x_l = np.zeros(n)
        self._x_u = np.full(n, np.inf)
        self._problem = (P, c, G, lower, upper)
        solver = piqp.SparseSolver()
        solver.settings.kkt_solver = piqp.KKTSolver.sparse_multistage
        for key, value in (settings or {}).items():
            setattr(solver.settings, key, value)
        self._solver = solver
        self._fresh = True

    def solve(self, q_lower: np.ndarray, q_upper: np.ndarray) -> QPSolution:
        """Solve with box bounds (T-1, dof) on the variable waypoints (the trust region)."""
        self._x_l[self._q_cols] = q_lower.reshape(-1)
        self._x_u[self._q_cols] = q_upper.reshape(-1)
        if self._fresh:
            P, c, G, lower, upper = self._problem
            self._solver.setup(P, c, None, None, G, lower, upper, self._x_l, self._x_u)
        else:
            self._solver.update(x_l=self._x_l, x_u=self._x_u)
        self._fresh = False
        status = self._solver.solve()
        x = self._solver.result.x
        traj = np.vstack([self.start, x[self._q_cols].reshape(-1, self.dof), self.goal])
        # the model's value at x with the smallest slacks x allows (not PIQP's slacks, which
        # carry its tolerance times the penalty weights)
        activity = self._rows_q @ x
        lower, upper = self._row_bounds
        need = np.where(self._row_sign > 0, lower - activity, activity - upper)
        slacks = np.zeros(len(self._weight))
        np.maximum.at(slacks, self._row_slack, need)
        merit = smoothness(traj) + float(self._weight @ slacks)
        info = self._solver.result.info
        return QPSolution(traj, merit, status.name, float(info.run_time))


def smoothness(trajectory: np.ndarray) -> float:
    """Sum of squared joint steps, cost (1a) of the paper."""
    return float(np.sum(np.diff(trajectory, axis=0) ** 2))
