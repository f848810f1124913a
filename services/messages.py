"""The wire messages of docs/protocol.md (their encoding: `services.wire`)."""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

import numpy as np

from services.wire import IDENT, Message, MessageError, array_field, quote, sized


@dataclass(frozen=True, eq=False)
class Observation(Message):
    """One sensing of the world: the OctoMap and the same map as a three-state voxel grid."""

    MAX_BYTES: ClassVar[int] = 8 * 1024 * 1024  # a 0.7 MB map today

    world: str = field(metadata=IDENT)
    #: sequence number of the observation, from 0
    seq: int
    #: time of sensing, Unix seconds
    stamp: float
    #: camera pose in base_link, shape (4, 4)
    camera_pose: np.ndarray = field(metadata=array_field("<f8", (4, 4)))
    #: OctoMap binary (.bt) bytes
    octomap: bytes
    #: voxel edge, metres
    resolution: float
    #: corner of voxel (0, 0, 0), metres, shape (3,)
    grid_origin: np.ndarray = field(metadata=array_field("<f8", (3,)))
    #: 0 free, 1 occupied, 2 unknown, shape (nx, ny, nz)
    grid_states: np.ndarray = field(metadata=array_field("|u1", ("nx", "ny", "nz")))

    def validate(self) -> None:
        if self.seq < 0 or self.resolution <= 0:
            raise MessageError(
                f"seq must be >= 0 and resolution > 0, got {self.seq}, {self.resolution}"
            )
        if self.grid_states.size and self.grid_states.max() > 2:
            raise MessageError(f"grid_states holds {self.grid_states.max()}, not 0, 1 or 2")


@dataclass(frozen=True, eq=False)
class ProblemMsg(Message):
    """The motion planning problem posed in a world."""

    MAX_BYTES: ClassVar[int] = 16 * 1024  # under 1 kB today

    world: str = field(metadata=IDENT)
    task: str
    variation: int
    #: planning group joint names, in configuration order
    joint_names: tuple[str, ...] = field(metadata=sized("D"))
    #: head pan and tilt, rad, shape (2,)
    head: np.ndarray = field(metadata=array_field("<f8", (2,)))
    #: start configuration, rad or m, shape (D,)
    start_q: np.ndarray = field(metadata=array_field("<f8", ("D",)))
    #: goal configuration, rad or m, shape (D,)
    goal_q: np.ndarray = field(metadata=array_field("<f8", ("D",)))
    #: gripper pose at the start, shape (4, 4)
    start_pose: np.ndarray = field(metadata=array_field("<f8", (4, 4)))
    #: gripper pose at the goal, shape (4, 4)
    goal_pose: np.ndarray = field(metadata=array_field("<f8", (4, 4)))
    #: the task's planning settings (blind_engine.methods.problem.TaskSettings): M trajectories
    #: of its experience graph, and whether unknown space is a feature of the paper's set
    experience_trajectories: int
    unknown_space_feature: bool

    def validate(self) -> None:
        if self.experience_trajectories < 1:
            raise MessageError(
                f"experience_trajectories must be >= 1, got {self.experience_trajectories}"
            )


@dataclass(frozen=True, eq=False)
class Shape(Message):
    """A solid or hazard primitive of the world (sim_scenes.scene_spec.Solid or Hazard)."""

    MAX_BYTES: ClassVar[int] = 16 * 1024

    name: str
    #: "box" or "cylinder" (hazards are boxes)
    kind: str
    #: box: full extents (x, y, z); cylinder: (radius, height) along its local z; metres
    size: np.ndarray = field(metadata=array_field("<f8", (None,)))
    #: centre pose in base_link, shape (4, 4)
    pose: np.ndarray = field(metadata=array_field("<f8", (4, 4)))
    #: whether the depth camera sees it (hazards: False)
    sensed: bool
    #: RGB in [0, 1], for pictures, shape (3,)
    colour: np.ndarray = field(metadata=array_field("<f8", (3,)))

    def validate(self) -> None:
        dims = {"box": 3, "cylinder": 2}.get(self.kind)
        if dims != self.size.shape[0] or np.any(self.size <= 0):
            raise MessageError(
                f"shape {quote(self.name)}: kind {quote(self.kind)} with size {self.size}"
            )


@dataclass(frozen=True, eq=False)
class Truth(Message):
    """The full geometry of a world, for the oracle critic only."""

    MAX_BYTES: ClassVar[int] = 256 * 1024  # a few kB today

    world: str = field(metadata=IDENT)
    task: str
    variation: int
    solids: tuple[Shape, ...]
    hazards: tuple[Shape, ...]


