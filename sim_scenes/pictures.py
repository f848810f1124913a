"""Pictures of a scene: side (x-z) and top (x-y) views of the full world and what was observed.

Sensed solids are filled, unsensed (glass) solids are hatched with dashed outlines, hazards are
orange and cross-hatched, observed occupied voxels are dark dots, the arm at start and goal is
drawn through its joint origins with the gripper's approach axis as an arrow.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Polygon
from scipy.spatial import ConvexHull

from blind_engine.map.occupancy import OccupancyGrid
from blind_engine.robot.frames import FrameKinematics
from sim_scenes.scene_spec import Scene, Solid
from sim_scenes.sensing import camera_pose

#: solids entirely above this height are outlined (dotted), not filled, in the top view, metres
OVERHEAD = 1.3
#: the two views: (name, horizontal axis, vertical axis)
VIEWS: tuple[tuple[str, int, int], ...] = (("side (x-z)", 0, 2), ("top (x-y)", 0, 1))
_AXIS_NAMES = "xyz"


def segment_colour(k: int) -> tuple[float, float, float]:
    """RGB in [0, 1] of segment k (0-based), the same in every picture and on the web page."""
    return tuple(float(c) for c in matplotlib.colormaps["tab10"](k % 10)[:3])


def corners(half: np.ndarray, pose: np.ndarray, cylinder: bool = False) -> np.ndarray:
    """World points (n, 3) outlining a box (8 corners) or a z-cylinder (two 24-gons)."""
    if cylinder:
        angle = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.c_[half[0] * np.cos(angle), half[1] * np.sin(angle)]
        local = np.r_[np.c_[ring, -half[2] * np.ones(24)], np.c_[ring, half[2] * np.ones(24)]]
    else:
        local = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half
    return local @ pose[:3, :3].T + pose[:3, 3]


def _outline(ax: Axes, points: np.ndarray, h: int, v: int, **style: object) -> None:
    flat = points[:, [h, v]]
    hull = ConvexHull(flat)
    ax.add_patch(Polygon(flat[hull.vertices], closed=True, **style))


def arm_points(scene: Scene, q: np.ndarray) -> np.ndarray:
    """Joint origins and the gripper frame (n, 3) of the arm at configuration q, base to tip."""
    return FrameKinematics(scene.robot).joint_origins(q)


def _top(solid: Solid) -> float:
    """Height of a solid's highest point, so the top view stacks solids from low to high."""
    return float(corners(solid.half_extents(), solid.pose, solid.shape == "cylinder")[:, 2].max())


def _draw_world(ax: Axes, scene: Scene, grid: OccupancyGrid | None, h: int, v: int) -> None:
    """Solids (rotated as they stand), hazards and the observed occupied voxels in one view."""
    for solid in sorted(scene.solids, key=lambda s: _top(s) if v == 1 else 0.0):
        points = corners(solid.half_extents(), solid.pose, solid.shape == "cylinder")
        colour = solid.colour
        if v == 1 and points[:, 2].min() > OVERHEAD:
            style = dict(fill=False, edgecolor=colour, linewidth=1.2, linestyle=":")
        elif solid.sensed:
            style = dict(facecolor=(*colour, 0.35), edgecolor=colour, linewidth=0.8)
        else:
            style = dict(
                facecolor=(*colour, 0.08),
                edgecolor=colour,
                linewidth=1.0,
                linestyle="--",
                hatch="//",
            )
        _outline(ax, points, h, v, **style)
    for hazard in scene.hazards:
        points = corners(hazard.size / 2, hazard.pose)
        _outline(
            ax,
            points,
            h,
            v,
            facecolor=(*hazard.colour, 0.25),
            edgecolor=hazard.colour,
            linewidth=1.5,
            hatch="xx",
        )
    _draw_voxels(ax, grid, h, v)


def _draw_voxels(ax: Axes, grid: OccupancyGrid | None, h: int, v: int) -> None:
    if grid is not None:
        occupied = grid.occupied_points()
        ax.scatter(occupied[:, h], occupied[:, v], s=1.5, c="k", alpha=0.5, linewidths=0)


