"""The world service (docs/protocol.md): one simulated world over zenoh.

It builds the scene of a task variation, senses it once with the head camera, puts the
observation, and answers the observation, problem, truth and execute queryables until stopped.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from services.messages import ExecuteReply, ExecuteRequest, Observation
from services.scene_messages import observe_message, problem_message, truth_message
from services.wire import decode, encode
from services.zenoh_config import Keys, reply_with, wait_for_signal

if TYPE_CHECKING:
    import zenoh

    from sim_scenes.scene_spec import Scene

log = logging.getLogger(__name__)

#: executions that may wait behind the running one
EXECUTIONS_WAITING: int = 2


@dataclass(frozen=True)
class WorldCfg:
    """Which world a world service simulates."""

    #: the world's id, the key chunk of its queryables
    ident: str = "world"
    #: task name (a file under sim_scenes/tasks/)
    task: str = "box"
    #: seeded variation, 0 nominal
    variation: int = 0


def serve(
    session: zenoh.Session,
    keys: Keys,
    cfg: WorldCfg,
    stop: threading.Event,
    ready: Callable[[], None] = lambda: None,
) -> None:
    """Build and sense the world, serve it on session until stop is set; `ready` is called once
    its queryables and liveliness token are declared."""
    from sim_scenes.scene import make_scene

    started = time.perf_counter()
    scene = make_scene(cfg.task, cfg.variation)
    observation = observe_message(cfg.ident, scene, seq=0)
    service = WorldService(cfg.ident, scene, observation)
    log.info(
        "%s variation %d built and sensed in %.1f s (%d occupied voxels)",
        cfg.task,
        cfg.variation,
        time.perf_counter() - started,
        int(np.count_nonzero(observation.grid_states == 1)),
    )
    queryables = service.declare(session, keys)
    token = session.liveliness().declare_token(keys.alive("world", cfg.ident))
    session.put(keys.world(cfg.ident, "observation"), service.observation)
    ready()
    wait_for_signal(stop)
    token.undeclare()
    for queryable in queryables:
        queryable.undeclare()
    service.close()


class WorldService:
    """The queryables of one world; replies are encoded once, executions run one at a time."""

    def __init__(self, world: str, scene: Scene, observation: Observation) -> None:
        self.world = world
        self.scene = scene
        self.observation = encode(observation)
        self.problem = encode(problem_message(world, scene))
        self.truth = encode(truth_message(world, scene))
        #: executions run one at a time on one thread; a few may wait, more are refused
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="execute")
        self._slots = threading.BoundedSemaphore(EXECUTIONS_WAITING + 1)

    def close(self) -> None:
        """Refuse the waiting executions (a running one ends within its wall limit)."""
        self._executor.shutdown(wait=False, cancel_futures=True)

    def declare(self, session: zenoh.Session, keys: Keys) -> list[zenoh.Queryable]:
        """Declare the four queryables of the world on session."""
        fixed = {"observation": self.observation, "problem": self.problem, "truth": self.truth}
        out = []
        for what, payload in fixed.items():

            def answer(query: zenoh.Query, payload: bytes = payload) -> None:
                query.reply(query.key_expr, payload)

            out.append(session.declare_queryable(keys.world(self.world, what), answer))
        out.append(session.declare_queryable(keys.world(self.world, "execute"), self._on_execute))
        return out

    def _on_execute(self, query: zenoh.Query) -> None:
        # Executing takes seconds: answer from the execution thread so zenoh's threads stay free.
        if not self._slots.acquire(blocking=False):
            log.warning("execute refused: %d executions already waiting", EXECUTIONS_WAITING)
            query.reply_err(f"world {self.world} is busy: try again later")
            return

        def run() -> None:
            try:
                reply_with(query, lambda: self.execute(query), "execute")
            finally:
                self._slots.release()

        self._executor.submit(run)

    def execute(self, query: zenoh.Query) -> ExecuteReply:
        """Run the requested trajectory in the SAPIEN simulation and report what it met."""
        from sim_scenes.execution import execute_in_sapien
        from sim_scenes.robot import ARM_WITH_TORSO

        if query.payload is None:
            raise ValueError("execute needs an ExecuteRequest payload, got none")
        request = decode(ExecuteRequest, query.payload.to_bytes())
        if request.joint_names != tuple(ARM_WITH_TORSO):
            raise ValueError(f"joint_names must be {ARM_WITH_TORSO}, got {request.joint_names}")
        done = execute_in_sapien(self.scene, request.trajectory)
        return ExecuteReply(done.contacts, done.max_tracking_error, done.steps)
