"""TrajOpt on PIQP: optimal in free space, clear of a wall by d_s, and blind to unsensed faces."""

from __future__ import annotations

import itertools

import coal
import numpy as np
import pinocchio as pin
import pytest

from blind_engine.map.distance_field import DistanceField
from blind_engine.map.occupancy import FREE, OccupancyGrid
from blind_engine.robot.geometry import RobotGeometry
from blind_engine.robot.spec import RobotSpec
from blind_engine.trajopt.config import TrajOptCfg
from blind_engine.trajopt.result import Stop
from blind_engine.trajopt.solver import TrajOpt, random_initial_trajectory
from sim_scenes.ground_truth import GroundTruth
from sim_scenes.robot import planning_geometry
from sim_scenes.scene import custom_scene, make_scene
from sim_scenes.sensing import observe
from tests.blind_engine import walls


def clearance(
    robot: RobotSpec, trajectory: np.ndarray, obstacle: coal.CollisionObject, per_step: int = 20
) -> float:
    """Smallest exact distance (coal) of the moving links to an obstacle along a trajectory."""
    data, geoms = robot.model.createData(), robot.collision_model
    gdata = geoms.createData()
    best = np.inf
    for a, b in itertools.pairwise(trajectory):
        for s in np.linspace(0.0, 1.0, per_step, endpoint=False):
            q = robot.to_pin(a + s * (b - a))
            pin.updateGeometryPlacements(robot.model, data, geoms, gdata, q)
            for i, geom in enumerate(geoms.geometryObjects):
                if geom.parentJoint == 0:
                    continue
                link = coal.CollisionObject(geom.geometry, coal.Transform3s(gdata.oMg[i]))
                d = coal.distance(link, obstacle, coal.DistanceRequest(), coal.DistanceResult())
                best = min(best, d)
    return best


@pytest.fixture(scope="module")
def geometry() -> RobotGeometry:
    return planning_geometry(head=(0.0, 0.6))


def test_free_space_gives_the_optimal_straight_line(geometry: RobotGeometry) -> None:
    free = OccupancyGrid(np.zeros(3), 0.05, np.full((10, 10, 10), FREE, dtype=np.uint8))
    result = TrajOpt(geometry, DistanceField(free)).solve(walls.START, walls.GOAL)
    assert result.success and result.stop == Stop.CONVERGED
    n = result.trajectory.shape[0] - 1
    straight = np.linspace(walls.START, walls.GOAL, n + 1)
    np.testing.assert_allclose(result.trajectory, straight, atol=1e-6)
    assert result.cost == pytest.approx(np.sum((walls.GOAL - walls.START) ** 2) / n, rel=1e-9)
    assert result.path_length == pytest.approx(np.linalg.norm(walls.GOAL - walls.START))


def test_wall_is_passed_with_safe_distance_on_every_segment(geometry: RobotGeometry) -> None:
    cfg = TrajOptCfg()
    straight = np.linspace(walls.START, walls.GOAL, cfg.n_steps + 1)
    truth = GroundTruth(walls.wall_scene())
    assert any(truth.check_trajectory(straight))
    result = TrajOpt(geometry, DistanceField(walls.wall_grid()), cfg).solve(walls.START, walls.GOAL)
    assert result.success, result.status
    assert np.isfinite(result.cost) and result.max_violation <= cfg.constraint_tol
    assert not any(truth.check_trajectory(result.trajectory))
    wall = coal.CollisionObject(
        coal.Box(*walls.WALL_SIZE), coal.Transform3s(np.eye(3), walls.WALL_CENTRE)
    )
    assert clearance(geometry.robot, result.trajectory, wall) >= cfg.safe_distance - 1e-3
    assert np.abs(np.diff(result.trajectory, axis=0)).max() <= cfg.max_step + 1e-6


