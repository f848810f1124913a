"""The web critic's page (viser): what it shows, what the person clicks, and who may click.

Every viewer sees the same page; one holds the pen and only their clicks count (the others are
told they are read-only). Segments toggle good/bad by a click on their path in the 3-D view or on
their button; a table shows the labels about to be sent; Accept and Send critique hand the verdict
to `send`, the critic's one way to put a critique. viser runs callbacks on a thread pool, so the
page's state is guarded by one lock.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from blind_engine.loop.critique import Accept, Critique
from clients.console import segment_rows
from clients.critic_loop import verdict_text
from clients.web_geometry import pick_segment
from clients.web_pen import Pen
from clients.web_scene import (
    MOVING_ARM,
    ArmDrawing,
    draw_candidate,
    draw_segment,
    draw_world,
    interpolate,
    rgb,
)
from sim_scenes.pictures import segment_colour

if TYPE_CHECKING:
    import viser

    from blind_engine.map.occupancy import OccupancyGrid
    from services.messages import CandidateMsg, ResultMsg
    from sim_scenes.scene_spec import Scene


@dataclass(frozen=True)
class PageCfg:
    """How the page draws and picks."""

    #: how far from a segment's path a click may land and still pick it, radians of view
    pick_tolerance: float = 0.03
    #: frames per second of the arm moving along the trajectory (0: no animation)
    fps: float = 10.0
    #: waypoints per second the moving arm advances
    speed: float = 4.0
    #: most voxels drawn per kind (occupied, unknown), evenly thinned beyond
    max_points: int = 60_000
    #: the camera relative to the point it looks at, metres: from the robot's right, above
    camera_offset: tuple[float, float, float] = (-0.75, -2.4, 1.3)
    #: the point looked at relative to the middle of the gripper's start and goal, metres (a
    #: little beyond, so that the scene stands left of the panel)
    look_offset: tuple[float, float, float] = (0.25, 0.0, -0.275)
    #: vertical field of view, radians
    fov: float = 0.8


@dataclass(frozen=True, eq=False)
class View:
    """What the page draws a candidate over: the world's scene, observed map and robot."""

    scene: Scene | None
    grid: OccupancyGrid | None
    arm: ArmDrawing | None


Send = Callable[["CandidateMsg", "Accept | Critique"], None]
#: longest text from the network shown on the page, characters
TEXT_LIMIT = 160


def plain(text: str) -> str:
    """A text from the network as markdown that shows it literally, cut to TEXT_LIMIT."""
    cut = text if len(text) <= TEXT_LIMIT else text[: TEXT_LIMIT - 1] + "…"
    return "".join(f"\\{c}" if c in "\\`*_{}[]()<>#+-.!|~" else c for c in cut if c.isprintable())


def view_point(scene: Scene, cfg: PageCfg) -> tuple[np.ndarray, np.ndarray]:
    """Where the camera opens (position) and the point it looks at, framing start and goal."""
    middle = (scene.start_pose[:3, 3] + scene.goal_pose[:3, 3]) / 2
    look = middle + np.array(cfg.look_offset)
    return look + np.array(cfg.camera_offset), look


