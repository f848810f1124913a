"""`blind bench trajopt`: the full-world map it plans on, its summary and its command line."""

from __future__ import annotations

import numpy as np

from blind_engine.map.occupancy import OCCUPIED
from clients.bench_cmd import format_report, summarise, world_grid
from clients.cli import build_parser
from sim_scenes.scene import custom_scene
from sim_scenes.scene_spec import Hazard, Solid, pose_matrix


def test_world_grid_voxelises_every_solid_and_hazard() -> None:
    wall = Solid("wall", "box", np.array([0.1, 0.5, 0.4]), pose_matrix(np.array([0.8, 0.0, 0.6])))
    hot = Hazard("hot", np.array([0.2, 0.2, 0.2]), pose_matrix(np.array([0.5, 0.6, 1.2])))
    q = np.zeros(8)
    grid = world_grid(custom_scene((wall,), q, q, hazards=(hot,)), resolution=0.05)
    occupied = grid.occupied_points()
    in_wall = np.all(
        np.abs(occupied - [0.8, 0.0, 0.6]) <= np.array([0.05, 0.25, 0.2]) + 1e-9, axis=1
    )
    in_hot = np.all(np.abs(occupied - [0.5, 0.6, 1.2]) <= 0.1 + 1e-9, axis=1)
    assert np.all(in_wall | in_hot)
    assert in_wall.sum() == 2 * 10 * 8 and in_hot.sum() == 4 * 4 * 4
    assert grid.state_at(np.array([0.8, 0.0, 0.6])) == OCCUPIED


def test_summary_rates_times_and_report() -> None:
    records = [
        {
            "success": s,
            "safe": f,
            "ms": ms,
            "iterations": it,
            "qp_ms": ms / 4,
            "fk_ms": ms / 4,
            "distance_ms": ms / 4,
            "other_ms": ms / 4,
            "cpu_ms": ms / 2,
            "targets_met": [True, s],
            "status": "converged",
        }
        for s, f, ms, it in (
            (True, True, 100.0, 3),
            (True, False, 200.0, 5),
            (False, False, 300.0, 9),
        )
    ]
    summary = summarise(records)
    assert summary["solves"] == 3
    assert summary["success_rate"] == 2 / 3 and summary["truly_safe_rate"] == 1 / 3
    assert summary["median_ms"] == 200.0 and summary["median_iterations"] == 5
    assert summary["median_cpu_ms"] == 100.0
    assert summary["qp_share"] == 0.25 and summary["targets_met_rate"] == 5 / 6
    text = format_report({"box": {"guided_trajopt": summary}})
    assert "guided_trajopt" in text and "200ms" in text


def test_bench_is_a_command_group_with_trajopt() -> None:
    args = build_parser().parse_args(
        ["bench", "trajopt", "--task", "box", "--variations", "2", "--json"]
    )
    assert (args.task, args.variations, args.json) == ("box", 2, True)
