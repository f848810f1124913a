"""The `blind` command: one console script, one subcommand per role or tool.

Each subcommand lives in its own module, which exposes `register(subparsers)`; that function
adds a parser and sets `func` to a callable taking the parsed args and returning an exit code.
Subcommand modules import their heavy dependencies (sapien, pinocchio, zenoh) inside `func`,
so `blind --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand modules, in the order `blind --help` lists them
COMMAND_MODULES: tuple[str, ...] = (
    "clients.scene_cmd",
    "clients.bench_cmd",
    "clients.eval_cmd",
    "clients.world_cmd",
    "clients.planner_cmd",
    "clients.router_cmd",
    "clients.critic_cmd",
    "clients.solve_cmd",
    "clients.secure_cmd",
    "clients.demo_cmd",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="blind", description="BLIND: human-guided motion planning in the dark."
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `blind` console script; a system it cannot reach is one clear line
    and exit code 2, not a traceback."""
    from services.zenoh_config import RemoteError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RemoteError as err:
        print(f"blind {args.command}: {err}", file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    sys.exit(main())
