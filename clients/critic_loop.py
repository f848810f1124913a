"""The critic's side of the protocol, shared by every critic (oracle, console, web page).

`CriticLoop` receives a session's candidates and results on a zenoh thread and hands each new
candidate addressed to this critic out once (`poll`); `send` puts a critique on the key of the
critic's own id, naming the candidate's digest (the one place critiques are put), and keeps it,
so that when the planner puts the candidate again (its critique was lost) `poll` puts the same
critique again. Nothing here blocks on a person: a UI polls between its own events.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from services.messages import CandidateMsg, CritiqueMsg, ResultMsg, StatusMsg
from services.wire import ID_PATTERN, MessageError, decode, encode, quote
from services.zenoh_config import Keys, RemoteError, query

if TYPE_CHECKING:
    import zenoh

    from blind_engine.loop.critique import Accept, Candidate, Critique

log = logging.getLogger(__name__)

#: a review of one candidate: a verdict, or None to leave it unanswered (not ours, or the person
#: left)
Review = Callable[[CandidateMsg], "Accept | Critique | None"]


class AnsweredError(RuntimeError):
    """A critique was sent for a candidate that has one already."""


def wait_query(
    session: zenoh.Session, key: str, cls: type, stop: threading.Event, timeout: float
) -> object:
    """Query key until it answers (a service may start later), at most timeout seconds."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return query(session, key, cls, timeout=2.0)
        except RemoteError as err:
            if stop.is_set() or time.monotonic() > deadline:
                raise RemoteError(f"{err} (gave up after {timeout} s)") from err
            log.info("waiting for %s: %s", key, err)
            stop.wait(0.5)


def verdict_text(labels: tuple[bool, ...]) -> str:
    """A verdict in words with the critics' 1-based numbers: `accept`, or `bad 2 3; good 1 4`."""
    if not labels:
        return "accept"
    bad = " ".join(str(k + 1) for k, good in enumerate(labels) if not good) or "none"
    good = " ".join(str(k + 1) for k, good in enumerate(labels) if good) or "none"
    return f"bad {bad}; good {good}"


#: candidates and results waiting to be handed out; more are dropped (and counted in the log)
INBOX: int = 64
#: candidates remembered, by digest: handed out and not answered yet, or answered (the
#: critique kept for re-putting); the oldest are forgotten
REMEMBERED: int = 1024


