"""`blind world`: the world service as a command (services.world.serve)."""

from __future__ import annotations

import argparse
import logging

from clients.cli_args import add_zenoh_args, cfg_from_args, given
from services.zenoh_config import DEFAULT_ENDPOINT, Keys, open_session, stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind world`."""
    parser = subparsers.add_parser("world", help="serve a simulated world over zenoh")
    parser.add_argument("--task", help="task name (box, stove, ...; default box)")
    parser.add_argument("--variation", type=int, help="seeded variation (default 0, nominal)")
    add_zenoh_args(parser, "world", listen=(DEFAULT_ENDPOINT,), connect=())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build, sense and serve the world until SIGINT or SIGTERM."""
    from services.world import WorldCfg, serve

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s world {args.id} %(message)s")
    zcfg = cfg_from_args(args)
    cfg = WorldCfg(ident=args.id, **given(args, task="task", variation="variation"))
    stop = stop_on_signals()
    with open_session(zcfg) as session:
        serve(session, Keys(zcfg.prefix), cfg, stop, lambda: print("ready", flush=True))
    return 0
