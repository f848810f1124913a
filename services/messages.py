"""Wire messages of docs/protocol.md: frozen dataclasses checked on construction, msgpack maps.

`encode(message)` gives bytes; `decode(Type, payload)` gives the message back or raises
`MessageError` naming the field and the bad value. Arrays travel as
`{"dtype", "shape", "data"}` maps; every float array must be finite.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any, ClassVar, TypeVar, get_type_hints

import msgpack
import numpy as np

#: schema version carried in every message as `v`
VERSION: int = 1

#: ids (worlds, planners, critics, sessions) are one key-expression chunk
ID_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")

M = TypeVar("M", bound="Message")


class MessageError(ValueError):
    """A payload or a message field that breaks the protocol."""


def _array(dtype: str, shape: tuple[int | str | None, ...]) -> dict[str, Any]:
    """Metadata of a numpy array field; symbolic dims (str) must agree across a message."""
    return {"array": (np.dtype(dtype), shape)}


#: metadata of a string field that must be an id (ID_PATTERN)
_IDENT: dict[str, Any] = {"id": True}


def _sized(dim: str) -> dict[str, Any]:
    """Metadata of a tuple field whose length is the symbolic dimension dim."""
    return {"len": dim}


@dataclass(frozen=True, eq=False)
class Message:
    """Base of every wire message: type and shape checks driven by the field declarations."""

    def __post_init__(self) -> None:
        dims: dict[str, int] = {}
        hints = get_type_hints(type(self))
        for f in fields(self):
            value = getattr(self, f.name)
            hint = hints[f.name]
            if "array" in f.metadata:
                dtype, shape = f.metadata["array"]
                object.__setattr__(self, f.name, _check_array(f.name, value, dtype, shape, dims))
                continue
            object.__setattr__(self, f.name, _check_scalar(f.name, value, hint))
            value = getattr(self, f.name)
            if f.metadata.get("id") and not ID_PATTERN.fullmatch(value):
                raise MessageError(f"{f.name} must match {ID_PATTERN.pattern}, got {value!r}")
            if "len" in f.metadata:
                _bind(dims, f.metadata["len"], len(value), f.name)
        self.validate()

    def validate(self) -> None:
        """Checks that relate several fields; subclasses override."""

    def to_wire(self) -> dict[str, Any]:
        """This message as a plain map of msgpack-able values (without `v`)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            out[f.name] = _to_wire(getattr(self, f.name))
        return out


def _bind(dims: dict[str, int], name: str, size: int, field_name: str) -> None:
    if dims.setdefault(name, size) != size:
        raise MessageError(
            f"{field_name} has {size} along {name}, but another field has {dims[name]}"
        )


def _check_array(
    name: str,
    value: Any,
    dtype: np.dtype,
    shape: tuple[int | str | None, ...],
    dims: dict[str, int],
) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (ValueError, TypeError) as err:
        raise MessageError(f"{name} is not an array: {err}") from err
    if array.dtype.kind in "OUSV" or (dtype.kind in "iu" and array.dtype.kind == "f"):
        raise MessageError(f"{name} must be {dtype} values, got dtype {array.dtype}")
    array = np.ascontiguousarray(array, dtype=dtype)
    if array.ndim != len(shape):
        raise MessageError(f"{name} must have shape {shape}, got {array.shape}")
    for size, want in zip(array.shape, shape, strict=True):
        if isinstance(want, int) and size != want:
            raise MessageError(f"{name} must have shape {shape}, got {array.shape}")
        if isinstance(want, str):
            _bind(dims, want, size, name)
    if dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise MessageError(f"{name} must be finite, got {array[~np.isfinite(array)][:3]}")
    return array