def _draw_ends(ax: Axes, scene: Scene, h: int, v: int, arms: bool) -> None:
    """The gripper at the start and the goal (a star and its approach axis), and with `arms`
    the arm there through its joint origins."""
    for label, q, pose, colour in (
        ("start", scene.start_q, scene.start_pose, "tab:green"),
        ("goal", scene.goal_q, scene.goal_pose, "tab:red"),
    ):
        if arms:
            arm = arm_points(scene, q)
            ax.plot(
                arm[:, h],
                arm[:, v],
                "-o",
                color=colour,
                markersize=2.5,
                linewidth=1.5,
                label=f"arm at {label}",
            )
        tip, approach = pose[:3, 3], pose[:3, 0] * 0.12
        ax.annotate(
            "",
            xy=(tip[h] + approach[h], tip[v] + approach[v]),
            xytext=(tip[h], tip[v]),
            arrowprops=dict(arrowstyle="->", color=colour, linewidth=1.5),
        )
        ax.plot(tip[h], tip[v], "*", color=colour, markersize=11, label=f"gripper at {label}")


def _finish_view(ax: Axes, h: int, v: int, title: str) -> None:
    ax.set_title(title)
    ax.set_xlabel(f"{_AXIS_NAMES[h]} (m)")
    ax.set_ylabel(f"{_AXIS_NAMES[v]} (m)")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.grid(True, linewidth=0.3)


def _draw_view(
    ax: Axes, scene: Scene, grid: OccupancyGrid | None, h: int, v: int, title: str
) -> None:
    _draw_world(ax, scene, grid, h, v)
    _draw_ends(ax, scene, h, v, arms=True)
    camera = camera_pose(scene, scene.start_q)
    look = camera[:3, 0] * 0.25
    ax.annotate(
        "",
        xy=(camera[h, 3] + look[h], camera[v, 3] + look[v]),
        xytext=(camera[h, 3], camera[v, 3]),
        arrowprops=dict(arrowstyle="->", color="tab:purple", linewidth=1.5),
    )
    ax.plot(camera[h, 3], camera[v, 3], "s", color="tab:purple", markersize=6, label="camera")
    _finish_view(ax, h, v, title)


def _legend_below(fig: plt.Figure, axes: np.ndarray) -> None:
    """One legend for both views, under them, outside the data."""
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 8), fontsize=7)


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_scene(scene: Scene, path: Path, grid: OccupancyGrid | None = None) -> Path:
    """Write a PNG of the scene's side and top views (and the observed occupied voxels)."""
    fig, axes = plt.subplots(1, 2, figsize=(14, 7.5))
    for ax, (title, h, v) in zip(axes, VIEWS, strict=True):
        _draw_view(ax, scene, grid, h, v, title)
        ax.plot([0], [0], "k+", markersize=10)
    _legend_below(fig, axes)
    unsensed = ", ".join(s.name for s in scene.solids if not s.sensed) or "none"
    hazards = ", ".join(h.name for h in scene.hazards) or "none"
    fig.suptitle(
        f"{scene.task}, variation {scene.variation}: filled = sensed, hatched = unsensed "
        f"({unsensed}); orange = hazard ({hazards}); dots = observed occupied voxels; "
        f"top view: dotted = overhead (above {OVERHEAD} m)",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)


def draw_candidate(
    path: Path,
    title: str,
    trajectory: np.ndarray,
    segment_steps: np.ndarray,
    ee_positions: np.ndarray,
    scene: Scene | None,
    grid: OccupancyGrid | None,
) -> Path:
    """Write a PNG of a candidate trajectory (T+1, 8) in side and top views: each segment's
    gripper path in its own colour, numbered from 1 as the critics number them, the arm at every
    segment boundary, over the world (when its scene is known) and the observed voxels."""
    fig, axes = plt.subplots(1, 2, figsize=(14, 7.5))
    steps = np.asarray(segment_steps, dtype=int)
    for ax, (name, h, v) in zip(axes, VIEWS, strict=True):
        if scene is not None:
            _draw_world(ax, scene, grid, h, v)
            _draw_ends(ax, scene, h, v, arms=False)
        else:
            _draw_voxels(ax, grid, h, v)
        for k, (a, b) in enumerate(steps):
            colour = segment_colour(k)
            seg = ee_positions[a : b + 1]
            ax.plot(seg[:, h], seg[:, v], "-o", ms=2, color=colour, label=f"segment {k + 1}")
            mid = seg[len(seg) // 2]
            ax.annotate(str(k + 1), (mid[h], mid[v]), fontsize=9, weight="bold", color=colour)
        if scene is not None:
            for n, t in enumerate(sorted({0, *steps[:, 1].tolist()})):
                arm = arm_points(scene, trajectory[t])
                label = "arm at segment boundaries" if n == 0 else None
                ax.plot(arm[:, h], arm[:, v], "-", color="0.35", lw=0.8, alpha=0.6, label=label)
        _finish_view(ax, h, v, name)
    _legend_below(fig, axes)
    fig.suptitle(
        f"{title} (dashed and hatched: solids the camera cannot see; dots: observed voxels)",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)
