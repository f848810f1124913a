"""Scenes from task descriptions: seeded variations within their ranges, IK start and goal."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from blind_engine.robot.frames import FrameKinematics
from blind_engine.robot.ik import roll_twins
from clients.eval_worlds import prepare_world
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.scene import (
    N_VARIATIONS,
    SceneError,
    available_tasks,
    load_task,
    make_scene,
    scene_from_spec,
    task_spec,
    vary,
)
from sim_scenes.scene_spec import Hinge, Solid, pose_matrix


def _yaw_deg(pose: np.ndarray) -> float:
    return float(Rotation.from_matrix(pose[:3, :3]).as_euler("xyz", degrees=True)[2])


def test_shipped_tasks_are_box_and_stove() -> None:
    assert {"box", "stove"} <= set(available_tasks())


def test_variation_zero_is_the_description() -> None:
    for task in ("box", "stove"):
        spec = task_spec(task)
        solids, hazards, _ = vary(spec, 0)
        hinged = {h.solid: h for h in spec.hinges}
        for solid, nominal in zip(solids, spec.solids, strict=True):
            if solid.name in hinged:
                expected = hinged[solid.name].transform(hinged[solid.name].nominal_deg)
                assert np.allclose(solid.pose, expected @ nominal.pose)
            else:
                assert np.allclose(solid.pose, nominal.pose)
        assert all(np.allclose(h.pose, n.pose) for h, n in zip(hazards, spec.hazards, strict=True))


def test_variations_are_reproducible_and_distinct() -> None:
    spec = task_spec("box")
    first, again = vary(spec, 5)[0], vary(spec, 5)[0]
    other = vary(spec, 6)[0]
    assert all(np.array_equal(a.pose, b.pose) for a, b in zip(first, again, strict=True))
    assert not np.allclose(first[0].pose, other[0].pose)
    cached = make_scene("box", 3)
    fresh = scene_from_spec(spec, 3)
    assert np.array_equal(cached.start_q, fresh.start_q)
    assert np.array_equal(cached.goal_q, fresh.goal_q)


def test_box_variations_stay_within_their_ranges() -> None:
    spec = task_spec("box")
    nominal_can = spec.solids[[s.name for s in spec.solids].index("can")].pose
    yaws, shifts = [], []
    for variation in range(1, N_VARIATIONS):
        solids, _, moved = vary(spec, variation)
        can = next(s for s in solids if s.name == "can")
        shifts.append(can.pose[:2, 3] - nominal_can[:2, 3])  # the can sits on the yaw pivot
        yaws.append(_yaw_deg(moved["box"]))
    shifts, yaws = np.array(shifts), np.array(yaws)
    assert np.all(np.abs(shifts) <= 0.10 + 1e-9) and np.all(np.abs(yaws) <= 15 + 1e-9)
    assert np.ptp(shifts[:, 0]) > 0.1 and np.ptp(yaws) > 15  # the ranges are used


def test_stove_variations_move_the_kitchen_and_swing_the_doors() -> None:
    spec = task_spec("stove")
    hinges = {h.solid: h for h in spec.hinges}
    for variation in range(1, N_VARIATIONS):
        solids, _, moved = vary(spec, variation)
        shift = moved["kitchen"][:3, 3]
        assert np.all(np.abs(shift[:2]) <= 0.10 + 1e-9) and shift[2] == 0.0
        for solid in solids:
            if solid.name not in hinges:
                continue
            hinge = hinges[solid.name]
            nominal = next(s for s in spec.solids if s.name == solid.name).pose
            turn = np.linalg.inv(moved["kitchen"]) @ solid.pose @ np.linalg.inv(nominal)
            angle = np.degrees(Rotation.from_matrix(turn[:3, :3]).as_rotvec() @ hinge.axis)
            low, high = hinge.angle_deg
            assert low - 1e-6 <= angle <= high + 1e-6, (variation, solid.name, angle)
    door = hinges["dishwasher_door"]
    assert door.angle_deg == (-90.0, -45.0)  # half to fully open


@pytest.mark.slow
@pytest.mark.parametrize("task", ["box", "stove"])
def test_every_variation_has_a_free_start_and_goal_at_its_poses(task: str) -> None:
    for variation in range(N_VARIATIONS):
        scene = make_scene(task, variation)
        truth = GroundTruth(scene)
        assert truth.base_contacts() == []  # so leaving the fixed base out of contacts is moot
        spec = task_spec(task)
        _, _, moved = vary(spec, variation)
        frames = FrameKinematics(truth.robot)
        for q, pose, asked in (
            (scene.start_q, scene.start_pose, spec.start),
            (scene.goal_q, scene.goal_pose, spec.goal),
        ):
            assert truth.check(q) == []
            assert np.all(q >= truth.robot.lower) and np.all(q <= truth.robot.upper)
            np.testing.assert_array_equal(pose, frames.pose(q))
            target = moved.get(asked.group, np.eye(4)) @ asked.pose
            assert np.linalg.norm(pose[:3, 3] - target[:3, 3]) < 1e-3
            assert np.linalg.norm(pin.log3(target[:3, :3].T @ pose[:3, :3])) < 1e-2


def test_a_third_task_is_one_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "shelf.toml"
    path.write_text(
        textwrap.dedent(
            """
            name = "shelf"
            head = [0.0, 0.5]
            [start]
            position = [0.55, -0.30, 0.95]
            [goal]
            position = [0.60, 0.30, 0.95]
            [[solids]]
            name = "board"
            shape = "box"
            size = [0.4, 1.2, 0.04]
            position = [0.75, 0.0, 0.70]
            group = "shelf"
            [[moves]]
            groups = ["shelf"]
            pivot = [0.75, 0.0, 0.70]
            x = [-0.05, 0.05]
            """
        )
    )
    spec = load_task(path)
    scene = scene_from_spec(spec, 1)
    assert scene.task == "shelf" and len(scene.solids) == 1
    assert GroundTruth(scene).check(scene.start_q) == []


def test_bad_descriptions_are_refused_with_the_culprit() -> None:
    with pytest.raises(SceneError, match="unknown task 'oven'"):
        task_spec("oven")
    with pytest.raises(SceneError, match="lacks key 'goal'"):
        from sim_scenes.scene import task_from_mapping

        task_from_mapping({"name": "x", "head": [0, 0], "start": {"position": [0, 0, 1]}})
    with pytest.raises(ValueError, match="nominal_deg 100"):
        Hinge("door", (0, 0, 0), (0, 0, 1), (0.0, 90.0), 100.0)
    with pytest.raises(ValueError, match="sizes must be positive"):
        Solid("flat", "box", (1.0, 0.0, 1.0), pose_matrix((0, 0, 0)))
    with pytest.raises(SceneError, match="variation must be >= 0"):
        vary(task_spec("box"), -1)


@pytest.mark.slow
def test_stove_hot_zone_lies_across_plain_trajopts_motion_from_rack_to_sink_in_some_worlds() -> (
    None
):
    """The hazard is what the Stove is about: TrajOpt on the map, which cannot see it, plans
    through it in some worlds (8 of 20 when measured, all among the 11 planned here: 0, 1, 3,
    4, 5, 6, 8, 10)."""
    crossing = []
    for variation in range(11):
        world = prepare_world("stove", variation)
        scene = world.scene
        hot = GroundTruth.of_world((), scene.hazards, scene.head)
        assert hot.check(scene.start_q) == [] and hot.check(scene.goal_q) == []
        result = world.planning.planner.solve(scene.start_q, scene.goal_q)
        if result.success and any(
            c.kind == "hazard" for q in result.trajectory for c in hot.check(q)
        ):
            crossing.append(variation)
    assert 0 in crossing and len(crossing) >= 4


@pytest.mark.parametrize("task", ["box", "stove"])
def test_no_roll_twin_of_the_goal_is_nearer_the_start(task: str) -> None:
    """Box v14's goal once bent the elbow the other way from its start, at L1 10.7 rad where its
    twin is 4.7: every joint-space motion between them straightened the arm into the lid."""
    for variation in (0, 14, 18, 19):
        scene = make_scene(task, variation)
        truth = GroundTruth(scene)
        distance = np.abs(scene.goal_q - scene.start_q).sum()
        for twin in roll_twins(truth.robot, scene.goal_q):
            assert np.abs(twin - scene.start_q).sum() >= distance
