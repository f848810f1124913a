"""Start and goal configurations of a task's gripper poses: the planner's IK from several seeds.

A scene's start and goal must be reachable within the joint limits and collision-free in the full
world; `solve_ik` tries the given seeds, then uniform random ones, with the damped least squares
of `blind_engine.robot.ik`, and keeps the first solution the world's checker accepts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import IkCfg, IkResult
from blind_engine.robot.ik import solve_ik as solve_from
from blind_engine.robot.spec import RobotSpec

#: seeds tried per pose: the given ones first, then uniform random ones within the limits
SEEDS: int = 40


def solve_ik(
    spec: RobotSpec,
    target: np.ndarray,
    is_free: Callable[[np.ndarray], bool],
    rng: np.random.Generator,
    cfg: IkCfg | None = None,
    initial: Sequence[np.ndarray] = (),
    seeds: int = SEEDS,
) -> IkResult:
    """Configuration putting `spec.ee_frame` at `target` (4x4, base frame) within the joint limits
    and accepted by `is_free`; on failure, the attempt of least position plus rotation error."""
    target = np.asarray(target, dtype=float)
    if target.shape != (4, 4) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be a finite 4x4 pose, got shape {target.shape}")
    cfg = cfg or IkCfg()
    frames = FrameKinematics(spec)
    starts = [np.asarray(s, dtype=float) for s in initial]
    starts += [rng.uniform(spec.lower, spec.upper) for _ in range(max(seeds - len(starts), 0))]
    best: IkResult | None = None
    for seed in starts:
        result = solve_from(frames, target[:3, 3], target[:3, :3], seed, cfg)
        if result.success and is_free(result.q):
            return IkResult(result.q, True, "solved", result.position_error, result.rotation_error)
        status = "in collision" if result.success else "pose not reached"
        score = result.position_error + result.rotation_error
        if best is None or score < best.position_error + best.rotation_error:
            best = IkResult(
                result.q,
                False,
                f"{status} after {len(starts)} seeds",
                result.position_error,
                result.rotation_error,
            )
    assert best is not None, "at least one seed is always tried"
    return best
