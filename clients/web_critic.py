"""The web critic: a viser page on which people critique one session's candidates (or every
session of a world that names this critic), speaking the same protocol as the console through
`CriticLoop`.

The main thread takes candidates and results from the loop and hands them to the page; the page's
callbacks (viser's threads) send the verdicts. What the network sends is checked before it is
drawn (`refusal`), so that a candidate cannot make the page do unbounded work, and nothing a
message does stops the process.
"""

from __future__ import annotations

import logging
import socket
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from clients.critic_loop import CriticLoop, SessionWatch
from clients.web_page import CriticPage, PageCfg, View
from clients.web_scene import ArmDrawing
from clients.world_view import world_view
from services.messages import CandidateMsg, ResultMsg

if TYPE_CHECKING:
    import threading

    import zenoh

    from services.zenoh_config import Keys

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class WebCriticCfg:
    """Where the page is served, what it opens on, and the most a candidate may ask of it."""

    #: address the page listens on (0.0.0.0: every interface, for critics on other machines)
    host: str = "127.0.0.1"
    #: TCP port of the page (0: any free port; a busy one is skipped for the next free one)
    port: int = 8080
    page: PageCfg = field(default_factory=PageCfg)
    #: candidates with more segments are refused (a button and a path each), count
    max_segments: int = 64
    #: candidates with more waypoints are refused, count
    max_waypoints: int = 5000
    #: seconds between status checks of the session (with --session)
    status_period: float = 5.0

    def __post_init__(self) -> None:
        if not (0 <= self.port <= 65535 and self.max_segments >= 1 and self.max_waypoints >= 2):
            raise ValueError(
                f"need 0 <= port <= 65535, max_segments >= 1 and max_waypoints >= 2, got "
                f"{self.port}, {self.max_segments}, {self.max_waypoints}"
            )


def refusal(msg: CandidateMsg, view: View, cfg: WebCriticCfg) -> str:
    """Why the page will not show a candidate ("" if it will)."""
    if len(msg.segment_steps) > cfg.max_segments:
        return f"{len(msg.segment_steps)} segments, more than the {cfg.max_segments} shown"
    if len(msg.trajectory) > cfg.max_waypoints:
        return f"{len(msg.trajectory)} waypoints, more than the {cfg.max_waypoints} shown"
    if view.scene is not None and tuple(msg.joint_names) != view.scene.robot.joint_names:
        return f"joints {list(msg.joint_names)} are not the robot's {view.scene.robot.joint_names}"
    return ""


class WebCritic:
    """The page and the protocol loop of one `blind critic web` process."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        critic_id: str,
        sid: str | None,
        world: str | None,
        cfg: WebCriticCfg,
    ) -> None:
        """Review session sid, or (sid None) the sessions of world that name critic_id."""
        import viser

        self.session, self.keys, self.critic_id, self.cfg = session, keys, critic_id, cfg
        self.sid, self.world = sid, world
        self.loop = CriticLoop(session, keys, critic_id, sid or "*")
        self.server = viser.ViserServer(host=cfg.host, port=cfg.port, verbose=False)
        self.server.scene.set_up_direction("+z")
        # lit by plain lights without shadows or an environment map: a frame costs a third as
        # much, which keeps the page smooth on software rendering (measured with SwiftShader)
        self.server.scene.configure_environment_map(None)
        self.server.scene.configure_default_lights(cast_shadow=False)
        self.server.scene.add_light_hemisphere(
            "/light", sky_color=(255, 255, 255), ground_color=(120, 120, 130), intensity=2.5
        )
        title = f"BLIND critic: session {sid}" if sid else f"BLIND critic: world {world}"
        self.page = CriticPage(self.server, cfg.page, self.loop.send, title)
        self.view_world: str | None = None
        #: sessions whose candidates this page showed (their results are shown too)
        self.sessions: set[str] = {sid} if sid else set()

    @property
    def url(self) -> str:
        """Where the page is (by this machine's name when it listens on every interface)."""
        host = socket.gethostname() if self.cfg.host in ("0.0.0.0", "::") else self.cfg.host
        return f"http://{host}:{self.server.get_port()}/"

    def _view(self, world: str) -> View:
        """The world's scene, map and robot (queried once per world)."""
        scene, grid = world_view(self.session, self.keys, world)
        self.view_world = world
        return View(scene, grid, ArmDrawing(scene.robot) if scene is not None else None)

    def serve(self, stop: threading.Event) -> int:
        """Serve the page until stop is set."""
        if self.world is not None:
            self.page.set_view(self._view(self.world))
        watch = (
            SessionWatch(self.session, self.keys, self.sid, self.cfg.status_period)
            if self.sid
            else None
        )
        said, ended = "", False
        try:
            while not stop.is_set():
                item = self.loop.poll(0.2)
                try:
                    if isinstance(item, CandidateMsg):
                        self._candidate(item)
                    elif isinstance(item, ResultMsg) and item.session in self.sessions:
                        ended = True
                        self._ended(item)
                except Exception:  # one message must not end the page: log it with its context
                    kind = type(item).__name__
                    log.exception("could not show a %s of session %s", kind, item.session)
                    self.page.note("A message of the planner could not be shown; see the log.")
                state = watch.latest if watch is not None else None
                if state is None:
                    continue
                if state.result is not None and not ended:
                    ended = True
                    self._ended(state.result)
                if state.reason != said:
                    said = state.reason
                    if said:
                        text = f"session {self.sid} is not (yet) alive: {said}; waiting for it"
                        print(text, flush=True)
                        self.page.note(text)
        finally:
            if watch is not None:
                watch.close()
            self.loop.close()
            self.page.close()
            self.server.stop()
        return 0

    def _candidate(self, msg: CandidateMsg) -> None:
        if self.sid is None and (msg.world != self.world or msg.critic != self.critic_id):
            return
        if self.sid is not None and self.view_world not in (None, msg.world):
            log.warning(
                "candidate of %s names world %s, not %s", msg.session, msg.world, self.view_world
            )
            return
        if self.view_world is None:
            self.page.set_view(self._view(msg.world))
        reason = refusal(msg, self.page.view, self.cfg)
        if reason:
            text = f"candidate {msg.iteration} of session {msg.session} not shown: {reason}"
            log.warning(text)
            self.page.note(text)
            return
        self.sessions.add(msg.session)
        print(f"candidate {msg.iteration} of session {msg.session} shown", flush=True)
        self.page.offer(msg)

    def _ended(self, result: ResultMsg) -> None:
        print(f"session {result.session} ended: {result.status}", flush=True)
        self.page.ended(result)
