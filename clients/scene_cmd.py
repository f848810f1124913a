"""`blind scene show TASK [--variation N] [--out PATH]`: a picture of a scene and its map."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def show(args: argparse.Namespace) -> int:
    """Build the scene, observe it from the start configuration, write the PNG, say where."""
    from sim_scenes.pictures import draw_scene
    from sim_scenes.scene import SceneError, make_scene
    from sim_scenes.sensing import observe

    try:
        scene = make_scene(args.task, args.variation)
    except SceneError as err:
        print(f"blind scene show: {err}", file=sys.stderr)
        return 2
    observation = observe(scene)
    out = args.out or Path(f"scene-{args.task}-{args.variation}.png")
    path = draw_scene(scene, out, observation.to_grid())
    print(f"wrote {path.resolve()}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `scene` command and its `show` subcommand."""
    parser = subparsers.add_parser("scene", help="look at the simulated worlds")
    commands = parser.add_subparsers(dest="scene_command", required=True, metavar="SUBCOMMAND")
    show_parser = commands.add_parser("show", help="write a PNG of a task's scene")
    show_parser.add_argument("task", help="task name (a file under sim_scenes/tasks/)")
    show_parser.add_argument("--variation", type=int, default=0, help="0 is the nominal scene")
    show_parser.add_argument("--out", type=Path, default=None, help="PNG path")
    show_parser.set_defaults(func=show)
