"""What a constraint evaluation hands to the QP: the values at one trajectory, the hard step
rows, and the per-group choice of the entries of least slack that become rows."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from blind_engine.robot.kinematics import KinematicsBatch
from blind_engine.robot.self_collision import SelfContacts
from blind_engine.trajopt.qp import PenaltyRows


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Kinematics and constraint values at one trajectory."""

    #: kinematics at the checked configurations (M) and at the waypoints (T+1)
    batch: KinematicsBatch
    waypoints: KinematicsBatch
    #: configuration m interpolates waypoints seg[m] and seg[m] + 1 with weight alpha[m], (M,)
    seg: np.ndarray
    alpha: np.ndarray
    #: signed distance of each moving sphere to the map at each checked configuration, (M, S')
    env: np.ndarray
    env_grad: np.ndarray
    #: distance each moving sphere must keep at each configuration, (M, S')
    env_req: np.ndarray
    #: self contacts checked along segments: each key at the segment's first waypoint (config =
    #: segment) and at its second, (K,) each
    self_a: SelfContacts
    self_b: SelfContacts
    #: the segments' clearance bounds (K,), what they must reach (K,), and whether the bound
    #: allows for the relative motion (it does not within an endpoint's relaxation, where the
    #: motion may slide along at the endpoint's distance)
    self_clear: np.ndarray
    self_req: np.ndarray
    self_swept: np.ndarray
    #: violation sums (collision m, steps rad) and the largest violation
    collision_sum: float
    step_sum: float
    worst: float


def batch_fields(record: KinematicsBatch | SelfContacts) -> tuple[np.ndarray, ...]:
    """The arrays of a batch record, in field order, without copying them."""
    return tuple(getattr(record, f.name) for f in dataclasses.fields(record))


def step_rows(T: int, dof: int, ms: float) -> PenaltyRows:
    """-ms <= q_{t+1} - q_t <= ms per joint of `dof` over T steps, as hard rows."""
    t = np.repeat(np.arange(T), dof)
    eye = np.tile(np.eye(dof), (T, 1))
    n = T * dof
    coef = np.stack([-eye, eye], axis=1)
    return PenaltyRows(
        waypoint=np.stack([t, t + 1], 1),
        coef=coef,
        lower=np.full(n, -ms),
        upper=np.full(n, ms),
        slack=np.full(n, -1),
        sign=np.ones(n),
        weight=np.zeros(0),
        support=coef != 0,
    )


def largest(values: np.ndarray, count: int) -> np.ndarray:
    """The `count` largest entries of each row of values (n, m), or all of them if fewer."""
    if values.shape[1] <= count:
        return values
    return -np.partition(-values, count - 1, axis=1)[:, :count]


def least_slack(slack: np.ndarray, group: np.ndarray, count: int) -> np.ndarray:
    """Indices of the `count` entries with the least slack in each group (an integer key per
    entry), ordered by group and then slack."""
    order = np.lexsort((slack, group))
    return order[group_rank(group[order]) < count]


def group_rank(group: np.ndarray) -> np.ndarray:
    """Position of each entry among the entries of its group, for entries sorted by group."""
    first = np.ones(len(group), dtype=bool)
    first[1:] = group[1:] != group[:-1]
    start = np.maximum.accumulate(np.where(first, np.arange(len(group)), 0))
    return np.arange(len(group)) - start
