"""The critic's side of the protocol: receive a session's candidates on a zenoh thread, review
each once on the caller's thread, put the critique, and put it again when the candidate is
repeated (its critique was lost). The oracle and the console critics run on it."""

from __future__ import annotations

import logging
import queue
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import TYPE_CHECKING

from services.messages import CandidateMsg, CritiqueMsg, ResultMsg
from services.wire import MessageError, decode, encode, quote
from services.zenoh_config import Keys, RemoteError, query

if TYPE_CHECKING:
    import threading

    import zenoh

    from blind_engine.loop.critique import Accept, Candidate, Critique

log = logging.getLogger(__name__)

#: a review of one candidate: a verdict, or None to leave it unanswered (not ours, or the person
#: left)
Review = Callable[[CandidateMsg], "Accept | Critique | None"]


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


#: candidates and results waiting to be reviewed; more are dropped (and counted in the log)
INBOX: int = 64
#: critiques remembered for re-putting, by candidate digest (the oldest are forgotten)
ANSWERED: int = 1024


class CriticLoop:
    """Receives candidates on a zenoh thread; reviews them one at a time on the caller's thread.

    Only candidates addressed to this critic are reviewed. A critique names the digest of the
    candidate it judged and is remembered by that digest, never by (session, iteration) alone,
    so a forged candidate cannot make the critic answer a real one it has not seen.
    """

    def __init__(self, session: zenoh.Session, keys: Keys, critic_id: str, sessions: str) -> None:
        """Review candidates of `sessions` (a session id or `*`)."""
        self.session = session
        self.keys = keys
        self.critic_id = critic_id
        self.inbox: queue.Queue[tuple[float, CandidateMsg | ResultMsg]] = queue.Queue(INBOX)
        #: critique sent per candidate digest, and when
        self.answered: OrderedDict[str, tuple[float, bytes]] = OrderedDict()
        self.dropped = 0
        self._subs = [
            session.declare_subscriber(keys.session(sessions, "candidate"), self._on_candidate),
            session.declare_subscriber(keys.session(sessions, "result"), self._on_result),
        ]

    def _take(self, sample: zenoh.Sample, cls: type[CandidateMsg | ResultMsg]) -> None:
        try:
            item = decode(cls, sample.payload.to_bytes())
        except MessageError as err:
            log.warning("dropped a put on %s: %s", quote(str(sample.key_expr)), err)
            return
        if isinstance(item, CandidateMsg) and item.critic != self.critic_id:
            return  # another critic's
        try:
            self.inbox.put_nowait((time.monotonic(), item))
        except queue.Full:
            self.dropped += 1
            log.warning(
                "inbox full: dropped a put on %s (%d so far)", sample.key_expr, self.dropped
            )

    def _on_candidate(self, sample: zenoh.Sample) -> None:
        self._take(sample, CandidateMsg)

    def _on_result(self, sample: zenoh.Sample) -> None:
        self._take(sample, ResultMsg)

    def serve(self, review: Review, stop: threading.Event, until_result: bool = False) -> int:
        """Review candidates until stop is set (or, with until_result, the first result)."""
        while not stop.is_set():
            try:
                received, item = self.inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            if isinstance(item, ResultMsg):
                if until_result:
                    print(f"session {item.session} ended: {item.status}", flush=True)
                    return 0 if item.success else 1
                continue
            digest = item.digest
            if digest not in self.answered:
                verdict = review(item)
                if verdict is None:
                    continue
                labels = getattr(verdict, "labels", ())
                critique = CritiqueMsg(
                    item.session, self.critic_id, item.iteration, digest, not labels, labels
                )
                self.answered[digest] = (time.monotonic(), encode(critique))
                while len(self.answered) > ANSWERED:
                    self.answered.popitem(last=False)
            elif received < self.answered[digest][0]:
                continue  # put again while we were reviewing it: answered already
            self.answered.move_to_end(digest)
            key = self.keys.critique(item.session, self.critic_id)
            self.session.put(key, self.answered[digest][1])
        return 0

    def close(self) -> None:
        """Undeclare the subscribers."""
        for sub in self._subs:
            sub.undeclare()


def to_candidate(msg: CandidateMsg) -> Candidate:
    """The blind_engine Candidate of a wire candidate."""
    from blind_engine.loop.critique import Candidate

    return Candidate(
        msg.iteration, msg.trajectory, tuple(map(tuple, msg.segment_steps)), msg.ee_positions
    )