@dataclass(frozen=True, eq=False)
class SolveRequest(Message):
    """Start a session: solve the world's problem with a method, reviewed by a critic."""

    MAX_BYTES: ClassVar[int] = 4 * 1024

    world: str = field(metadata=IDENT)
    critic: str = field(metadata=IDENT)
    #: a name of blind_engine.methods.registry.METHOD_NAMES
    method: str = "blind"
    #: N_q, the most candidates shown; 0 for the method's default
    budget: int = 0
    seed: int = 0
    #: feature set name; empty for the method's default
    features: str = ""
    #: seed of the experience graph of graph methods: the sessions on one world with one graph
    #: seed share one G_exp (`blind eval --via zenoh` names the evaluation's world seed)
    graph_seed: int = 0

    def validate(self) -> None:
        if min(self.budget, self.seed, self.graph_seed) < 0:
            raise MessageError(
                f"budget, seed and graph_seed must be >= 0, got {self.budget}, {self.seed}, "
                f"{self.graph_seed}"
            )


@dataclass(frozen=True, eq=False)
class SolveReply(Message):
    """The planner's answer to a SolveRequest: the id of the session it started."""

    MAX_BYTES: ClassVar[int] = 1024

    session: str = field(metadata=IDENT)
    planner: str = field(metadata=IDENT)


@dataclass(frozen=True, eq=False)
class CandidateMsg(Message):
    """A candidate trajectory put for review."""

    MAX_BYTES: ClassVar[int] = 1024 * 1024  # ~11k waypoints

    session: str = field(metadata=IDENT)
    world: str = field(metadata=IDENT)
    critic: str = field(metadata=IDENT)
    planner: str = field(metadata=IDENT)
    method: str
    iteration: int
    budget: int
    joint_names: tuple[str, ...] = field(metadata=sized("D"))
    #: waypoints, rad or m, shape (T+1, D)
    trajectory: np.ndarray = field(metadata=array_field("<f8", ("T+1", "D")))
    #: first and last waypoint of each segment, shape (K, 2)
    segment_steps: np.ndarray = field(metadata=array_field("<i8", ("K", 2)))
    #: gripper_link position per waypoint, metres, shape (T+1, 3)
    ee_positions: np.ndarray = field(metadata=array_field("<f8", ("T+1", 3)))

    def validate(self) -> None:
        if self.iteration < 1:
            raise MessageError(f"iteration must be >= 1, got {self.iteration}")
        steps = self.segment_steps
        last = self.trajectory.shape[0] - 1
        starts_ok = steps.size and steps[0, 0] == 0 and np.all(steps[1:, 0] == steps[:-1, 1])
        if not (starts_ok and np.all(steps[:, 0] < steps[:, 1]) and steps[-1, 1] == last):
            raise MessageError(
                f"segment_steps must be contiguous from 0 to {last}, got {quote(steps.tolist())}"
            )

    @functools.cached_property
    def digest(self) -> str:
        """What a critique names to say which candidate it judged: a hash of the session, the
        iteration and every array a critic is shown, as sent."""
        h = hashlib.sha256(f"{self.session}|{self.iteration}|".encode())
        for array in (self.trajectory, self.segment_steps, self.ee_positions):
            h.update(repr(array.shape).encode())
            h.update(array.tobytes())
        return h.hexdigest()[:DIGEST_CHARS]


#: hex characters of a candidate digest (128 bits)
DIGEST_CHARS: int = 32
DIGEST_PATTERN = re.compile(f"[0-9a-f]{{{DIGEST_CHARS}}}")


@dataclass(frozen=True, eq=False)
class CritiqueMsg(Message):
    """A critic's verdict on one iteration: accept, or a label per segment."""

    MAX_BYTES: ClassVar[int] = 16 * 1024

    session: str = field(metadata=IDENT)
    critic: str = field(metadata=IDENT)
    iteration: int
    #: CandidateMsg.digest of the candidate judged
    digest: str
    accept: bool
    #: True = good, one per segment; empty when accept
    labels: tuple[bool, ...]

    def validate(self) -> None:
        if not DIGEST_PATTERN.fullmatch(self.digest):
            raise MessageError(
                f"digest must be {DIGEST_CHARS} hex digits, got {quote(self.digest)}"
            )
        if self.iteration < 1:
            raise MessageError(f"iteration must be >= 1, got {self.iteration}")
        if self.accept == bool(self.labels):
            raise MessageError(
                f"labels must be empty exactly when accept, got accept={self.accept} "
                f"with {len(self.labels)} labels"
            )


