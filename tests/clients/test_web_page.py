"""The web page's state on a real viser server, without a browser: a verdict goes out once and
only from the pen, candidates of other sessions wait their turn, and the arm moves."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from blind_engine.loop.critique import Accept, Critique
from blind_engine.robot.frames import FrameKinematics
from clients.web_page import CriticPage, PageCfg, View
from clients.web_scene import ArmDrawing
from services.messages import CandidateMsg, ResultMsg
from sim_scenes.scene import make_scene


class Sent(list):
    """The verdicts a page handed out."""

    def __call__(self, msg: CandidateMsg, verdict: Accept | Critique) -> None:
        self.append((msg.session, msg.iteration, verdict))


@pytest.fixture(scope="module")
def view() -> View:
    scene = make_scene("box", 0)
    return View(scene, None, ArmDrawing(scene.robot))


@pytest.fixture
def page(view: View) -> Iterator[tuple[CriticPage, Sent]]:
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    sent = Sent()
    page = CriticPage(server, PageCfg(fps=20.0, speed=10.0), sent, "test")
    page.set_view(view)
    try:
        yield page, sent
    finally:
        page.close()
        server.stop()


def candidate(view: View, session: str, iteration: int) -> CandidateMsg:
    scene = view.scene
    trajectory = np.linspace(scene.start_q, scene.goal_q, 13)
    ee = FrameKinematics(scene.robot).poses(trajectory)[:, :3, 3]
    steps = np.array([[0, 4], [4, 8], [8, 12]])
    joints = scene.robot.joint_names
    return CandidateMsg(session, "box0", "web", "p1", "blind", iteration, 20, joints, trajectory,
                        steps, ee)  # fmt: skip


def test_a_verdict_goes_out_once_and_only_from_the_pen(
    page: tuple[CriticPage, Sent], view: View
) -> None:
    page, sent = page
    page.pen.join(0)
    page.pen.join(1)
    page.offer(candidate(view, "s1", 1))
    assert len(page._buttons) == 3 and not page.accept.disabled
    page.toggle(1, 1)  # read-only viewer: refused
    assert page.labels == [True, True, True]
    page.toggle(0, 1)
    page.toggle(0, 2)
    page.toggle(0, 2)
    assert page.labels == [True, False, True]
    assert page._buttons[1].label == "Segment 2: bad" and "bad" in page.table.content
    page._verdict(1, accept=False)
    assert sent == []
    page._verdict(0, accept=False)
    page._verdict(0, accept=True)  # the candidate has its critique: nothing more goes out
    assert sent == [("s1", 1, Critique((True, False, True)))]
    assert page.accept.disabled and "Sent for candidate 1: bad 2" in page.result.content


def test_candidates_of_other_sessions_wait_and_results_are_shown(
    page: tuple[CriticPage, Sent], view: View
) -> None:
    page, sent = page
    page.offer(candidate(view, "s1", 1))
    page.offer(candidate(view, "s2", 1))
    assert page.shown.session == "s1" and "1 more session" in page.status.content
    page.offer(candidate(view, "s1", 2))  # s1 went on: answered elsewhere
    assert page.shown.iteration == 2
    page._verdict(0, accept=True)
    assert sent == [("s1", 2, Accept())] and page.shown.session == "s2"
    ended = ResultMsg("s2", "box0", "p1", "blind", "critic timed out", "critic timed out: no "
                      "critique", False, False, 1, 0.0, 1, np.zeros((0, 8)), 9.0)  # fmt: skip
    page.ended(ended)
    assert "ended: critic timed out" in page.status.content and page.accept.disabled
    page._verdict(0, accept=True)
    assert len(sent) == 1


def test_the_arm_moves_along_the_trajectory(page: tuple[CriticPage, Sent], view: View) -> None:
    page, _ = page
    page.offer(candidate(view, "s1", 1))
    start = [tuple(frame.position) for frame in page._arm]
    time.sleep(0.6)
    assert page.waypoint.value > 0
    assert [tuple(frame.position) for frame in page._arm] != start
    page.ghosts.value = False
    assert not any(handle.visible for handle in page._ghosts)
