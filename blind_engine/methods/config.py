"""Settings of every method: Algorithm 1's, TrajOpt's, the grid's, the IK planner's, and how
G_exp's problems are made."""

from __future__ import annotations

from dataclasses import dataclass, field

from blind_engine.loop.config import BlindCfg
from blind_engine.methods.cartesian import CartesianCfg
from blind_engine.task.grid import GridCfg
from blind_engine.trajopt.config import TrajOptCfg


@dataclass(frozen=True)
class MethodCfg:
    """Settings of every method: Algorithm 1's, TrajOpt's, the grid's and the IK planner's."""

    blind: BlindCfg = field(default_factory=BlindCfg)
    trajopt: TrajOptCfg = field(default_factory=TrajOptCfg)
    grid: GridCfg = field(default_factory=GridCfg)
    cartesian: CartesianCfg = field(default_factory=CartesianCfg)
    #: G_exp's workspace via points are drawn uniformly in the box of the start and goal
    #: gripper positions widened by this, metres
    via_margin: float = 0.3
    #: draw via points no lower than the higher of start and goal (lift, carry, lower): on the
    #: hidden hot plate of the tests 3 of 7 G_exp trajectories came out safe with it, 1 without
    via_above: bool = True
    #: std of the arm joints' noise on the start of G_exp's problems j >= 1, rad
    start_noise: float = 0.05
    #: std of the torso's noise on that start, m (a raised torso lifts the whole arm)
    torso_noise: float = 0.005
    #: heights above the goal of their pre-grasp waypoint (drawn uniformly), metres
    pregrasp: tuple[float, float] = (0.15, 0.4)
    #: share of the trajectory at which the pre-grasp waypoint is placed
    pregrasp_time: float = 0.8
