"""The one place that turns a process's zenoh settings into a session, and the plumbing they share.

Defaults (docs/protocol.md): peer mode, multicast scouting off, gossip on, listen on any free
loopback port, connect to `tcp/127.0.0.1:7447` (the command-line options that set them are in
`clients.cli_args`).
"""

from __future__ import annotations

import ctypes
import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

from services.wire import ID_PATTERN, Message, MessageError, decode, encode, quote

if TYPE_CHECKING:
    import zenoh

#: the endpoint `blind world` listens on and the other roles connect to by default
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: any free loopback port, so that gossip can join peers into a full mesh
ANY_LOOPBACK = "tcp/127.0.0.1:0"

#: Linux prctl option: the signal a process gets when its parent dies
PR_SET_PDEATHSIG = 1

M = TypeVar("M", bound=Message)
log = logging.getLogger(__name__)


class RemoteError(RuntimeError):
    """A query got an error reply, or no reply at all."""


@dataclass(frozen=True)
class ZenohCfg:
    """How one process joins the system."""

    #: zenoh JSON5 configuration file read first, or None
    config_file: str | None = None
    #: "peer", "client" or "router"; None keeps the file's mode
    mode: str | None = "peer"
    #: endpoints to listen on
    listen: tuple[str, ...] = (ANY_LOOPBACK,)
    #: endpoints to connect to
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    #: first chunk of every key expression
    prefix: str = "blind"

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client", "router", None):
            raise ValueError(f"mode must be peer, client or router, got {self.mode!r}")
        if not all(ID_PATTERN.fullmatch(c) for c in self.prefix.split("/")):
            raise ValueError(f"prefix must be chunks of {ID_PATTERN.pattern}, got {self.prefix!r}")


@dataclass(frozen=True)
class Keys:
    """The key expressions of docs/protocol.md under one prefix."""

    prefix: str = "blind"

    def world(self, world: str, what: str) -> str:
        """`{p}/world/{world}/{what}`: observation, problem, truth or execute."""
        return f"{self.prefix}/world/{world}/{what}"

    def solve(self, planner: str) -> str:
        """`{p}/planner/{planner}/solve`."""
        return f"{self.prefix}/planner/{planner}/solve"

    def session(self, sid: str, what: str) -> str:
        """`{p}/session/{sid}/{what}`: candidate, result or status; sid may be `*`."""
        return f"{self.prefix}/session/{sid}/{what}"

    def critique(self, sid: str, critic: str) -> str:
        """`{p}/session/{sid}/critique/{critic}`: a critic puts only on the key of its own id (the
        secure router's access control enforces it); either may be `*`."""
        return f"{self.prefix}/session/{sid}/critique/{critic}"

    def alive(self, role: str, ident: str) -> str:
        """`{p}/alive/{role}/{id}`, the liveliness token of a process."""
        return f"{self.prefix}/alive/{role}/{ident}"

    def session_of(self, key: str) -> str:
        """The session id in a `{p}/session/{sid}/{what}` key; ValueError for another key."""
        head = f"{self.prefix}/session/"
        parts = key[len(head) :].split("/") if key.startswith(head) else []
        if len(parts) != 2 or not ID_PATTERN.fullmatch(parts[0]):
            raise ValueError(f"{quote(key)} is not a {head}<sid>/<what> key")
        return parts[0]

    def critique_of(self, key: str) -> tuple[str, str]:
        """(session id, critic id) of a `{p}/session/{sid}/critique/{critic}` key; ValueError for
        another key."""
        head = f"{self.prefix}/session/"
        parts = key[len(head) :].split("/") if key.startswith(head) else []
        if (
            len(parts) != 3
            or parts[1] != "critique"
            or not all(ID_PATTERN.fullmatch(p) for p in (parts[0], parts[2]))
        ):
            raise ValueError(f"{quote(key)} is not a {head}<sid>/critique/<critic> key")
        return parts[0], parts[2]


