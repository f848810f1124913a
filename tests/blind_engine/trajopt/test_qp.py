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