class CriticLoop:
    """Candidates addressed to this critic and results of `sessions` (a session id or `*`), each
    new candidate handed out once.

    Candidates are known by their digest, never by (session, iteration) alone: a critique names
    the digest of the candidate judged, and a forged candidate can neither make the critic
    answer a real one it has not seen nor hide the real one behind a higher iteration.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, critic_id: str, sessions: str) -> None:
        self.session = session
        self.keys = keys
        self.critic_id = critic_id
        self.inbox: queue.Queue[tuple[float, CandidateMsg | ResultMsg]] = queue.Queue(INBOX)
        self.dropped = 0
        self._lock = threading.Lock()
        #: per digest: the candidate's session, and the critique sent (time, payload) or None
        self._known: OrderedDict[str, tuple[str, tuple[float, bytes] | None]] = OrderedDict()
        self._subs = [
            session.declare_subscriber(keys.session(sessions, "candidate"), self._on_candidate),
            session.declare_subscriber(keys.session(sessions, "result"), self._on_result),
        ]

    def _on_candidate(self, sample: zenoh.Sample) -> None:
        self._receive(sample, CandidateMsg)

    def _on_result(self, sample: zenoh.Sample) -> None:
        self._receive(sample, ResultMsg)

    def _receive(self, sample: zenoh.Sample, cls: type[CandidateMsg | ResultMsg]) -> None:
        try:
            msg = decode(cls, sample.payload.to_bytes())
            sid = self.keys.session_of(str(sample.key_expr))
            if msg.session != sid:
                raise MessageError(f"session {quote(msg.session)} put on the key of {sid!r}")
        except (MessageError, ValueError) as err:
            log.warning("dropped a put on %s: %s", quote(str(sample.key_expr)), err)
            return
        if isinstance(msg, CandidateMsg) and msg.critic != self.critic_id:
            return  # another critic's
        try:
            self.inbox.put_nowait((time.monotonic(), msg))
        except queue.Full:
            self.dropped += 1
            log.warning("inbox full: dropped a put on %s (%d so far)", sid, self.dropped)

    def _remember(self, digest: str, sid: str, sent: tuple[float, bytes] | None) -> None:
        self._known[digest] = (sid, sent)
        self._known.move_to_end(digest)
        while len(self._known) > REMEMBERED:
            self._known.popitem(last=False)

    def poll(self, timeout: float) -> CandidateMsg | ResultMsg | None:
        """The next candidate not handed out before, or a result; None after timeout seconds.

        A candidate put again after its critique was sent gets that critique again; a repeat of
        one handed out and not answered yet is skipped.
        """
        deadline = time.monotonic() + timeout
        while True:
            try:
                received, item = self.inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            if isinstance(item, ResultMsg):
                with self._lock:
                    for digest in [d for d, (s, _) in self._known.items() if s == item.session]:
                        del self._known[digest]
                return item
            digest = item.digest
            with self._lock:
                known = self._known.get(digest)
                if known is None:
                    self._remember(digest, item.session, None)
                    return item
                sent = known[1]
            if sent is not None and received >= sent[0]:  # not a put that came while answering
                self.session.put(self.keys.critique(item.session, self.critic_id), sent[1])

    def send(self, msg: CandidateMsg, verdict: Accept | Critique) -> CritiqueMsg:
        """Put the critique of a candidate, naming its digest; AnsweredError if it has one."""
        from blind_engine.loop.critique import Accept

        labels = () if isinstance(verdict, Accept) else tuple(verdict.labels)
        digest = msg.digest
        critique = CritiqueMsg(
            msg.session, self.critic_id, msg.iteration, digest, not labels, labels
        )
        payload = encode(critique)
        with self._lock:
            known = self._known.get(digest)
            if known is not None and known[1] is not None:
                raise AnsweredError(f"candidate {msg.iteration} of {msg.session} has a critique")
            self._remember(digest, msg.session, (time.monotonic(), payload))
        self.session.put(self.keys.critique(msg.session, self.critic_id), payload)
        return critique

    def serve(self, review: Review, stop: threading.Event) -> int:
        """Review each candidate on this thread until stop is set (the oracle's loop)."""
        while not stop.is_set():
            item = self.poll(0.2)
            if isinstance(item, CandidateMsg):
                verdict = review(item)
                if verdict is not None:
                    self.send(item, verdict)
        return 0

    def close(self) -> None:
        """Undeclare the subscribers."""
        for sub in self._subs:
            sub.undeclare()


@dataclass(frozen=True)
class SessionState:
    """What the planners say of a session: `running`, `finished` (with its result), `unknown`
    (a planner answered that it has no such session) or `silent` (no planner answered)."""

    state: str
    #: the planner's words for unknown and silent, empty otherwise
    reason: str = ""
    #: last candidate shown, 0 before the first
    iteration: int = 0
    result: ResultMsg | None = None

    @property
    def alive(self) -> bool:
        """Whether a planner runs or ran the session."""
        return self.state in ("running", "finished")


def session_state(session: zenoh.Session, keys: Keys, sid: str, timeout: float) -> SessionState:
    """Ask the planners for session sid's status (`{p}/session/{sid}/status`)."""
    try:
        status = query(session, keys.session(sid, "status"), StatusMsg, timeout=timeout)
    except RemoteError as err:
        said = str(err).partition(": ")[2]
        return SessionState("silent" if "no reply" in said else "unknown", said)
    return SessionState(status.state, "", status.iteration, status.result)


def checked_id(ident: str, what: str) -> str:
    """ident if it is one key chunk (docs/protocol.md); ValueError naming `what` otherwise."""
    if not ID_PATTERN.fullmatch(ident):
        raise ValueError(f"{what} id must match {ID_PATTERN.pattern}, got {quote(ident)}")
    return ident


def to_candidate(msg: CandidateMsg) -> Candidate:
    """The blind_engine Candidate of a wire candidate."""
    from blind_engine.loop.critique import Candidate

    return Candidate(
        msg.iteration, msg.trajectory, tuple(map(tuple, msg.segment_steps)), msg.ee_positions
    )


class SessionWatch:
    """The status of one session, asked for every `period` seconds on a thread of its own, so
    that a critic learns of an end it missed, or of a planner that vanished, without blocking."""

    def __init__(self, session: zenoh.Session, keys: Keys, sid: str, period: float) -> None:
        self._ask = lambda: session_state(session, keys, sid, timeout=min(period, 5.0))
        self._period = period
        self._stop = threading.Event()
        self.latest: SessionState | None = None
        self._thread = threading.Thread(target=self._run, name=f"status-{sid}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.latest = self._ask()
            self._stop.wait(self._period)

    def close(self) -> None:
        """Stop asking."""
        self._stop.set()
        self._thread.join(10.0)