class CriticPage:
    """The page's GUI and scene, and the candidate a person is labelling."""

    def __init__(self, server: viser.ViserServer, cfg: PageCfg, send: Send, title: str) -> None:
        self.server, self.cfg, self._send = server, cfg, send
        self._lock = threading.RLock()
        self.pen = Pen()
        self.view = View(None, None, None)
        self.shown: CandidateMsg | None = None
        self.labels: list[bool] = []
        self.sent = False
        #: candidates of other sessions waiting for the one shown to be answered, by session
        self.waiting: dict[str, CandidateMsg] = {}
        self._pens: dict[int, tuple[viser.GuiMarkdownHandle, viser.GuiButtonHandle]] = {}
        self._arm: list[viser.FrameHandle] = []
        self._ghosts: list[viser.FrameHandle] = []
        self._buttons: list[viser.GuiButtonHandle] = []
        self._stop = threading.Event()
        gui = server.gui
        gui.configure_theme(show_share_button=False, control_width="large")
        gui.set_panel_label(title)
        self.status = gui.add_markdown("Waiting for a candidate.", order=0)
        self.folder = gui.add_folder("Segments (click a path or a button)", order=2)
        self.table = gui.add_html("", order=3)
        self.accept = gui.add_button("Accept", color="green", disabled=True, order=4)
        self.critique = gui.add_button("Send critique", color="blue", disabled=True, order=5)
        self.result = gui.add_markdown("", order=6)
        with gui.add_folder("View", order=7):
            self.play = gui.add_checkbox("Play the motion", initial_value=cfg.fps > 0)
            self.waypoint = gui.add_slider("Waypoint", 0.0, 1.0, 0.05, 0.0)
            self.ghosts = gui.add_checkbox("Arm at segment ends", initial_value=True)
            self.unknown = gui.add_checkbox("Unknown space", initial_value=False)
        self.accept.on_click(lambda e: self._verdict(e.client_id, accept=True))
        self.critique.on_click(lambda e: self._verdict(e.client_id, accept=False))
        self.waypoint.on_update(lambda _: self._pose_arm())
        self.ghosts.on_update(lambda _: self._show_ghosts())
        self.unknown.on_update(lambda _: self._draw_world())
        server.scene.on_click()(self._on_scene_click)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        if cfg.fps > 0:
            threading.Thread(target=self._animate, name="animation", daemon=True).start()

    # viewers and the pen

    def _on_connect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.pen.join(client.client_id)
            words = client.gui.add_markdown("", order=1)
            button = client.gui.add_button("Take the pen", order=1.5)
            button.on_click(lambda e: self._toggle_pen(e.client_id))
            self._pens[client.client_id] = (words, button)
            self._tell_pens()

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.pen.leave(client.client_id)
            self._pens.pop(client.client_id, None)
            self._tell_pens()

    def _toggle_pen(self, viewer: int) -> None:
        with self._lock:
            if self.pen.holder == viewer:
                self.pen.release(viewer)
            elif not self.pen.take(viewer):
                self._refuse(viewer)
            self._tell_pens()

    def _tell_pens(self) -> None:
        for viewer, (words, button) in list(self._pens.items()):
            words.content = self.pen.words(viewer)
            button.label = "Release the pen" if self.pen.holder == viewer else "Take the pen"

    def _refuse(self, viewer: int) -> None:
        client = self.server.get_clients().get(viewer)
        if client is not None:
            client.add_notification(
                "Read-only",
                f"viewer {self.pen.holder} holds the pen: nothing was changed",
                auto_close_seconds=4.0,
                color="red",
            )

    def _may_write(self, viewer: int) -> bool:
        """Whether viewer holds (or just took) the pen; tells them if not."""
        if self.pen.take(viewer):
            self._tell_pens()
            return True
        self._refuse(viewer)
        return False

    # candidates

    def set_view(self, view: View) -> None:
        """Draw the world of the candidates to come, and look at its start and goal."""
        with self._lock:
            self.view = view
            self._draw_world()
            self._arm = []
            self.server.scene.remove_by_name("/arm")
            if view.scene is None:
                return
            if view.arm is not None:
                q = view.scene.start_q
                self._arm = view.arm.add(self.server.scene, "/arm", q, MOVING_ARM, None, True)[1]
            position, look = view_point(view.scene, self.cfg)
            cameras = [self.server.initial_camera]
            cameras += [client.camera for client in self.server.get_clients().values()]
            for camera in cameras:
                camera.up, camera.fov = (0.0, 0.0, 1.0), self.cfg.fov
                camera.position, camera.look_at = position, look

    def _draw_world(self) -> None:
        with self._lock:
            view = self.view
            draw_world(
                self.server.scene, view.scene, view.grid, self.unknown.value, self.cfg.max_points
            )

    def offer(self, msg: CandidateMsg) -> None:
        """Show a new candidate at once, unless one of another session is being labelled (then
        it waits its turn); a newer one of the shown session replaces it."""
        with self._lock:
            busy = self.shown is not None and not self.sent
            if busy and msg.session != self.shown.session:
                self.waiting[msg.session] = msg
                self._say_status()
                return
            if busy:
                self.notify("Replaced", f"candidate {self.shown.iteration} was answered elsewhere")
            self._show(msg)

    def _show(self, msg: CandidateMsg) -> None:
        self.shown, self.labels, self.sent = msg, [True] * len(msg.segment_steps), False
        with self.server.atomic():
            self._ghosts = draw_candidate(self.server.scene, msg, self.labels, self.view.arm)
            self._show_ghosts()
            for button in self._buttons:
                button.remove()
            self._buttons = []
            for k in range(len(self.labels)):
                with self.folder:
                    button = self.server.gui.add_button(f"Segment {k + 1}: good", color="green")
                button.on_click(lambda e, k=k: self.toggle(e.client_id, k))
                self._buttons.append(button)
            self.waypoint.max = float(len(msg.trajectory) - 1)
            self.waypoint.value = 0.0
            self.accept.disabled = self.critique.disabled = False
            self._say_status()
            self._say_table()
        self._pose_arm()

    def toggle(self, viewer: int, k: int) -> None:
        """Flip segment k (0-based) between good and bad, if viewer holds the pen."""
        with self._lock:
            if self.shown is None or self.sent or not 0 <= k < len(self.labels):
                return
            if not self._may_write(viewer):
                return
            self.labels[k] = not self.labels[k]
            good = self.labels[k]
            self._buttons[k].label = f"Segment {k + 1}: {'good' if good else 'bad'}"
            self._buttons[k].color = "green" if good else "red"
            draw_segment(self.server.scene, self.shown, k, good)
            self._say_table()

    def _on_scene_click(self, event: viser.SceneClickEvent) -> None:
        with self._lock:
            msg = self.shown
            if msg is None or self.sent:
                return
            k = pick_segment(
                np.asarray(event.ray_origin),
                np.asarray(event.ray_direction),
                msg.ee_positions,
                msg.segment_steps,
                self.cfg.pick_tolerance,
            )
            if k is not None:
                self.toggle(event.client_id, k)

    def _verdict(self, viewer: int, accept: bool) -> None:
        with self._lock:
            msg = self.shown
            if msg is None or self.sent or not self._may_write(viewer):
                return
            labels = () if accept else tuple(self.labels)
            self._send(msg, Accept() if accept else Critique(labels))
            self._close_candidate()
            said = f"Sent for candidate {msg.iteration}: {verdict_text(labels)}."
            self.result.content = said
            if self.waiting:
                self._show(self.waiting.pop(next(iter(self.waiting))))
            else:
                self.status.content = f"{said} Waiting for the planner."

    def _close_candidate(self) -> None:
        """No more clicks on the candidate shown: it was answered, or its session ended."""
        self.sent = True
        self.accept.disabled = self.critique.disabled = True
        for button in self._buttons:
            button.disabled = True

    def ended(self, result: ResultMsg) -> None:
        """Show how a session ended (and forget a candidate of it that was waiting)."""
        with self._lock:
            self.waiting.pop(result.session, None)
            status = plain(result.status)
            words = (
                f"**Session {result.session} ended: {status}** "
                f"({result.teaching_effort} candidates shown, path {result.path_length:.2f} rad)"
            )
            if self.shown is not None and self.shown.session == result.session:
                self._close_candidate()
                self.status.content = words
            self.result.content = words
            self.notify("Session ended", f"{result.session}: {status}")

    def note(self, text: str) -> None:
        """Tell every viewer something about the session (e.g. that it is not alive)."""
        with self._lock:
            self.status.content = plain(text)

    def notify(self, title: str, body: str) -> None:
        """A notification on every viewer's page."""
        for client in self.server.get_clients().values():
            client.add_notification(title, body, auto_close_seconds=6.0)

    def _say_status(self) -> None:
        msg = self.shown
        if msg is None:
            return
        more = f" {len(self.waiting)} more session(s) waiting." if self.waiting else ""
        self.status.content = (
            f"**Candidate {msg.iteration}** of at most {msg.budget} · session {msg.session} · "
            f"world {msg.world} · {plain(msg.method)}. Mark the bad segments, then Send "
            f"critique, or Accept.{more}"
        )

    def _say_table(self) -> None:
        """The labels about to be sent, with the console's clearance and unknown share."""
        msg = self.shown
        rows = segment_rows(msg.ee_positions, msg.segment_steps, self.view.grid)
        cells = []
        for row, good in zip(rows, self.labels, strict=True):
            swatch = "#{:02x}{:02x}{:02x}".format(*rgb(segment_colour(row.index - 1)))
            clear = f"{row.clearance:.3f}" if np.isfinite(row.clearance) else "none"
            unknown = f"{row.unknown:.0%}" if np.isfinite(row.unknown) else "no map"
            label = "good" if good else "<b style='color:#d00'>bad</b>"
            cells.append(
                f"<tr><td><span style='color:{swatch}'>&#9632;</span> {row.index}</td>"
                f"<td>{row.steps[0]}-{row.steps[1]}</td><td>{clear}</td>"
                f"<td>{unknown}</td><td>{label}</td></tr>"
            )
        self.table.content = (
            "<table style='width:100%;font-size:0.85em'><tr><th>seg</th><th>steps</th>"
            "<th>clear m</th><th>unknown</th><th>label</th></tr>" + "".join(cells) + "</table>"
        )

    # the moving arm

    def _pose_arm(self) -> None:
        with self._lock:
            if self.shown is not None and self._arm and self.view.arm is not None:
                q = interpolate(self.shown.trajectory, float(self.waypoint.value))
                self.view.arm.move(self._arm, q)

    def _show_ghosts(self) -> None:
        with self._lock:
            for handle in self._ghosts:
                handle.visible = bool(self.ghosts.value)

    def _animate(self) -> None:
        while not self._stop.wait(1.0 / self.cfg.fps):
            with self._lock:
                if self.shown is None or not self.play.value:
                    continue
                last = len(self.shown.trajectory) - 1
                at = float(self.waypoint.value) + self.cfg.speed / self.cfg.fps
                self.waypoint.value = at if at <= last else 0.0

    def close(self) -> None:
        """Stop the animation."""
        self._stop.set()
