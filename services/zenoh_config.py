"""The one place that turns a process's zenoh settings into a session, and the plumbing they share.

Defaults (docs/protocol.md): peer mode, multicast scouting off, gossip on, listen on any free
loopback port, connect to `tcp/127.0.0.1:7447` (the command-line options that set them are in
`clients.cli_args`).
"""

from __future__ import annotations

import ctypes
import json
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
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


class StopRequested(Exception):  # noqa: N818 (not an error: the person asked to stop)
    """A wait was given up because its stop event was set (Ctrl-C, SIGTERM)."""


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
    closed = threading.Event()
    if cfg.connect and cfg.mode != "router":
        threading.Thread(
            target=_watch_rendezvous, args=(session, cfg.connect, closed), daemon=True
        ).start()
    try:
        yield session
    finally:
        closed.set()
        session.close()


#: seconds before a process that reaches no peer or router says so, and between reminders
RENDEZVOUS_GRACE: float = 5.0
RENDEZVOUS_REMINDER: float = 60.0


def _watch_rendezvous(
    session: zenoh.Session, endpoints: tuple[str, ...], closed: threading.Event
) -> None:
    """Say (in the log) what a process waits for while it reaches no peer or router: in peer
    mode the process that listens on the connect endpoint (the world, by default) is the only
    rendezvous, and one started after it stopped would otherwise wait in silence."""
    wait, warned = RENDEZVOUS_GRACE, False
    while not closed.wait(wait):
        try:
            connected = bool(session.info.peers_zid() or session.info.routers_zid())
        except Exception:  # the session is closing
            return
        if connected:
            if warned:
                log.warning("connected through %s", ", ".join(endpoints))
            wait, warned = RENDEZVOUS_GRACE, False
        else:
            log.warning(
                "reaching no peer or router: waiting for a process listening on %s (the world or "
                "a router; in peer mode the others connect through it)",
                ", ".join(endpoints),
            )
            wait, warned = RENDEZVOUS_REMINDER, True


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


def alive(
    session: zenoh.Session,
    keys: Keys,
    role: str,
    ident: str,
    timeout: float,
    stop: threading.Event | None = None,
    settle: float = 0.0,
) -> list[str]:
    """Ids of the live processes of a role matching ident (`*` for any), sorted; waits up to
    timeout s for one, since a process's declarations reach a new peer only after it connects
    (StopRequested as soon as stop is set). With settle > 0, asks again settle s later until
    two answers agree (within timeout): a new peer meets the others one by one, so its first
    answer may lack some."""
    import zenoh

    prefix = keys.alive(role, "")
    deadline = time.monotonic() + timeout
    seen: set[str] = set()
    while True:
        replies: queue.Queue[zenoh.Reply | None] = queue.Queue()
        handler = zenoh.handlers.Callback(replies.put, lambda put=replies.put: put(None))
        session.liveliness().get(keys.alive(role, ident), handler, timeout=2.0)
        names: set[str] = set()
        while (reply := _next(replies, stop)) is not None:
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr)[len(prefix) :])
        if names and (settle <= 0 or names == seen or time.monotonic() > deadline):
            return sorted(names)
        if not names and time.monotonic() > deadline:
            alone = not (session.info.peers_zid() or session.info.routers_zid())
            hint = " (this process reaches no peer or router: is the world or router up?)"
            raise RemoteError(
                f"no {keys.alive(role, ident)} alive after {timeout} s{hint if alone else ''}"
            )
        seen, pause = names, settle if names else 0.2
        if stop is None:
            time.sleep(pause)
        elif stop.wait(pause):
            raise StopRequested(f"stopped while waiting for {keys.alive(role, ident)}")


def _next(replies: queue.Queue, stop: threading.Event | None) -> object:
    """The next item of a reply queue, waiting in Python (StopRequested when stop is set)."""
    while True:
        try:
            return replies.get(timeout=0.1)
        except queue.Empty:
            if stop is not None and stop.is_set():
                raise StopRequested("stopped while waiting for a reply") from None


def die_with_parent() -> None:
    """Ask Linux to SIGTERM this process when its parent dies (no orphans); no-op elsewhere.

    Also unblocks SIGINT and SIGTERM, which a child started from a zenoh thread inherits blocked.
    """
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if sys.platform == "linux":
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def ask(
    session: zenoh.Session,
    key: str,
    deliver: Callable[[zenoh.Reply | None], None],
    request: Message | None = None,
    timeout: float = 10.0,
) -> None:
    """Get key without waiting: `deliver` gets each reply, then None when the get is over."""
    import zenoh

    payload = encode(request) if request is not None else None
    handler = zenoh.handlers.Callback(deliver, lambda: deliver(None))
    session.get(key, handler, payload=payload, timeout=timeout)


def query(
    session: zenoh.Session,
    key: str,
    cls: type[M],
    request: Message | None = None,
    timeout: float = 10.0,
    stop: threading.Event | None = None,
) -> M:
    """Get key (with request as payload) and decode the first reply; RemoteError otherwise, and
    StopRequested as soon as stop is set (the wait is in Python, so signal handlers run)."""
    replies: queue.Queue[zenoh.Reply | None] = queue.Queue()
    ask(session, key, replies.put, request, timeout)
    errors = []
    while (reply := _next(replies, stop)) is not None:
        if reply.ok is not None:
            try:
                return decode(cls, reply.ok.payload.to_bytes())
            except MessageError as err:
                errors.append(f"bad reply: {err}")
        else:
            errors.append(reply.err.payload.to_string())
    raise RemoteError(f"get {key}: {'; '.join(errors) or f'no reply within {timeout} s'}")


class Presence:
    """The ids of one role that hold a liveliness token now, kept current by a liveliness
    subscriber (with the tokens already there when it is declared)."""

    def __init__(self, session: zenoh.Session, keys: Keys, role: str) -> None:
        self._prefix = keys.alive(role, "")
        self._lock = threading.Lock()
        self._ids: set[str] = set()
        self._sub = session.liveliness().declare_subscriber(
            keys.alive(role, "*"), self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        import zenoh

        ident = str(sample.key_expr)[len(self._prefix) :]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._ids.add(ident)
            else:
                self._ids.discard(ident)

    def __contains__(self, ident: object) -> bool:
        with self._lock:
            return ident in self._ids

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._sub.undeclare()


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