def test_start_nearer_than_safe_distance_is_left_within_the_relaxation(
    geometry: RobotGeometry,
) -> None:
    """A start 5 mm from a wall (the wall moved 0.28 m towards the gripper): the arm may stay
    that near at first and keeps d_s from `endpoint_hold_steps + endpoint_relax_steps` steps on."""
    cfg = TrajOptCfg()
    centre = walls.WALL_CENTRE + np.array([0.0, 0.28, 0.0])
    goal = walls.START + np.array([0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    planner = TrajOpt(geometry, DistanceField(walls.wall_grid(centre)), cfg)
    result = planner.solve(walls.START, goal)
    assert result.success, result.status
    wall = coal.CollisionObject(coal.Box(*walls.WALL_SIZE), coal.Transform3s(np.eye(3), centre))
    start_clearance = clearance(geometry.robot, result.trajectory[:2], wall, per_step=1)
    assert 0.0 < start_clearance < cfg.safe_distance
    assert clearance(geometry.robot, result.trajectory, wall) >= start_clearance - 1e-3
    later = result.trajectory[int(np.ceil(cfg.endpoint_hold_steps + cfg.endpoint_relax_steps)) :]
    assert clearance(geometry.robot, later, wall) >= cfg.safe_distance - 1e-3


def test_links_nearly_touching_at_the_start_may_not_get_closer(geometry: RobotGeometry) -> None:
    """Stove variation 3's start has the upper arm 3 mm from the torso (their conservative
    spheres overlap). Along the motion the pair must stay at least as far apart as there and
    reach self_distance after `endpoint_hold_steps + endpoint_relax_steps` (a flat allowance
    of self_distance let TrajOpt cut 2 mm into the torso); within that relaxation a segment's
    bound is the mean of its ends' distances (the motion may slide along), beyond it the
    Lipschitz bound that allows for the pair's relative motion."""
    cfg = TrajOptCfg()
    start = np.array([0.1123, -1.464, 1.2952, -0.6464, -1.4133, 0.7269, 0.0752, -0.5606])
    goal = np.array([0.386, -0.0669, 0.2785, -1.2065, -1.3692, 0.8832, 1.7156, 1.1281])
    free = OccupancyGrid(np.zeros(3), 0.05, np.full((10, 10, 10), FREE, dtype=np.uint8))
    constraints = TrajOpt(geometry, DistanceField(free), cfg).constraints
    constraints.prepare(start, goal)
    ev = constraints.evaluate(np.linspace(start, goal, cfg.n_steps + 1))
    a, b, segment = ev.self_a, ev.self_b, ev.self_a.config
    first = segment == 0
    close = {int(k): v for k, v in zip(a.key[first], a.value[first], strict=True) if v < 0.005}
    assert close, "the start should have overlapping spheres"
    for key, value in close.items():
        mine = a.key == key
        rate = cfg.self_distance / cfg.endpoint_relax_steps
        away = np.maximum(segment[mine] + 0.5 - cfg.endpoint_hold_steps, 0.0)
        wanted = np.minimum(cfg.self_distance, value + rate * away)
        np.testing.assert_allclose(ev.self_req[mine], wanted, atol=cfg.constraint_tol)
        swept = ev.self_req[mine] >= cfg.self_distance
        assert not swept[0]
        np.testing.assert_array_equal(ev.self_swept[mine], swept)
        moved = np.linalg.norm(b.relative[mine] - a.relative[mine], axis=1)
        mean = 0.5 * (a.value[mine] + b.value[mine])
        bound = np.where(ev.self_swept[mine], mean - 0.5 * moved, mean)
        np.testing.assert_allclose(ev.self_clear[mine], bound)


def test_map_requirement_covers_the_motion_between_checked_configurations(
    geometry: RobotGeometry,
) -> None:
    """With too few checked configurations for a long motion (max_substeps 0), each moving
    sphere must keep d_s, or half its displacement to a neighbouring configuration where that
    is more: by the field's 1-Lipschitz bound no sphere then touches the map between them."""
    cfg = TrajOptCfg(substeps=0, max_substeps=0)
    start = np.array([0.1, -1.2, 1.2, -0.6, -1.4, 0.7, 0.0, -0.5])
    goal = np.array([0.386, 1.2, -0.3, 1.2, 1.4, -0.8, 1.7, 1.1])
    constraints = TrajOpt(geometry, DistanceField(walls.wall_grid()), cfg).constraints
    constraints.prepare(start, goal)
    ev = constraints.evaluate(np.linspace(start, goal, cfg.n_steps + 1))
    centres = ev.batch.centres[:, constraints._moving]
    step = np.linalg.norm(np.diff(centres, axis=0), axis=2)  # step[i]: configuration i to i + 1
    n = cfg.n_steps
    middle = slice(3, n - 3)  # configurations beyond the endpoints' relaxation
    required, next_required = ev.env_req[middle], ev.env_req[4 : n - 2]
    into, out_of = step[2 : n - 4], step[middle]
    assert out_of.max() > 2 * cfg.safe_distance, "the motion should outrun d_s"
    np.testing.assert_array_less(cfg.safe_distance - 1e-12, required)
    np.testing.assert_array_less(out_of - 1e-12, required + next_required)
    np.testing.assert_allclose(
        required, np.maximum(cfg.safe_distance, 0.5 * np.maximum(into, out_of))
    )


def test_self_contact_between_waypoints_is_a_violation(geometry: RobotGeometry) -> None:
    """Two waypoints whose fingers clear the base by 1-3 cm, with the fingers 2.5 cm inside it
    halfway (a Stove TRAJOPT solution): the motion between them violates self_distance."""
    a = np.array([0.386, -0.9163, 1.1932, 1.1517, -0.4759, -0.2653, 1.4629, -1.1221])
    b = np.array([0.386, -0.6677, 1.304, 1.3021, -0.2259, -0.3252, 1.6245, -1.0827])
    truth = GroundTruth(custom_scene((), a, b))
    assert truth.is_free(a) and truth.is_free(b) and truth.check_motion(a, b)
    cfg = TrajOptCfg()
    half = cfg.n_steps // 2
    traj = np.vstack([np.repeat([a], half + 1, axis=0), np.repeat([b], cfg.n_steps - half, axis=0)])
    free = OccupancyGrid(np.zeros(3), 0.05, np.full((10, 10, 10), FREE, dtype=np.uint8))
    constraints = TrajOpt(geometry, DistanceField(free), cfg).constraints
    constraints.prepare(traj[0], traj[-1])
    assert constraints.evaluate(traj).worst > cfg.self_distance


@pytest.mark.slow
def test_box_map_is_cleared_but_an_unsensed_face_is_hit() -> None:
    scene = make_scene("box", 0)
    observation = observe(scene)
    planner = TrajOpt(planning_geometry(scene.head), DistanceField(observation.to_grid()))
    result = planner.solve(scene.start_q, scene.goal_q)
    assert result.success, result.status
    seen = coal.CollisionObject(observation.to_coal(), coal.Transform3s())
    assert clearance(planner.robot, result.trajectory, seen, per_step=5) > 0.0
    unsensed = {s.name for s in scene.solids if not s.sensed}
    contacts = [c for hits in GroundTruth(scene).check_trajectory(result.trajectory) for c in hits]
    assert any(c.kind == "solid" and c.other in unsensed for c in contacts)


def test_random_initial_trajectory_is_seeded_and_within_limits(geometry: RobotGeometry) -> None:
    def draw(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return random_initial_trajectory(
            walls.START, walls.GOAL, 40, geometry.robot.lower, geometry.robot.upper, rng
        )

    first = draw(7)
    assert first.shape == (41, geometry.robot.dof)
    np.testing.assert_array_equal(first, draw(7))
    assert not np.array_equal(first, draw(8))
    np.testing.assert_array_equal(first[[0, -1]], [walls.START, walls.GOAL])
    assert np.all(first >= geometry.robot.lower) and np.all(first <= geometry.robot.upper)


def test_bad_input_is_rejected_with_the_values(geometry: RobotGeometry) -> None:
    planner = TrajOpt(geometry, DistanceField(walls.wall_grid()))
    with pytest.raises(ValueError, match="init must have shape"):
        planner.solve(walls.START, walls.GOAL, init=np.zeros((5, geometry.robot.dof)))
    with pytest.raises(ValueError, match="outside the joint limits"):
        planner.solve(walls.START + 10.0, walls.GOAL)
