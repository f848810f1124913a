"""`blind world`: one simulated world served over zenoh (docs/protocol.md).

It builds the scene of a task variation, senses it once with the head camera, puts the
observation, and answers the observation, problem, truth and execute queryables.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import threading
import time
from typing import TYPE_CHECKING

import numpy as np

from services.messages import (
    ExecuteReply,
    ExecuteRequest,
    Observation,
    ProblemMsg,
    Shape,
    Truth,
    decode,
    encode,
)
from services.zenoh_config import (
    DEFAULT_ENDPOINT,
    Keys,
    add_zenoh_args,
    cfg_from_args,
    open_session,
    reply_with,
    stop_on_signals,
    wait_for_signal,
)

if TYPE_CHECKING:
    import zenoh

    from blind_engine.methods.problem import TaskSettings
    from sim_scenes.scene_spec import Scene

log = logging.getLogger(__name__)


def problem_message(world: str, scene: Scene) -> ProblemMsg:
    """The planning problem of a scene."""
    from sim_scenes.robot import ARM_WITH_TORSO

    return ProblemMsg(
        world=world,
        task=scene.task,
        variation=scene.variation,
        joint_names=tuple(ARM_WITH_TORSO),
        head=np.asarray(scene.head),
        start_q=scene.start_q,
        goal_q=scene.goal_q,
        start_pose=scene.start_pose,
        goal_pose=scene.goal_pose,
        experience_trajectories=scene.planning.experience_trajectories,
        unknown_space_feature=scene.planning.unknown_space_feature,
    )


def truth_message(world: str, scene: Scene) -> Truth:
    """The full geometry of a scene: every solid, sensed or not, and every hazard."""
    solids = tuple(
        Shape(s.name, s.shape, s.size, s.pose, s.sensed, np.asarray(s.colour)) for s in scene.solids
    )
    hazards = tuple(
        Shape(h.name, "box", h.size, h.pose, False, np.asarray(h.colour)) for h in scene.hazards
    )
    return Truth(world, scene.task, scene.variation, solids, hazards)


def scene_from_messages(problem: ProblemMsg, truth: Truth) -> Scene:
    """The `Scene` a world's problem and truth describe (what the oracle checks against)."""
    from sim_scenes.scene_spec import Hazard, Scene, Solid

    if (problem.world, problem.task, problem.variation) != (
        truth.world,
        truth.task,
        truth.variation,
    ):
        raise ValueError(
            f"problem of {problem.world}/{problem.task}/{problem.variation} does not match "
            f"truth of {truth.world}/{truth.task}/{truth.variation}"
        )
    solids = tuple(
        Solid(s.name, s.kind, s.size, s.pose, s.sensed, tuple(s.colour)) for s in truth.solids
    )
    hazards = tuple(Hazard(h.name, h.size, h.pose, tuple(h.colour)) for h in truth.hazards)
    return Scene(
        task=problem.task,
        variation=problem.variation,
        solids=solids,
        hazards=hazards,
        head=(float(problem.head[0]), float(problem.head[1])),
        start_q=problem.start_q,
        goal_q=problem.goal_q,
        start_pose=problem.start_pose,
        goal_pose=problem.goal_pose,
        planning=task_settings(problem),
    )


def task_settings(problem: ProblemMsg) -> TaskSettings:
    """The engine's planning settings of a world's problem."""
    from blind_engine.methods.problem import TaskSettings

    return TaskSettings(
        problem.task, problem.experience_trajectories, problem.unknown_space_feature
    )


def observe_message(world: str, scene: Scene, seq: int) -> Observation:
    """Sense the scene with the head camera: the OctoMap and its voxel grid."""
    from sim_scenes.sensing import observe

    obs = observe(scene)
    grid = obs.to_grid()
    return Observation(
        world=world,
        seq=seq,
        stamp=time.time(),
        camera_pose=obs.camera_pose,
        octomap=obs.octomap,
        resolution=grid.resolution,
        grid_origin=grid.origin,
        grid_states=grid.states,
    )


class WorldService:
    """The queryables of one world; replies are encoded once, executions run one at a time."""

    def __init__(self, world: str, scene: Scene, observation: Observation) -> None:
        self.world = world
        self.scene = scene
        self.observation = encode(observation)
        self.problem = encode(problem_message(world, scene))
        self.truth = encode(truth_message(world, scene))
        self._execute_lock = threading.Lock()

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
        # Executing takes seconds: answer from a worker thread so zenoh's threads stay free.
        threading.Thread(
            target=reply_with, args=(query, lambda: self.execute(query), "execute"), daemon=True
        ).start()

    def execute(self, query: zenoh.Query) -> ExecuteReply:
        """Run the requested trajectory in the SAPIEN simulation and report what it met."""
        from sim_scenes.robot import ARM_WITH_TORSO

        if query.payload is None:
            raise ValueError("execute needs an ExecuteRequest payload, got none")
        request = decode(ExecuteRequest, query.payload.to_bytes())
        if request.joint_names != tuple(ARM_WITH_TORSO):
            raise ValueError(f"joint_names must be {ARM_WITH_TORSO}, got {request.joint_names}")
        with self._execute_lock:
            return execute_in_sapien(self.scene, request.trajectory)


