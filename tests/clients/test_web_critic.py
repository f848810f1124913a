"""`blind critic web` in a real headless Chromium: a person critiques a Box session end to end on
the page, over real world, planner and web critic processes on loopback.

Chromium is Debian's (`apt-get install -y chromium`, which `make test` runs when it is missing),
driven by Playwright's Python API through `executable_path`; it renders with SwiftShader.
"""

from __future__ import annotations

import io
import re
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from PIL import Image, ImageStat

from clients.web_critic import WebCriticCfg, refusal
from clients.web_page import PageCfg, View, view_point
from clients.web_scene import rgb
from services.messages import CandidateMsg, CritiqueMsg, SolveRequest, StatusMsg
from services.wire import decode, encode
from services.zenoh_config import query
from sim_scenes.pictures import segment_colour
from sim_scenes.scene import make_scene
from tests.system import WORLD, System, running_system

if TYPE_CHECKING:
    import zenoh
    from playwright.sync_api import Browser, Page

    from tests.system import Processes

#: Chromium headless with software WebGL, nothing fetched from the internet
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--headless",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
WIDTH, HEIGHT = 1280, 800
#: the page's panel covers the right of the canvas; the 3-D view is checked left of it
PANEL = 420


@pytest.fixture(scope="module")
def system(
    module_processes: Processes, running_with: Callable[[str], list[int]]
) -> Iterator[System]:
    yield from running_system(module_processes, running_with, ("--repeat", "0.5"))


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.fail("the browser tests need Debian's chromium: apt-get install -y chromium")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


class Heard:
    """The candidates and critiques of one session, decoded, by iteration."""

    def __init__(self, system: System, sid: str) -> None:
        self.candidates: dict[int, CandidateMsg] = {}
        self.critiques: dict[int, CritiqueMsg] = {}

        def on_candidate(sample: zenoh.Sample) -> None:
            msg = decode(CandidateMsg, sample.payload.to_bytes())
            self.candidates.setdefault(msg.iteration, msg)

        def on_critique(sample: zenoh.Sample) -> None:
            critique = decode(CritiqueMsg, sample.payload.to_bytes())
            self.critiques.setdefault(critique.iteration, critique)

        keys, zs = system.keys, system.session
        system.subscribers += [
            zs.declare_subscriber(keys.session(sid, "candidate"), on_candidate),
            zs.declare_subscriber(keys.critique(sid, "*"), on_critique),
        ]


def project(points: np.ndarray, cfg: PageCfg) -> np.ndarray:
    """Pixels (n, 2) of world points (n, 3) in the view the page opens with on the Box."""
    eye, target = view_point(make_scene("box", 0), cfg)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.atleast_2d(points) - eye
    depth, half = rel @ forward, np.tan(cfg.fov / 2)
    x = (rel @ right) / (depth * half * WIDTH / HEIGHT)
    y = (rel @ up) / (depth * half)
    return np.c_[(x + 1) / 2 * WIDTH, (1 - y) / 2 * HEIGHT]