def _check_scalar(name: str, value: Any, hint: Any) -> Any:
    """Check (and normalise) a non-array field against its type hint."""
    origin = getattr(hint, "__origin__", None)
    if origin is tuple:
        item = hint.__args__[0]
        if not isinstance(value, (list, tuple)):
            raise MessageError(f"{name} must be a list, got {type(value).__name__} {value!r:.60}")
        return tuple(_check_scalar(f"{name}[{i}]", v, item) for i, v in enumerate(value))
    if isinstance(hint, type) and issubclass(hint, Message):
        return _nested(name, value, hint)
    if hint is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise MessageError(f"{name} must be a bool, got {value!r:.60}")
        return bool(value)
    if hint is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise MessageError(f"{name} must be an integer, got {value!r:.60}")
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise MessageError(f"{name} must be a number, got {value!r:.60}")
        if not math.isfinite(value):
            raise MessageError(f"{name} must be finite, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise MessageError(f"{name} must be a string, got {value!r:.60}")
        return value
    if hint is bytes:
        if not isinstance(value, (bytes, bytearray)):
            raise MessageError(f"{name} must be bytes, got {type(value).__name__}")
        return bytes(value)
    args = getattr(hint, "__args__", ())
    if type(None) in args:
        if value is None:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _check_scalar(name, value, inner)
    raise TypeError(f"field {name} has an unsupported type {hint!r}")


def _nested(name: str, value: Any, cls: type[M]) -> M:
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise MessageError(f"{name} must be a map for {cls.__name__}, got {value!r:.60}")
    return _from_wire(cls, value, name)


def _to_wire(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"dtype": value.dtype.str, "shape": list(value.shape), "data": value.tobytes()}
    if isinstance(value, Message):
        return value.to_wire()
    if isinstance(value, tuple):
        return [_to_wire(v) for v in value]
    return value


def _array_from_wire(name: str, value: Any, dtype: np.dtype) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != {"dtype", "shape", "data"}:
        raise MessageError(f"{name} must be a map with dtype, shape and data, got {value!r:.80}")
    if value["dtype"] != dtype.str:
        raise MessageError(f"{name} must have dtype {dtype.str!r}, got {value['dtype']!r}")
    shape = value["shape"]
    if not isinstance(shape, list) or not all(
        isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape
    ):
        raise MessageError(f"{name} shape must be a list of sizes, got {shape!r:.80}")
    data = value["data"]
    if not isinstance(data, bytes) or len(data) != math.prod(shape) * dtype.itemsize:
        size = len(data) if isinstance(data, bytes) else type(data).__name__
        raise MessageError(f"{name} data holds {size} bytes, shape {shape} needs a different size")
    return np.frombuffer(data, dtype=dtype).reshape(shape).copy()


def _from_wire(cls: type[M], data: dict[str, Any], where: str) -> M:
    names = [f.name for f in fields(cls)]
    missing = [n for n in names if n not in data]
    unknown = sorted(str(k) for k in data if k not in names and k != "v")
    if missing or unknown:
        raise MessageError(f"{where}: missing fields {missing}, unknown fields {unknown}")
    kwargs = {}
    for f in fields(cls):
        value = data[f.name]
        if "array" in f.metadata:
            value = _array_from_wire(f.name, value, f.metadata["array"][0])
        kwargs[f.name] = value
    try:
        return cls(**kwargs)
    except MessageError as err:
        raise MessageError(f"{where}: {err}") from err


def encode(message: Message) -> bytes:
    """The msgpack bytes of a message, with the schema version `v`."""
    return msgpack.packb({"v": VERSION, **message.to_wire()}, use_bin_type=True)


def decode(cls: type[M], payload: bytes) -> M:
    """The message of type cls in payload; MessageError names what is wrong with it."""
    try:
        data = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except (msgpack.UnpackException, ValueError) as err:
        raise MessageError(f"{cls.__name__}: payload is not msgpack ({err})") from err
    if not isinstance(data, dict):
        raise MessageError(f"{cls.__name__}: payload must be a map, got {type(data).__name__}")
    if data.get("v") != VERSION:
        raise MessageError(f"{cls.__name__}: v must be {VERSION}, got {data.get('v')!r}")
    return _from_wire(cls, data, cls.__name__)


@dataclass(frozen=True, eq=False)
class Observation(Message):
    """One sensing of the world: the OctoMap and the same map as a three-state voxel grid."""

    world: str = field(metadata=_IDENT)
    #: sequence number of the observation, from 0
    seq: int
    #: time of sensing, Unix seconds
    stamp: float
    #: camera pose in base_link, shape (4, 4)
    camera_pose: np.ndarray = field(metadata=_array("<f8", (4, 4)))
    #: OctoMap binary (.bt) bytes
    octomap: bytes
    #: voxel edge, metres
    resolution: float
    #: corner of voxel (0, 0, 0), metres, shape (3,)
    grid_origin: np.ndarray = field(metadata=_array("<f8", (3,)))
    #: 0 free, 1 occupied, 2 unknown, shape (nx, ny, nz)
    grid_states: np.ndarray = field(metadata=_array("|u1", ("nx", "ny", "nz")))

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

    world: str = field(metadata=_IDENT)
    task: str
    variation: int
    #: planning group joint names, in configuration order
    joint_names: tuple[str, ...] = field(metadata=_sized("D"))
    #: head pan and tilt, rad, shape (2,)
    head: np.ndarray = field(metadata=_array("<f8", (2,)))
    #: start configuration, rad or m, shape (D,)
    start_q: np.ndarray = field(metadata=_array("<f8", ("D",)))
    #: goal configuration, rad or m, shape (D,)
    goal_q: np.ndarray = field(metadata=_array("<f8", ("D",)))
    #: gripper pose at the start, shape (4, 4)
    start_pose: np.ndarray = field(metadata=_array("<f8", (4, 4)))
    #: gripper pose at the goal, shape (4, 4)
    goal_pose: np.ndarray = field(metadata=_array("<f8", (4, 4)))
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

    name: str
    #: "box" or "cylinder" (hazards are boxes)
    kind: str
    #: box: full extents (x, y, z); cylinder: (radius, height) along its local z; metres
    size: np.ndarray = field(metadata=_array("<f8", (None,)))
    #: centre pose in base_link, shape (4, 4)
    pose: np.ndarray = field(metadata=_array("<f8", (4, 4)))
    #: whether the depth camera sees it (hazards: False)
    sensed: bool
    #: RGB in [0, 1], for pictures, shape (3,)
    colour: np.ndarray = field(metadata=_array("<f8", (3,)))

    def validate(self) -> None:
        dims = {"box": 3, "cylinder": 2}.get(self.kind)
        if dims != self.size.shape[0] or np.any(self.size <= 0):
            raise MessageError(f"shape {self.name!r}: kind {self.kind!r} with size {self.size}")


@dataclass(frozen=True, eq=False)
class Truth(Message):
    """The full geometry of a world, for the oracle critic only."""

    world: str = field(metadata=_IDENT)
    task: str
    variation: int
    solids: tuple[Shape, ...]
    hazards: tuple[Shape, ...]


@dataclass(frozen=True, eq=False)
class SolveRequest(Message):
    """Start a session: solve the world's problem with a method, reviewed by a critic."""

    world: str = field(metadata=_IDENT)
    critic: str = field(metadata=_IDENT)
    #: a name of blind_engine.methods.registry.METHOD_NAMES
    method: str = "blind"
    #: N_q, the most candidates shown; 0 for the method's default
    budget: int = 0
    seed: int = 0
    #: feature set name; empty for the method's default
    features: str = ""

    def validate(self) -> None:
        if self.budget < 0 or self.seed < 0:
            raise MessageError(f"budget and seed must be >= 0, got {self.budget}, {self.seed}")


@dataclass(frozen=True, eq=False)
class SolveReply(Message):
    """The planner's answer to a SolveRequest: the id of the session it started."""

    session: str = field(metadata=_IDENT)
    planner: str = field(metadata=_IDENT)


@dataclass(frozen=True, eq=False)
class CandidateMsg(Message):
    """A candidate trajectory put for review."""

    session: str = field(metadata=_IDENT)
    world: str = field(metadata=_IDENT)
    critic: str = field(metadata=_IDENT)
    planner: str = field(metadata=_IDENT)
    method: str
    iteration: int
    budget: int
    joint_names: tuple[str, ...] = field(metadata=_sized("D"))
    #: waypoints, rad or m, shape (T+1, D)
    trajectory: np.ndarray = field(metadata=_array("<f8", ("T+1", "D")))
    #: first and last waypoint of each segment, shape (K, 2)
    segment_steps: np.ndarray = field(metadata=_array("<i8", ("K", 2)))
    #: gripper_link position per waypoint, metres, shape (T+1, 3)
    ee_positions: np.ndarray = field(metadata=_array("<f8", ("T+1", 3)))

    def validate(self) -> None:
        if self.iteration < 1:
            raise MessageError(f"iteration must be >= 1, got {self.iteration}")
        steps = self.segment_steps
        last = self.trajectory.shape[0] - 1
        starts_ok = steps.size and steps[0, 0] == 0 and np.all(steps[1:, 0] == steps[:-1, 1])
        if not (starts_ok and np.all(steps[:, 0] < steps[:, 1]) and steps[-1, 1] == last):
            raise MessageError(
                f"segment_steps must be contiguous from 0 to {last}, got {steps.tolist()}"
            )


@dataclass(frozen=True, eq=False)
class CritiqueMsg(Message):
    """A critic's verdict on one iteration: accept, or a label per segment."""

    session: str = field(metadata=_IDENT)
    critic: str = field(metadata=_IDENT)
    iteration: int
    accept: bool
    #: True = good, one per segment; empty when accept
    labels: tuple[bool, ...]

    def validate(self) -> None:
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
    NO_EXPERIENCE = "no experience graph"
    #: the method raised in the session worker
    PLANNING_FAILED = "planning failed"
    #: the session worker process died
    WORKER_DIED = "worker died"
    #: the planner was stopped while the session ran
    PLANNER_STOPPED = "planner stopped"
    #: no critique of a candidate came within the critic timeout
    CRITIC_TIMEOUT = "critic timed out"
    #: the world did not give its problem and map
    WORLD_UNAVAILABLE = "world unavailable"


#: ends caused by the services, not by the method: a session to run again
SERVICE_ENDS: frozenset[SessionEnd] = frozenset(
    {
        SessionEnd.PLANNING_FAILED,
        SessionEnd.WORKER_DIED,
        SessionEnd.PLANNER_STOPPED,
        SessionEnd.CRITIC_TIMEOUT,
        SessionEnd.WORLD_UNAVAILABLE,
    }
)


@dataclass(frozen=True, eq=False)
class ResultMsg(Message):
    """How a session ended."""

    session: str = field(metadata=_IDENT)
    world: str = field(metadata=_IDENT)
    planner: str = field(metadata=_IDENT)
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
    trajectory: np.ndarray = field(metadata=_array("<f8", (None, "D")))
    #: seconds from the request to the end
    wall_time: float

    def validate(self) -> None:
        if self.end not in SessionEnd.__members__.values():
            raise MessageError(
                f"end must be one of {[e.value for e in SessionEnd]}, got {self.end!r}"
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

    session: str = field(metadata=_IDENT)
    #: "running" or "finished"
    state: str
    iteration: int
    result: ResultMsg | None

    def validate(self) -> None:
        if (self.state == "finished") != (self.result is not None) or self.state not in (
            "running",
            "finished",
        ):
            raise MessageError(f"state {self.state!r} does not fit result {self.result!r:.40}")


@dataclass(frozen=True, eq=False)
class ExecuteRequest(Message):
    """A trajectory for the world to execute in simulation."""

    joint_names: tuple[str, ...] = field(metadata=_sized("D"))
    #: waypoints, rad or m, shape (T+1, D)
    trajectory: np.ndarray = field(metadata=_array("<f8", ("T+1", "D")))

    def validate(self) -> None:
        if self.trajectory.shape[0] < 2:
            raise MessageError(f"trajectory needs 2 waypoints or more, got {self.trajectory.shape}")


@dataclass(frozen=True, eq=False)
class ExecuteReply(Message):
    """What executing a trajectory met in the simulation."""

    #: one line per contact: link, obstacle, kind
    contacts: tuple[str, ...]
    #: largest joint tracking error seen, rad or m
    max_tracking_error: float
    #: simulation steps run
    steps: int
