"""The body of a session's worker process: the method runs here, away from the planner's zenoh
callbacks, and asks the planner process for each review over a pipe."""

from __future__ import annotations

import logging
import signal
from dataclasses import replace
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

import numpy as np

from services.messages import Observation, ProblemMsg, SessionEnd, SolveRequest
from services.wire import decode
from services.zenoh_config import die_with_parent

if TYPE_CHECKING:
    from blind_engine.loop.critique import Accept, Candidate, Critique

log = logging.getLogger(__name__)


class PipeCritic:
    """The worker's Critic: each review goes to the planner process, which asks over zenoh."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn

    def review(self, candidate: Candidate) -> Accept | Critique:
        """Send the candidate to the planner process and wait for its verdict."""
        self.conn.send(("review", candidate))
        return self.conn.recv()


def session_worker(
    conn: Connection, request: SolveRequest, problem: bytes, observation: bytes
) -> None:
    """Body of a session's worker process: run the method, send back the result fields."""
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the planner's to handle; it ends us
    try:
        from blind_engine.map.occupancy import OccupancyGrid
        from blind_engine.methods.config import MethodCfg
        from blind_engine.methods.problem import Problem
        from blind_engine.methods.registry import make_method
        from blind_engine.methods.world import World
        from services.scene_messages import task_settings
        from sim_scenes.robot import planning_geometry

        task = decode(ProblemMsg, problem)
        seen = decode(Observation, observation)
        grid = OccupancyGrid(seen.grid_origin, seen.resolution, seen.grid_states)
        geometry = planning_geometry((float(task.head[0]), float(task.head[1])))
        base = MethodCfg()
        blind_cfg = replace(base.blind, budget=request.budget, features=request.features)
        method = make_method(request.method, replace(base, blind=blind_cfg))
        outcome = method.run(
            World(geometry, grid, base.trajopt),
            Problem(
                start=task.start_q,
                goal=task.goal_q,
                start_pose=task.start_pose,
                goal_pose=task.goal_pose,
                grid=grid,
                task=task_settings(task),
            ),
            PipeCritic(conn),
            np.random.default_rng(request.seed),
        )
        shown = len(outcome.records)
        conn.send(
            (
                "result",
                dict(
                    end=SessionEnd(outcome.end.value),
                    status=outcome.status,
                    success=bool(outcome.success),
                    accepted=any(r.labels is None for r in outcome.records),
                    teaching_effort=int(
                        shown if outcome.teaching_effort is None else outcome.teaching_effort
                    ),
                    path_length=float(outcome.path_length or 0.0),
                    iterations=shown,
                    trajectory=np.zeros((0, 8))
                    if outcome.trajectory is None
                    else outcome.trajectory,
                ),
            )
        )
    except (EOFError, BrokenPipeError):
        return  # the planner ended the session (critic timeout, shutdown)
    except Exception as err:  # reported to the planner, which ends the session with it
        log.exception("session worker failed")
        conn.send(("error", f"planning failed: {type(err).__name__}: {err}"))