def clickable_segment(msg: CandidateMsg, cfg: PageCfg) -> tuple[int, np.ndarray]:
    """A segment and the pixel of a point on its path that lies in the open view, as far as can
    be from every other segment's path."""
    ee, steps = msg.ee_positions, msg.segment_steps
    pixels = project(ee, cfg)
    best, where, margin = -1, np.zeros(2), -1.0
    for k, (a, b) in enumerate(steps):
        mid = project((ee[(a + b) // 2] + ee[(a + b + 1) // 2]) / 2, cfg)[0]
        if not (40 < mid[0] < WIDTH - PANEL - 40 and 40 < mid[1] < HEIGHT - 40):
            continue
        others = np.r_[pixels[:a], pixels[b + 1 :]]
        gap = np.min(np.linalg.norm(others - mid, axis=1)) if len(others) else np.inf
        if gap > margin:
            best, where, margin = k, mid, gap
    assert best >= 0, "no segment of the first candidate is in view"
    return best, where


def segments_drawn(path: Path, msg: CandidateMsg, cfg: PageCfg) -> list[bool]:
    """Per segment whose middle is in the open view and clear of the other segments' paths and
    of the node labels (where another colour may lie on top): whether the screenshot shows its
    colour within a few pixels of where its path projects."""
    image = np.asarray(Image.open(path).convert("RGB"), dtype=float)
    pixels = project(msg.ee_positions, cfg)
    nodes = pixels[[a for a, _ in msg.segment_steps] + [msg.segment_steps[-1][1]]]
    found = []
    for k, (a, b) in enumerate(msg.segment_steps):
        x, y = pixels[(a + b) // 2].astype(int)
        crowded = np.r_[pixels[:a], pixels[b + 1 :], nodes]
        if np.min(np.linalg.norm(crowded - (x, y), axis=1)) < 16:
            continue
        if 10 < x < WIDTH - PANEL - 10 and 10 < y < HEIGHT - 10:
            window = image[y - 8 : y + 9, x - 8 : x + 9]
            near = np.linalg.norm(window - np.array(rgb(segment_colour(k))), axis=2)
            found.append(bool(near.min() < 60))
    return found


def shot(page: Page, path: Path) -> None:
    """Screenshot the page to path once the 3-D view shows something (not blank)."""
    for _ in range(30):
        png = page.screenshot()
        scene = Image.open(io.BytesIO(png)).convert("L").crop((0, 0, WIDTH - PANEL, HEIGHT))
        if ImageStat.Stat(scene).stddev[0] > 15:
            break
    else:
        pytest.fail(f"the 3-D view stayed blank; last screenshot {path}")
    page.wait_for_timeout(2500)  # new nodes fade in over about 2 s
    page.screenshot(path=str(path))
    scene = Image.open(path).convert("L").crop((0, 0, WIDTH - PANEL, HEIGHT))
    assert ImageStat.Stat(scene).stddev[0] > 15, f"{path} is blank"


def open_page(browser: Browser, url: str, external: list[str]) -> Page:
    """A new viewer of the page; requests leaving loopback are recorded in external."""
    page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    local = ("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")
    page.on("request", lambda r: None if r.url.startswith(local) else external.append(r.url))
    page.goto(url)
    return page


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_person_critiques_a_box_session_in_the_browser(
    system: System, browser: Browser, tmp_path: Path
) -> None:
    from playwright.sync_api import expect

    procs, cfg = system.procs, PageCfg()
    sid = system.start(SolveRequest(WORLD, "web", "blind", 20, 1, ""))
    heard = Heard(system, sid)
    web = ["critic", "web", "--session", sid, "--port", "0", "--fps", "0", *system.common]
    procs.start("web", web)
    procs.wait_for("web", "page at http", 60.0)
    url = re.search(r"page at (http\S+)", procs.log("web")).group(1)

    external: list[str] = []
    page = open_page(browser, url, external)
    expect(page.get_by_role("button", name="Segment 1: good")).to_be_visible(timeout=180_000)
    page.get_by_role("alert").filter(has_text="Software WebGL").get_by_role("button").click()
    first = heard.candidates[1]
    n = len(first.segment_steps)
    expect(page.get_by_role("button", name=re.compile(r"^Segment \d+: good$"))).to_have_count(n)
    expect(page.get_by_text("Candidate 1", exact=True)).to_be_visible()
    # the arm drawn at the segment ends lies in front of the path where the arm swings high
    page.get_by_role("checkbox", name="Arm at segment ends").uncheck()
    shot(page, tmp_path / "1-candidate.png")
    drawn = segments_drawn(tmp_path / "1-candidate.png", first, cfg)
    assert len(drawn) >= 3 and np.mean(drawn) >= 0.5, f"segments seen in the view: {drawn}"

    k, pixel = clickable_segment(first, cfg)
    page.mouse.click(float(pixel[0]), float(pixel[1]))
    expect(page.get_by_role("button", name=f"Segment {k + 1}: bad")).to_be_visible()
    expect(page.get_by_role("cell", name="bad", exact=True)).to_have_count(1)
    shot(page, tmp_path / "2-marked.png")

    watcher = open_page(browser, url, external)
    expect(watcher.get_by_text("read-only")).to_be_visible(timeout=60_000)
    watcher.get_by_role("button", name=f"Segment {k + 1}: bad").click()
    expect(watcher.get_by_text("nothing was changed")).to_be_visible()
    expect(page.get_by_role("button", name=f"Segment {k + 1}: bad")).to_be_visible()
    watcher.close()

    page.get_by_role("button", name="Send critique").click()
    expect(page.get_by_text("Candidate 2", exact=True)).to_be_visible(timeout=180_000)
    labels = heard.critiques[1].labels
    assert labels == tuple(j != k for j in range(n)), labels
    shot(page, tmp_path / "3-next-candidate.png")

    page.get_by_role("button", name="Accept", exact=True).click()
    expect(page.get_by_text(f"Session {sid} ended: accepted").first).to_be_visible(timeout=60_000)
    shot(page, tmp_path / "4-accepted.png")
    status = query(system.session, system.keys.session(sid, "status"), StatusMsg)
    assert status.result is not None and status.result.accepted
    assert status.result.teaching_effort == 2 and heard.critiques[2].accept
    assert external == [], f"the page reached beyond loopback: {external}"

    started = time.monotonic()
    assert procs.stop_one("web") == 0
    assert time.monotonic() - started < 10
    assert "Traceback" not in procs.log("web"), procs.log("web")[-3000:]


def fake_candidate(
    session: str, segments: int, waypoints: int, joints: tuple[str, ...], critic: str = "web"
) -> CandidateMsg:
    """A candidate of the given size, whatever its motion."""
    ends = np.linspace(0, waypoints - 1, segments + 1).astype(int)
    return CandidateMsg(session, WORLD, critic, "p1", "blind", 1, 20, joints,
                        np.zeros((waypoints, 8)), np.c_[ends[:-1], ends[1:]],
                        np.zeros((waypoints, 3)))  # fmt: skip


def test_candidates_too_big_or_for_another_robot_are_refused() -> None:
    scene = make_scene("box", 0)
    view, cfg, joints = View(scene, None, None), WebCriticCfg(), scene.robot.joint_names
    assert refusal(fake_candidate("s", 9, 41, joints), view, cfg) == ""
    assert "65 segments" in refusal(fake_candidate("s", 65, 200, joints), view, cfg)
    assert "5001 waypoints" in refusal(fake_candidate("s", 2, 5001, joints), view, cfg)
    other = tuple(reversed(joints))
    assert "not the robot's" in refusal(fake_candidate("s", 2, 5, other), view, cfg)


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_the_page_outlives_bad_input_and_unknown_sessions(system: System) -> None:
    procs, keys, zs = system.procs, system.keys, system.session
    common = ["--port", "0", "--fps", "0", *system.common]
    procs.start("lost", ["critic", "web", "--session", "p1-77-abcdef", "--id", "lost", *common])
    procs.wait_for("lost", "session p1-77-abcdef is not (yet) alive", 60.0)
    procs.start("desk", ["critic", "web", "--world", WORLD, "--id", "desk", *common])
    procs.wait_for("desk", "page at http", 60.0)
    time.sleep(2.0)  # the pages' subscribers reach the test's session
    for sid, critic in (("p1-77-abcdef", "lost"), ("anything", "desk")):
        zs.put(keys.session(sid, "candidate"), b"junk")
        big = fake_candidate(sid, 80, 200, make_scene("box", 0).robot.joint_names, critic)
        zs.put(keys.session(sid, "candidate"), encode(big))
    sid = system.start(SolveRequest(WORLD, "desk", "trajopt", 20, 0, ""))
    procs.wait_for("desk", f"candidate 1 of session {sid} shown", 120.0)
    for name in ("lost", "desk"):
        log = procs.log(name)
        assert "dropped a put" in log and "80 segments, more than the 64 shown" in log, log
        assert "Traceback" not in log, log
        assert procs.stop_one(name) == 0
