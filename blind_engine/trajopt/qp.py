"""The convex subproblem of TrajOpt: a sparse QP over waypoints with l1-penalised and hard rows.

Waypoints q_1..q_{T-1} are the variables (q_0 and q_T are fixed and eliminated). Each row
`lower <= a . q_a + b . q_b + sign * s <= upper` carries a slack s >= 0 whose weight enters the
cost linearly (Schulman et al.'s l1 penalty), or none (a hard row, such as a step bound). Every
penalised row is feasible; hard rows must be satisfiable together with the trust region.
Variables are ordered waypoint by waypoint with each row's slack stored next to its earliest
waypoint, the block-banded layout PIQP's `sparse_multistage` KKT solver needs (measured: 2 ms on
a TrajOpt-sized QP; slacks appended at the end make it ~500x slower).

The sparsity pattern (which waypoints and slacks each row touches) is fixed when the QP is
built; later linearisations only change values (`update`), so PIQP is set up once per solve and
then updated in place (PIQP 0.7's `update` keeps the pattern and requires the same number of
nonzeros).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp


@dataclass(frozen=True, eq=False)
class PenaltyRows:
    """K linear rows on up to two waypoints each, with l1 slacks (rows may share a slack) or hard.

    A row's pattern is its waypoints, its slack, the slack's sign and which coefficients of its
    used terms may be nonzero (`support`; default all). A row with no finite bound is disabled.
    """

    #: waypoint indices 0..T of the two terms, (K, 2); -1 marks an unused second term
    waypoint: np.ndarray
    #: coefficients of the two terms, (K, 2, dof)
    coef: np.ndarray
    #: row bounds (K,); -inf / +inf for one-sided rows
    lower: np.ndarray
    upper: np.ndarray
    #: which of this group's slacks the row uses, (K,) in 0..n-1; -1 for a hard row
    slack: np.ndarray
    #: sign of the slack in the row, (K,): +1 for rows bounded below, -1 for rows bounded above
    sign: np.ndarray
    #: penalty weight of each slack, (n,)
    weight: np.ndarray
    #: which coefficients are part of the pattern, (K, 2, dof) bool; None: all of used terms
    support: np.ndarray | None = None

    def pattern_support(self) -> np.ndarray:
        """The coefficients in the pattern, (K, 2, dof) bool: those of used terms in `support`."""
        used = np.broadcast_to((self.waypoint >= 0)[..., None], self.coef.shape)
        return used if self.support is None else used & self.support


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
    """The QP of one pattern of rows, set up in PIQP once; its values change with `update` (a
    new linearisation) and its trust region with each `solve`."""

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
        given, groups = groups, _with_empty(groups, dof)
        waypoint = np.concatenate([g.waypoint for g in groups]).reshape(-1, 2).astype(np.int64)
        slack, n_slacks = _stack_slacks(groups)
        sign = np.concatenate([g.sign for g in groups]).astype(float)
        self._pattern = [(g.waypoint.shape, g.weight.shape) for g in groups]
        self._given_support = [g.support for g in groups]
        self._keys = (waypoint.copy(), slack.copy(), sign.copy())
        n_rows = len(waypoint)
        if np.any((waypoint[:, 0] == waypoint[:, 1]) & (waypoint[:, 0] >= 0)):
            raise ValueError("a row's two terms must be on different waypoints")
        variable = (waypoint >= 1) & (waypoint <= nvar)
        # each slack lives in the block of the earliest variable waypoint of its rows (a slack
        # no variable reaches, in the last block)
        first = np.where(variable, waypoint, n_steps + 1).min(axis=1)
        first = np.where(first > nvar, nvar, first)
        block = np.full(n_slacks, nvar)
        used = slack >= 0
        if n_slacks:
            block[:] = n_steps + 1
            np.minimum.at(block, slack[used], first[used])
            block = np.where(block > nvar, nvar, block)
        order = np.lexsort((np.arange(n_slacks), block))
        per_block = np.bincount(block, minlength=nvar + 1)[1 : nvar + 1]
        start_of = np.concatenate([[0], np.cumsum(dof + per_block)])
        rank = np.arange(n_slacks) - np.concatenate([[0], np.cumsum(per_block)])[block[order] - 1]
        slack_col = np.empty(n_slacks, dtype=np.int64)
        slack_col[order] = start_of[block[order] - 1] + dof + rank
        self._q_cols = (start_of[:-1, None] + np.arange(dof)).reshape(-1)
        self._slack_cols = slack_col
        n = int(start_of[-1])
        self.n_variables, self.n_rows = n, n_rows

        # rows in the order of their earliest variable block, as the multistage solver expects
        row_block = first.copy()
        row_block[used] = block[slack[used]]
        row_order = np.argsort(row_block, kind="stable")
        position = np.empty_like(row_order)
        position[row_order] = np.arange(n_rows)
        self._row_order = row_order
        # structural entries of G: the variable terms' supported coefficients, then the slacks'
        support = np.concatenate([g.pattern_support() for g in groups]).reshape(-1, 2, dof)
        self._support = support & variable[..., None]
        k, term, d = np.nonzero(self._support)
        entry_rows = np.concatenate([position[k], position[np.flatnonzero(used)]])
        entry_cols = np.concatenate([start_of[waypoint[k, term] - 1] + d, slack_col[slack[used]]])
        csc = np.lexsort((entry_rows, entry_cols))
        self._csc = csc
        counts = np.bincount(entry_cols, minlength=n)
        self._G = sp.csc_matrix(
            (np.zeros(len(csc)), entry_rows[csc], np.concatenate([[0], np.cumsum(counts)])),
            shape=(n_rows, n),
        )
        self._fixed = ~variable & (waypoint >= 0)

        # smoothness sum ||q_{t+1} - q_t||^2 over variable blocks, upper triangle only
        diag = np.zeros(n)
        diag[self._q_cols] = 4.0
        pr, pc, pv = [np.arange(n)], [np.arange(n)], [diag]
        if nvar > 1:
            a, b = self._q_cols[:-dof], self._q_cols[dof:]
            pr.append(a)
            pc.append(b)
            pv.append(np.full(len(a), -2.0))
        self._P = sp.csc_matrix(
            (np.concatenate(pv), (np.concatenate(pr), np.concatenate(pc))), (n, n)
        )
        self._c = np.zeros(n)
        self._c[self._q_cols[:dof]] -= 2 * start
        self._c[self._q_cols[-dof:]] -= 2 * goal
        self._x_l = np.zeros(n)
        self._x_u = np.full(n, np.inf)
        solver = piqp.SparseSolver()
        solver.settings.kkt_solver = piqp.KKTSolver.sparse_multistage
        for key, value in (settings or {}).items():
            setattr(solver.settings, key, value)
        self._solver = solver
        self._set_up = False
        self.update(given)

    def update(self, groups: Sequence[PenaltyRows]) -> None:
        """New values (a new linearisation) for rows of the same pattern as the QP's."""
        groups = _with_empty(groups, self.dof)
        if [(g.waypoint.shape, g.weight.shape) for g in groups] != self._pattern:
            raise ValueError("the rows' pattern differs from the QP's: build a new TrajectoryQP")
        waypoint, slack, sign = self._keys
        same = [
            np.array_equal(np.concatenate([g.waypoint for g in groups]).reshape(-1, 2), waypoint),
            np.array_equal(_stack_slacks(groups)[0], slack),
            np.array_equal(np.concatenate([g.sign for g in groups]), sign),
        ]
        same.append(
            all(
                a is b or (a is not None and b is not None and np.array_equal(a, b))
                for a, b in zip(self._given_support, [g.support for g in groups], strict=True)
            )
        )
        if not all(same):
            raise ValueError(
                "the rows' waypoints, slacks, signs or support differ from the QP's pattern"
            )
        dof = self.dof
        coef = np.concatenate([g.coef for g in groups]).reshape(-1, 2, dof).astype(float)
        lower = np.concatenate([g.lower for g in groups]).astype(float)
        upper = np.concatenate([g.upper for g in groups]).astype(float)
        self._weight = np.concatenate([g.weight for g in groups]).astype(float)
        # a row without a finite bound becomes 0 >= -1: PIQP 0.7 zeroes such rows itself, but
        # its solutions after update() were then wrong (measured: 7e-2 off a fresh set-up)
        off = ~(np.isfinite(lower) | np.isfinite(upper))
        coef[off], lower[off] = 0.0, -1.0
        coef[~np.concatenate([g.pattern_support() for g in groups]).reshape(coef.shape)] = 0.0
        self._coef, self._lower, self._upper = coef, lower, upper
        # fixed endpoints move to the bounds
        ends = np.where(waypoint == self.n_steps, 1, 0)
        fixed_q = np.stack([self.start, self.goal])[ends]
        shift = np.einsum("ktd,ktd->k", np.where(self._fixed[..., None], coef, 0.0), fixed_q)
        order = self._row_order
        self._h_l, self._h_u = (lower - shift)[order], (upper - shift)[order]
        values = np.concatenate([coef[self._support], sign[slack >= 0]])
        self._G.data[:] = values[self._csc]
        self._c[self._slack_cols] = self._weight
        self._rows_changed = True

    def solve(self, q_lower: np.ndarray, q_upper: np.ndarray) -> QPSolution:
        """Solve with box bounds (T-1, dof) on the variable waypoints (the trust region)."""
        self._x_l[self._q_cols] = q_lower.reshape(-1)
        self._x_u[self._q_cols] = q_upper.reshape(-1)
        solver = self._solver
        if not self._set_up:
            solver.setup(
                self._P, self._c, None, None, self._G, self._h_l, self._h_u, self._x_l, self._x_u
            )
            self._set_up = True
        elif self._rows_changed:
            solver.update(
                c=self._c, G=self._G, h_l=self._h_l, h_u=self._h_u, x_l=self._x_l, x_u=self._x_u
            )
        else:
            solver.update(x_l=self._x_l, x_u=self._x_u)
        self._rows_changed = False
        status = solver.solve()
        x = solver.result.x
        traj = np.vstack([self.start, x[self._q_cols].reshape(-1, self.dof), self.goal])
        info = solver.result.info
        return QPSolution(traj, self.model_merit(traj), status.name, float(info.run_time))

    def model_merit(self, trajectory: np.ndarray) -> float:
        """The model's value at a trajectory with the smallest slacks it allows (not PIQP's
        slacks, which carry its tolerance times the penalty weights)."""
        waypoint, slack, sign = self._keys
        activity = np.einsum("ktd,ktd->k", self._coef, trajectory[np.maximum(waypoint, 0)])
        need = np.where(sign > 0, self._lower - activity, activity - self._upper)
        slacks = np.zeros(len(self._weight))
        used = slack >= 0
        np.maximum.at(slacks, slack[used], need[used])
        return smoothness(trajectory) + float(self._weight @ slacks)


def _with_empty(groups: Sequence[PenaltyRows], dof: int) -> list[PenaltyRows]:
    """The groups and an empty one, so that a QP may have no rows at all."""
    none = np.zeros(0)
    empty = PenaltyRows(
        none.reshape(0, 2).astype(int),
        none.reshape(0, 2, dof),
        none,
        none,
        none.astype(int),
        none,
        none,
    )
    return [*groups, empty]


def _stack_slacks(groups: Sequence[PenaltyRows]) -> tuple[np.ndarray, int]:
    """Every group's rows' slacks numbered across the groups (-1 for hard rows), and how many."""
    offsets = np.cumsum([0, *(len(g.weight) for g in groups)])
    slack = [np.where(g.slack >= 0, g.slack + o, -1) for g, o in zip(groups, offsets, strict=False)]
    return np.concatenate(slack).astype(np.int64), int(offsets[-1])


def smoothness(trajectory: np.ndarray) -> float:
    """Sum of squared joint steps, cost (1a) of the paper."""
    return float(np.sum(np.diff(trajectory, axis=0) ** 2))
