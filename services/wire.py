"""Wire messages as msgpack maps: frozen dataclasses whose fields declare their types and array
shapes, checked on construction and on decoding.

`encode(message)` gives bytes; `decode(Type, payload)` gives the message back or raises
`MessageError` naming the field and the bad value. Arrays travel as
`{"dtype", "shape", "data"}` maps; every float array must be finite.

Every payload comes from the network and is untrusted, so `decode` bounds the work it can
cause before doing any: the payload's size against the message type's `MAX_BYTES` (checked
before unpacking), msgpack's string, binary, array and map lengths, the nesting depth, and each
array's number of dimensions and size before it is allocated. Error messages quote at most
`QUOTE` characters of a bad value, so that a huge value never becomes a huge reply or log line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields
from typing import Any, ClassVar, TypeVar, get_type_hints

import msgpack
import numpy as np

#: schema version carried in every message as `v`
VERSION: int = 1

#: ids (worlds, planners, critics, sessions) are one key-expression chunk
ID_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")

M = TypeVar("M", bound="Message")

#: characters of a bad value quoted in an error message
QUOTE: int = 80
#: deepest nesting of maps and lists in any message (StatusMsg > ResultMsg > array map: 3)
MAX_DEPTH: int = 6
#: longest string, list or map in any message (labels, contacts, solids are far shorter)
MAX_ITEMS: int = 10_000


def quote(value: Any, limit: int = QUOTE) -> str:
    """repr(value), cut to `limit` characters (with an ellipsis and the full length)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} chars)"


class MessageError(ValueError):
    """A payload or a message field that breaks the protocol."""


def array_field(dtype: str, shape: tuple[int | str | None, ...]) -> dict[str, Any]:
    """Metadata of a numpy array field; symbolic dims (str) must agree across a message."""
    return {"array": (np.dtype(dtype), shape)}


#: metadata of a string field that must be an id (ID_PATTERN)
IDENT: dict[str, Any] = {"id": True}


def sized(dim: str) -> dict[str, Any]:
    """Metadata of a tuple field whose length is the symbolic dimension dim."""
    return {"len": dim}


@dataclass(frozen=True, eq=False)
class Message:
    """Base of every wire message: type and shape checks driven by the field declarations."""

    #: largest encoded size decode() accepts, bytes (sized per message type for its real use)
    MAX_BYTES: ClassVar[int] = 64 * 1024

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
                raise MessageError(f"{f.name} must match {ID_PATTERN.pattern}, got {quote(value)}")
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


def _array_from_wire(name: str, value: Any, dtype: np.dtype, ndim: int) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != {"dtype", "shape", "data"}:
        raise MessageError(f"{name} must be a map with dtype, shape and data, got {quote(value)}")
    if value["dtype"] != dtype.str:
        raise MessageError(f"{name} must have dtype {dtype.str!r}, got {quote(value['dtype'])}")
    shape = value["shape"]
    if not isinstance(shape, list) or len(shape) != ndim:
        raise MessageError(f"{name} shape must be a list of {ndim} sizes, got {quote(shape)}")
    if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
        raise MessageError(f"{name} shape must be a list of sizes, got {quote(shape)}")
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
            dtype, shape = f.metadata["array"]
            value = _array_from_wire(f.name, value, dtype, len(shape))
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
    if len(payload) > cls.MAX_BYTES:
        raise MessageError(
            f"{cls.__name__}: payload of {len(payload)} bytes is over its limit of "
            f"{cls.MAX_BYTES} bytes"
        )
    try:
        data = msgpack.unpackb(
            payload,
            raw=False,
            strict_map_key=True,
            max_str_len=MAX_ITEMS,
            max_array_len=MAX_ITEMS,
            max_map_len=MAX_ITEMS,
            max_bin_len=cls.MAX_BYTES,
            max_ext_len=0,
        )
    except (msgpack.UnpackException, ValueError) as err:
        raise MessageError(f"{cls.__name__}: payload is not msgpack ({quote(str(err))})") from err
    if _depth(data) > MAX_DEPTH:
        raise MessageError(f"{cls.__name__}: payload nests deeper than {MAX_DEPTH} levels")
    if not isinstance(data, dict):
        raise MessageError(f"{cls.__name__}: payload must be a map, got {type(data).__name__}")
    if data.get("v") != VERSION:
        raise MessageError(f"{cls.__name__}: v must be {VERSION}, got {quote(data.get('v'))}")
    return _from_wire(cls, data, cls.__name__)


def _depth(value: Any) -> int:
    """How deeply maps and lists nest in a decoded payload (0 for a scalar), without recursion,
    and stopping as soon as MAX_DEPTH is passed."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_DEPTH:
            return depth
        deepest = max(deepest, depth)
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return deepest