def build_config(cfg: ZenohCfg) -> zenoh.Config:
    """The zenoh.Config of cfg: the file (if any), then mode, endpoints and scouting."""
    import zenoh

    if cfg.config_file:
        conf = zenoh.Config.from_file(cfg.config_file)
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("scouting/gossip/enabled", "true")
    if cfg.mode is not None:
        conf.insert_json5("mode", json.dumps(cfg.mode))
    if cfg.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    if cfg.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    return conf


@contextmanager
def open_session(cfg: ZenohCfg) -> Iterator[zenoh.Session]:
    """A zenoh session that is closed however the block ends (an open one hangs exit)."""
    import zenoh

    # zenoh's threads inherit this mask, so SIGINT and SIGTERM go to the Python main thread
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        session = zenoh.open(build_config(cfg))
    except zenoh.ZError as err:  # the same text for every cause; zenoh's log has the reason
        where = ", ".join(cfg.connect) or (cfg.config_file or "the configured endpoints")
        raise RemoteError(
            f"cannot join the system through {where} ({err}); is the router or peer up, and do "
            "the credentials and certificates match?"
        ) from None
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    try:
        yield session
    finally:
        session.close()


def wait_for_signal(stop: threading.Event) -> None:
    """Block until stop is set, waking twice a second: a signal that the kernel hands to another
    thread only runs its Python handler once the main thread runs bytecode again."""
    while not stop.wait(0.5):
        pass


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM, so a process can leave its loop and close its session."""
    stop = threading.Event()

    def handler(signum: int, _frame: object) -> None:
        log.info("signal %d: shutting down", signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def alive(session: zenoh.Session, keys: Keys, role: str, ident: str, timeout: float) -> list[str]:
    """Ids of the live processes of a role matching ident (`*` for any), sorted; waits up to
    timeout s for one, since a process's declarations reach a new peer only after it connects."""
    prefix = keys.alive(role, "")
    deadline = time.monotonic() + timeout
    while True:
        replies = session.liveliness().get(keys.alive(role, ident), timeout=2.0)
        names = sorted({str(r.ok.key_expr)[len(prefix) :] for r in replies if r.ok is not None})
        if names:
            return names
        if time.monotonic() > deadline:
            raise RemoteError(f"no {keys.alive(role, ident)} alive after {timeout} s")
        time.sleep(0.2)


def die_with_parent() -> None:
    """Ask Linux to SIGTERM this process when its parent dies (no orphans); no-op elsewhere.

    Also unblocks SIGINT and SIGTERM, which a child started from a zenoh thread inherits blocked.
    """
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if sys.platform == "linux":
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def query(
    session: zenoh.Session,
    key: str,
    cls: type[M],
    request: Message | None = None,
    timeout: float = 10.0,
) -> M:
    """Get key (with request as payload) and decode the first reply; RemoteError otherwise."""
    payload = encode(request) if request is not None else None
    errors = []
    for reply in session.get(key, payload=payload, timeout=timeout):
        if reply.ok is not None:
            try:
                return decode(cls, reply.ok.payload.to_bytes())
            except MessageError as err:
                errors.append(f"bad reply: {err}")
        else:
            errors.append(reply.err.payload.to_string())
    raise RemoteError(f"get {key}: {'; '.join(errors) or f'no reply within {timeout} s'}")


def reply_with(query_: zenoh.Query, make: object, what: str) -> None:
    """Answer query_ with encode(make()), or with reply_err if make raises; never raises."""
    try:
        query_.reply(query_.key_expr, encode(make()))  # type: ignore[operator]
    except (MessageError, ValueError, KeyError, LookupError, RemoteError) as err:
        log.warning("%s %s: %s", what, query_.key_expr, err)
        query_.reply_err(str(err))
    except Exception as err:  # a zenoh callback swallows exceptions; report it to the asker
        log.exception("%s %s failed", what, query_.key_expr)
        query_.reply_err(f"{type(err).__name__}: {err}")
