"""The TrajOpt subproblem: smoothness QP with l1-penalised rows, solved by PIQP multistage."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.trajopt.qp import PenaltyRows, TrajectoryQP, smoothness

T, DOF = 10, 3
START, GOAL = np.zeros(DOF), np.array([1.0, -1.0, 0.5])
WIDE = np.full((T - 1, DOF), 10.0)


def one_row(
    waypoints: tuple[int, int], coef: np.ndarray, lower: float, weight: float
) -> PenaltyRows:
    """A single row lower <= coef[0] . q_a + coef[1] . q_b + s with slack weight `weight`."""
    return PenaltyRows(
        waypoint=np.array([waypoints]),
        coef=coef[None],
        lower=np.array([lower]),
        upper=np.array([np.inf]),
        slack=np.array([0]),
        sign=np.array([1.0]),
        weight=np.array([weight]),
    )


def test_without_rows_the_straight_line_is_optimal() -> None:
    solution = TrajectoryQP(START, GOAL, T, []).solve(-WIDE, WIDE)
    assert solution.status == "PIQP_SOLVED"
    np.testing.assert_allclose(solution.trajectory, np.linspace(START, GOAL, T + 1), atol=1e-6)
    assert solution.model_merit == pytest.approx(np.sum((GOAL - START) ** 2) / T, rel=1e-6)


def test_heavy_row_holds_and_light_row_is_paid_for() -> None:
    coef = np.zeros((2, DOF))
    coef[0, 0] = 1.0  # q_5[0] >= 2, far off the straight line
    heavy = TrajectoryQP(START, GOAL, T, [one_row((5, -1), coef, 2.0, 1e3)]).solve(-WIDE, WIDE)
    assert heavy.trajectory[5, 0] == pytest.approx(2.0, abs=1e-5)
    light = TrajectoryQP(START, GOAL, T, [one_row((5, -1), coef, 2.0, 1e-3)]).solve(-WIDE, WIDE)
    assert light.trajectory[5, 0] == pytest.approx(0.5, abs=2e-3)
    expected = smoothness(light.trajectory) + 1e-3 * (2.0 - light.trajectory[5, 0])
    assert light.model_merit == pytest.approx(expected, rel=1e-6)


def test_rows_on_a_fixed_endpoint_and_the_trust_region_hold() -> None:
    coef = np.zeros((2, DOF))
    coef[0, 1], coef[1, 1] = -1.0, 1.0  # q_1[1] - q_0[1] >= 0.3, against the motion
    qp = TrajectoryQP(START, GOAL, T, [one_row((0, 1), coef, 0.3, 1e3)])
    solution = qp.solve(-WIDE, WIDE)
    assert solution.trajectory[1, 1] - START[1] == pytest.approx(0.3, abs=1e-5)
    box = np.full((T - 1, DOF), 0.05)
    tight = qp.solve(-box, box)
    assert np.abs(tight.trajectory[1:-1]).max() <= 0.05 + 1e-6


def step_rows(max_step: float, hard: bool, weight: float = 0.0) -> PenaltyRows:
    """|q_{t+1} - q_t| <= max_step per joint: hard two-sided rows, or the former pair of
    one-sided rows sharing one l1 slack per step."""
    t = np.repeat(np.arange(T), DOF)
    eye = np.tile(np.eye(DOF), (T, 1))
    coef = np.stack([-eye, eye], axis=1)
    n = T * DOF
    if hard:
        return PenaltyRows(
            np.stack([t, t + 1], 1),
            coef,
            np.full(n, -max_step),
            np.full(n, max_step),
            np.full(n, -1),
            np.ones(n),
            np.zeros(0),
            support=coef != 0,
        )
    both = np.concatenate
    return PenaltyRows(
        both([np.stack([t, t + 1], 1)] * 2),
        both([coef, coef]),
        both([np.full(n, -np.inf), np.full(n, -max_step)]),
        both([np.full(n, max_step), np.full(n, np.inf)]),
        both([t, t]),
        both([-np.ones(n), np.ones(n)]),
        np.full(T, weight),
    )


def test_hard_step_rows_keep_the_feasible_set_of_the_penalised_ones() -> None:
    """A row pulling q_5 far from the line: with the step bounds as hard rows the solution is
    the one the old l1 rows gave with a prohibitive weight, and no step exceeds the bound."""
    coef = np.zeros((2, DOF))
    coef[0, 0] = 1.0
    pull = one_row((5, -1), coef, 1.5, 1e3)
    hard = TrajectoryQP(START, GOAL, T, [pull, step_rows(0.25, hard=True)]).solve(-WIDE, WIDE)
    soft = TrajectoryQP(START, GOAL, T, [pull, step_rows(0.25, False, 1e5)]).solve(-WIDE, WIDE)
    np.testing.assert_allclose(hard.trajectory, soft.trajectory, atol=1e-5)
    assert np.abs(np.diff(hard.trajectory, axis=0)).max() <= 0.25 + 1e-6
    assert hard.trajectory[5, 0] == pytest.approx(1.25, abs=1e-5)  # five steps of 0.25 at most


def test_update_solves_as_a_fresh_qp_and_a_new_pattern_is_refused() -> None:
    coef = np.zeros((2, DOF))
    coef[0, 1], coef[1, 1] = 1.0, 1.0  # q_3[1] + q_4[1] >= lower
    first, second = one_row((3, 4), coef, 0.5, 1e3), one_row((3, 4), 2 * coef, -0.4, 1e2)
    qp = TrajectoryQP(START, GOAL, T, [first])
    qp.solve(-WIDE, WIDE)
    qp.update([second])
    updated = qp.solve(-WIDE, WIDE)
    fresh = TrajectoryQP(START, GOAL, T, [second]).solve(-WIDE, WIDE)
    np.testing.assert_allclose(updated.trajectory, fresh.trajectory, atol=1e-7)
    assert updated.model_merit == pytest.approx(fresh.model_merit, rel=1e-7)
    with pytest.raises(ValueError, match="pattern"):
        qp.update([one_row((2, 4), coef, 0.5, 1e3)])


def test_a_row_without_finite_bounds_is_disabled() -> None:
    coef = np.zeros((2, DOF))
    coef[0, 0] = 1.0
    free = PenaltyRows(
        np.array([[5, -1]]),
        coef[None],
        np.array([-np.inf]),
        np.array([np.inf]),
        np.array([0]),
        np.array([1.0]),
        np.array([1e3]),
    )
    qp = TrajectoryQP(START, GOAL, T, [free])
    qp.solve(-WIDE, WIDE)
    qp.update([free])  # PIQP 0.7 zeroes such rows itself and then solved updates wrongly
    solution = qp.solve(-WIDE, WIDE)
    np.testing.assert_allclose(solution.trajectory, np.linspace(START, GOAL, T + 1), atol=1e-6)
