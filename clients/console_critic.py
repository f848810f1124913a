"""The console critic's terminal session: show each candidate of one session, read the person's
answer, repeat it back, and send it only once they confirm.

The terminal is read without blocking (select on stdin), so that what the planner says while the
person thinks is shown at once: the session's end (a critic timeout included), a newer candidate
answered elsewhere, or a planner that stopped answering.
"""

from __future__ import annotations

import os
import select
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from clients.console import (
    HELP,
    AnswerError,
    Help,
    Show,
    Verdict,
    format_segment,
    format_table,
    parse_answer,
    parse_confirmation,
    segment_rows,
)
from clients.critic_loop import CriticLoop, SessionWatch, session_state, verdict_text
from clients.world_view import world_view
from services.messages import CandidateMsg, ResultMsg
from sim_scenes.pictures import draw_candidate

if TYPE_CHECKING:
    import threading

    import zenoh

    from blind_engine.map.occupancy import OccupancyGrid
    from services.zenoh_config import Keys
    from sim_scenes.scene_spec import Scene


@dataclass(frozen=True)
class ConsoleCfg:
    """How the console critic waits and where it writes its pictures."""

    #: folder for the candidate pictures
    out: Path = Path("out/console")
    #: seconds to wait for a session that no planner knows (yet) before giving up
    wait: float = 60.0
    #: seconds between status checks of the session
    status_period: float = 5.0


class LineReader:
    """Whole lines from a file descriptor, waiting at most a timeout for each (no blocking read)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._buffer = b""

    def read(self, timeout: float) -> str | None:
        """The next line without its newline, or None after timeout; EOFError at end of input."""
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buffer:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                return None
            chunk = os.read(self.fd, 4096)
            if not chunk:
                if self._buffer:
                    chunk = b"\n"
                else:
                    raise EOFError
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line.decode("utf-8", errors="replace")


def say(text: str) -> None:
    """Print text at once (the person is waiting for it)."""
    print(text, flush=True)


def prompt(text: str) -> None:
    """Show a prompt without ending the line."""
    print(text, end="", flush=True)


class ConsoleCritic:
    """One person's critic of one session in this terminal."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        critic_id: str,
        sid: str,
        cfg: ConsoleCfg,
        stop: threading.Event,
    ) -> None:
        self.session, self.keys, self.sid, self.cfg, self.stop = session, keys, sid, cfg, stop
        self.critic_id = critic_id
        self.reader = LineReader(sys.stdin.fileno())
        self._worlds: dict[str, tuple[Scene | None, OccupancyGrid | None]] = {}
        #: the candidate being answered, and the verdict read for it but not yet confirmed
        self.current: CandidateMsg | None = None
        self.pending: Verdict | None = None

    def wait_until_alive(self) -> bool:
        """Whether a planner knows the session, saying so while none does (up to cfg.wait s)."""
        deadline = time.monotonic() + self.cfg.wait
        said = ""
        while not self.stop.is_set():
            state = session_state(self.session, self.keys, self.sid, timeout=2.0)
            if state.alive:
                return True
            if state.reason != said:
                said = state.reason
                say(
                    f"session {self.sid} is not (yet) alive: {state.reason}; waiting up to "
                    f"{self.cfg.wait:.0f} s for it"
                )
            if time.monotonic() > deadline:
                say(f"gave up: no planner knows session {self.sid} after {self.cfg.wait:.0f} s")
                return False
            self.stop.wait(1.0)
        return False

    def run(self) -> int:
        """Answer the session's candidates until it ends (0 if it succeeded, 1 if not), the input
        ends (0) or the person interrupts (130)."""
        loop = CriticLoop(self.session, self.keys, self.critic_id, self.sid)
        watch = SessionWatch(self.session, self.keys, self.sid, self.cfg.status_period)
        said = ""
        try:
            while not self.stop.is_set():
                item = loop.poll(0.0)
                if isinstance(item, ResultMsg):
                    return self._ended(item)
                if isinstance(item, CandidateMsg):
                    self._show(item)
                state = watch.latest
                if state is not None and state.result is not None:
                    return self._ended(state.result)
                if state is not None and state.reason != said:  # "" again once it answers
                    said = state.reason
                    if said:
                        say(f"\nno planner answers for session {self.sid}: {said}; waiting")
                        self._prompt()
                try:
                    line = self.reader.read(0.2)
                except EOFError:
                    say("\nend of input: left the session")
                    return 0
                if line is not None:
                    self._answer(line, loop)
        finally:
            watch.close()
            loop.close()
        if self.current is not None:
            say("\nleft the session without answering")
            return 130
        return 0

    def _ended(self, result: ResultMsg) -> int:
        say(f"\nsession {result.session} ended: {result.status}")
        return 0 if result.success else 1

    def _prompt(self) -> None:
        if self.current is not None:
            prompt("send it? yes / undo> " if self.pending is not None else "critique> ")

    def _show(self, msg: CandidateMsg) -> None:
        """Print the candidate's table and picture, and ask for a critique."""
        if self.current is not None:
            say(f"\ncandidate {self.current.iteration} was answered elsewhere")
        self.current, self.pending = msg, None
        if msg.world not in self._worlds:
            self._worlds[msg.world] = world_view(self.session, self.keys, msg.world)
        scene, grid = self._worlds[msg.world]
        rows = segment_rows(msg.ee_positions, msg.segment_steps, grid)
        picture = draw_candidate(
            self.cfg.out / f"{msg.session}-{msg.iteration:02d}.png",
            f"session {msg.session}, candidate {msg.iteration}",
            msg.trajectory,
            msg.segment_steps,
            msg.ee_positions,
            scene,
            grid,
        )
        say(
            f"\ncandidate {msg.iteration} of at most {msg.budget} ({msg.method}, "
            f"world {msg.world})\n{format_table(rows)}\npicture: {picture}"
        )
        self._prompt()

    def _answer(self, line: str, loop: CriticLoop) -> None:
        """Handle one line the person typed."""
        msg = self.current
        if msg is None:
            say("no candidate to answer yet: waiting for the planner")
            return
        try:
            if self.pending is not None:
                self._confirm(parse_confirmation(line), msg, loop)
                return
            answer = parse_answer(line, len(msg.segment_steps))
        except AnswerError as err:
            say(str(err))
            self._prompt()
            return
        if isinstance(answer, Help):
            say(HELP)
        elif isinstance(answer, Show):
            say(format_segment(answer.index, msg.trajectory, msg.ee_positions, msg.segment_steps))
        else:
            self.pending = answer
            say(f"about to send for candidate {msg.iteration}: {verdict_text(answer.labels)}")
        self._prompt()

    def _confirm(self, send: bool, msg: CandidateMsg, loop: CriticLoop) -> None:
        from blind_engine.loop.critique import Accept, Critique

        verdict, self.pending = self.pending, None
        if not send:
            say("not sent: answer again")
            self._prompt()
            return
        assert verdict is not None
        loop.send(msg, Accept() if verdict.accept else Critique(verdict.labels))
        self.current = None
        say(
            f"sent for candidate {msg.iteration}: {verdict_text(verdict.labels)}; "
            "waiting for the planner"
        )
