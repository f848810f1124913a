"""The body of a session's worker process: the method runs here, away from the planner's zenoh
callbacks, and asks the planner process for each review over a pipe.

Messages to the planner: for a graph method, once its world is built, `("experience?", None)`,
answered with the G_exp to reuse (npz bytes), why there is none (str), or None: then the worker
plans it from the request's graph seed and sends `("experience", npz bytes | reason)`; then
`("review", Candidate)` per candidate (the answer is an `Accept` or a `Critique`); then
`("result", fields of ResultMsg)` or `("error", text)`. A worker starts before its G_exp is
known, so that its start-up overlaps the planning of the G_exp by another session's worker.
"""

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
    from blind_engine.loop.episode import EpisodeResult

log = logging.getLogger(__name__)

#: what the planner answers a graph method's worker: the G_exp to reuse (npz bytes), why there
#: is none (str), or None: plan it from the request's graph seed and send it back
Experience = bytes | str | None


class PipeCritic:
    """The worker's Critic: each review goes to the planner process, which asks over zenoh."""

    def __init__(self, conn: Connection) -> None:
        self.conn = conn

    def review(self, candidate: Candidate) -> Accept | Critique:
        """Send the candidate to the planner process and wait for its verdict."""
        self.conn.send(("review", candidate))
        return self.conn.recv()


def result_fields(outcome: EpisodeResult) -> dict:
    """The ResultMsg fields of a method's outcome (the wire's stand-ins for "none")."""
    shown = len(outcome.records)
    return dict(
        end=SessionEnd(outcome.end.value),
        status=outcome.status,
        success=bool(outcome.success),
        accepted=any(r.labels is None for r in outcome.records),
        teaching_effort=int(shown if outcome.teaching_effort is None else outcome.teaching_effort),
        path_length=float(outcome.path_length or 0.0),
        iterations=shown,
        trajectory=np.zeros((0, 8)) if outcome.trajectory is None else outcome.trajectory,
    )


def session_worker(
    conn: Connection, request: SolveRequest, problem: bytes, observation: bytes
) -> None:
    """Body of a session's worker process: run the method, send back the result fields."""
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the planner's to handle; it ends us
    try:
        from blind_engine.map.occupancy import OccupancyGrid
        from blind_engine.methods.config import MethodCfg
        from blind_engine.methods.experience import plan_experience
        from blind_engine.methods.problem import Problem
        from blind_engine.methods.registry import make_method
        from blind_engine.methods.world import World
        from blind_engine.task.experience import ExperienceGraph, NoExperienceError
        from services.scene_messages import task_settings
        from sim_scenes.robot import planning_geometry

        task = decode(ProblemMsg, problem)
        seen = decode(Observation, observation)
        grid = OccupancyGrid(seen.grid_origin, seen.resolution, seen.grid_states)
        geometry = planning_geometry((float(task.head[0]), float(task.head[1])))
        base = MethodCfg()
        cfg = replace(
            base, blind=replace(base.blind, budget=request.budget, features=request.features)
        )
        method = make_method(request.method, cfg)
        world = World(geometry, grid, base.trajopt)
        posed = Problem(
            task.start_q, task.goal_q, task.start_pose, task.goal_pose, grid, task_settings(task)
        )
        if method.uses_experience:
            conn.send(("experience?", None))
            experience: Experience = conn.recv()
            if experience is None:  # G_exp of the world, as the evaluation plans it (line 2)
                try:
                    rng = np.random.default_rng(request.graph_seed)
                    experience = plan_experience(world, posed, cfg, rng).to_npz_bytes()
                except NoExperienceError as err:
                    experience = str(err)
                conn.send(("experience", experience))
            if isinstance(experience, str):  # none can be planned: the method uses the grid
                posed = replace(posed, no_experience=experience)
            else:
                posed = replace(posed, experience=ExperienceGraph.from_npz_bytes(experience))
        outcome = method.run(world, posed, PipeCritic(conn), np.random.default_rng(request.seed))
        conn.send(("result", result_fields(outcome)))
    except (EOFError, BrokenPipeError):
        return  # the planner ended the session (critic timeout, cancel, shutdown)
    except Exception as err:  # reported to the planner, which ends the session with it
        log.exception("session worker failed")
        conn.send(("error", f"planning failed: {type(err).__name__}: {err}"))
