"""A critic of the tests in the test process: it answers each candidate meant for it by a fixed
rule of the iteration alone (segment 1 bad, accept from `accept_at` on), so that sessions with
the same seed get the same critiques; iterations in `held` go unanswered until released."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from services.messages import CandidateMsg, CritiqueMsg
from services.wire import decode, encode

if TYPE_CHECKING:
    import zenoh

    from services.zenoh_config import Keys


class ScriptedCritic:
    """Declares its liveliness token and answers on its own critique key."""

    def __init__(
        self, session: zenoh.Session, keys: Keys, ident: str, accept_at: int, held: set[int]
    ) -> None:
        self.session, self.keys, self.ident, self.accept_at = session, keys, ident, accept_at
        self.held = set(held)
        self._lock = threading.Lock()
        #: candidates seen, by session: iteration -> the last message
        self.seen: dict[str, dict[int, CandidateMsg]] = {}
        self._token = session.liveliness().declare_token(keys.alive("critic", ident))
        self._sub = session.declare_subscriber(keys.session("*", "candidate"), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        msg = decode(CandidateMsg, sample.payload.to_bytes())
        if msg.critic != self.ident:
            return
        with self._lock:
            self.seen.setdefault(msg.session, {})[msg.iteration] = msg
            if msg.iteration in self.held:
                return
        accept = msg.iteration >= self.accept_at
        labels = () if accept else (False,) + (True,) * (len(msg.segment_steps) - 1)
        critique = CritiqueMsg(msg.session, self.ident, msg.iteration, msg.digest, accept, labels)
        self.session.put(self.keys.critique(msg.session, self.ident), encode(critique))

    def release(self, iteration: int) -> None:
        """Answer iteration from its next put on."""
        with self._lock:
            self.held.discard(iteration)

    def close(self) -> None:
        self._sub.undeclare()
        self._token.undeclare()