#: physics step of the execution, s
SIM_DT = 1.0 / 250.0
#: waypoints are timed so that no joint exceeds this share of its velocity limit
SPEED_SHARE = 0.5
#: joint drive gains in acceleration mode (mass independent), 1/s^2 and 1/s, critically damped;
#: measured on a 19-segment tuck-to-reach motion: 0.02 rad worst tracking error (400/40: 0.21)
DRIVE_STIFFNESS, DRIVE_DAMPING = 10000.0, 200.0


def execute_in_sapien(scene: Scene, trajectory: np.ndarray) -> ExecuteReply:
    """Track trajectory (T+1, 8) with joint position drives in PhysX; contacts met on the way.

    The robot starts at the first waypoint; targets move linearly between waypoints, timed so
    that no joint goes faster than SPEED_SHARE of its limit; gravity is compensated. Contacts are
    PhysX contacts of robot links with solids, and hazards entered (checked on the tracked
    configurations with the ground truth, as hazards are not physical).
    """
    from sim_scenes.ground_truth import GroundTruth
    from sim_scenes.robot import ARM_WITH_TORSO
    from sim_scenes.sapien_scene import build_sapien_scene

    world = build_sapien_scene(scene, robot_q=trajectory[0])
    world.scene.set_timestep(SIM_DT)
    robot = world.robot
    active = robot.get_active_joints()
    for joint, value in zip(active, robot.get_qpos(), strict=True):
        joint.set_drive_property(DRIVE_STIFFNESS, DRIVE_DAMPING, mode="acceleration")
        joint.set_drive_target(float(value))
    names = [j.name for j in active]
    index = [names.index(name) for name in ARM_WITH_TORSO]
    group = [active[i] for i in index]
    limits = scene.robot.max_velocity
    truth = GroundTruth(scene)
    contacts: set[str] = set()
    worst, steps = 0.0, 0
    for a, b in itertools.pairwise(trajectory):
        duration = max(float(np.max(np.abs(b - a) / (SPEED_SHARE * limits))), SIM_DT)
        n = int(np.ceil(duration / SIM_DT))
        for k in range(1, n + 1):
            target = a + (b - a) * k / n
            for joint, value in zip(group, target, strict=True):
                joint.set_drive_target(float(value))
            robot.set_qf(robot.compute_passive_force(gravity=True))
            world.scene.step()
            steps += 1
            for contact in world.scene.get_contacts():
                if any(p.separation < 0 for p in contact.points):
                    names = sorted(body.entity.name for body in contact.bodies)
                    contacts.add(f"{names[0]} x {names[1]} (physx)")
        tracked = robot.get_qpos()[index]
        worst = max(worst, float(np.max(np.abs(tracked - b))))
        contacts.update(str(c) for c in truth.check(tracked) if c.kind == "hazard")
    return ExecuteReply(tuple(sorted(contacts)), worst, steps)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind world`."""
    parser = subparsers.add_parser("world", help="serve a simulated world over zenoh")
    parser.add_argument("--task", default="box", help="task name (box, stove, ...)")
    parser.add_argument("--variation", type=int, default=0, help="seeded variation, 0 nominal")
    add_zenoh_args(parser, "world", listen=(DEFAULT_ENDPOINT,), connect=())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build, sense and serve the world until SIGINT or SIGTERM."""
    from sim_scenes.scene import make_scene

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s world {args.id} %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    started = time.perf_counter()
    scene = make_scene(args.task, args.variation)
    observation = observe_message(args.id, scene, seq=0)
    service = WorldService(args.id, scene, observation)
    log.info(
        "%s variation %d built and sensed in %.1f s (%d occupied voxels)",
        args.task,
        args.variation,
        time.perf_counter() - started,
        int(np.count_nonzero(observation.grid_states == 1)),
    )
    with open_session(cfg) as session:
        queryables = service.declare(session, keys)
        token = session.liveliness().declare_token(keys.alive("world", args.id))
        session.put(keys.world(args.id, "observation"), service.observation)
        print("ready", flush=True)
        wait_for_signal(stop)
        token.undeclare()
        for queryable in queryables:
            queryable.undeclare()
    return 0
