"""The session worker in its own process, with the test as the planner at the pipe's other end."""

from __future__ import annotations

import multiprocessing

import pytest

from blind_engine.loop.config import BlindCfg
from blind_engine.loop.critique import Critique
from services.messages import SessionEnd, SolveRequest
from services.scene_messages import observe_message, problem_message
from services.session_worker import session_worker
from services.wire import encode
from sim_scenes.scene import make_scene


@pytest.mark.timeout(180)
def test_a_world_without_experience_is_planned_on_the_grid_and_shown_to_the_critic() -> None:
    """Told that no G_exp can be planned in its world, BLIND's worker still proposes candidates
    (on the workspace grid) and its result says why."""
    scene = make_scene("box", 0)
    # as the planner passes it on: the defaults filled in
    request = SolveRequest("w", "c", "blind", budget=2, features=BlindCfg().features)
    reason = "no trajectory of G_exp was found in 21 attempts"
    planner, worker = multiprocessing.Pipe()
    process = multiprocessing.get_context("spawn").Process(
        target=session_worker,
        args=(
            worker,
            request,
            encode(problem_message("w", scene)),
            encode(observe_message("w", scene, 0)),
        ),
    )
    process.start()
    try:
        assert planner.poll(120), "the worker asked nothing"
        assert planner.recv() == ("experience?", None)
        planner.send(reason)
        reviews = 0
        while True:
            assert planner.poll(120), "the worker went silent"
            kind, payload = planner.recv()
            if kind != "review":
                break
            reviews += 1
            assert len(payload.trajectory) > 2
            planner.send(Critique((False,) * payload.n_segments))
        assert (kind, reviews) == ("result", 2), payload
        assert payload["end"] is SessionEnd.BUDGET_SPENT and payload["iterations"] == 2
        assert payload["status"].endswith(f", on the workspace grid ({reason})")
    finally:
        process.join(30)
        if process.is_alive():
            process.kill()