class SessionEnd(StrEnum):
    """How a session ended: its episode's end (blind_engine.loop.episode.EpisodeEnd), or why the
    services ended it before the method did."""

    ACCEPTED = "accepted"
    BUDGET_SPENT = "budget spent"
    REJECTED = "rejected"
    #: the method raised in the session worker
    PLANNING_FAILED = "planning failed"
    #: the session worker process died, and again after every restart allowed
    WORKER_DIED = "worker died"
    #: a replay after a restart made another candidate than the logged one (another code?)
    REPLAY_DIVERGED = "replay diverged"
    #: no critique of a candidate came within the critic timeout
    CRITIC_TIMEOUT = "critic timed out"
    #: the critic held no liveliness token for the join timeout
    CRITIC_ABSENT = "critic absent"
    #: the world did not give its problem and map
    WORLD_UNAVAILABLE = "world unavailable"
    #: the client cancelled the session
    CANCELLED = "cancelled"


#: ends caused by the services, not by the method: a session to run again
SERVICE_ENDS: frozenset[SessionEnd] = frozenset(
    {
        SessionEnd.PLANNING_FAILED,
        SessionEnd.WORKER_DIED,
        SessionEnd.REPLAY_DIVERGED,
        SessionEnd.CRITIC_TIMEOUT,
        SessionEnd.CRITIC_ABSENT,
        SessionEnd.WORLD_UNAVAILABLE,
        SessionEnd.CANCELLED,
    }
)


@dataclass(frozen=True, eq=False)
class ResultMsg(Message):
    """How a session ended."""

    MAX_BYTES: ClassVar[int] = 1024 * 1024  # ~11k waypoints

    session: str = field(metadata=IDENT)
    world: str = field(metadata=IDENT)
    planner: str = field(metadata=IDENT)
    method: str
    #: one of SessionEnd's values
    end: str
    status: str
    success: bool
    accepted: bool
    #: candidates shown to the critic
    teaching_effort: int
    #: joint-space length of the final trajectory, rad; 0 when there is none
    path_length: float
    iterations: int
    #: final trajectory, shape (T+1, D) or (0, D)
    trajectory: np.ndarray = field(metadata=array_field("<f8", (None, "D")))
    #: seconds from the request to the end
    wall_time: float

    def validate(self) -> None:
        if self.end not in SessionEnd.__members__.values():
            raise MessageError(
                f"end must be one of {[e.value for e in SessionEnd]}, got {quote(self.end)}"
            )

    #: fields of `blind solve --json`
    SUMMARY: ClassVar[tuple[str, ...]] = (
        "session",
        "world",
        "method",
        "end",
        "status",
        "success",
        "accepted",
        "teaching_effort",
        "path_length",
        "iterations",
        "wall_time",
    )

    def summary(self) -> dict[str, Any]:
        """The JSON-able summary printed by `blind solve --json`."""
        return {name: getattr(self, name) for name in self.SUMMARY}


@dataclass(frozen=True, eq=False)
class StatusMsg(Message):
    """Where a session is: running at an iteration, or finished with its result."""

    MAX_BYTES: ClassVar[int] = 1024 * 1024  # a ResultMsg inside

    session: str = field(metadata=IDENT)
    #: "running" or "finished"
    state: str
    iteration: int
    result: ResultMsg | None

    def validate(self) -> None:
        if (self.state == "finished") != (self.result is not None) or self.state not in (
            "running",
            "finished",
        ):
            raise MessageError(
                f"state {quote(self.state)} does not fit result {quote(self.result)}"
            )


@dataclass(frozen=True, eq=False)
class ExecuteRequest(Message):
    """A trajectory for the world to execute in simulation."""

    MAX_BYTES: ClassVar[int] = 1024 * 1024  # ~14k waypoints

    joint_names: tuple[str, ...] = field(metadata=sized("D"))
    #: waypoints, rad or m, shape (T+1, D)
    trajectory: np.ndarray = field(metadata=array_field("<f8", ("T+1", "D")))

    def validate(self) -> None:
        if self.trajectory.shape[0] < 2:
            raise MessageError(f"trajectory needs 2 waypoints or more, got {self.trajectory.shape}")


@dataclass(frozen=True, eq=False)
class ExecuteReply(Message):
    """What executing a trajectory met in the simulation."""

    MAX_BYTES: ClassVar[int] = 64 * 1024

    #: one line per contact: link, obstacle, kind
    contacts: tuple[str, ...]
    #: largest joint tracking error seen, rad or m
    max_tracking_error: float
    #: simulation steps run
    steps: int
