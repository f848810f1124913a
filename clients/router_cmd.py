"""`blind router`: the router service as a command (services.router.serve)."""

from __future__ import annotations

import argparse
import logging

from clients.cli_args import add_zenoh_args, cfg_from_args
from services.zenoh_config import Keys, open_session, stop_on_signals

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind router`."""
    parser = subparsers.add_parser("router", help="route zenoh traffic between machines")
    add_zenoh_args(parser, "router", listen=("tcp/0.0.0.0:7447",), connect=())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve as a router until SIGINT or SIGTERM."""
    from services.router import serve

    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(message)s")
    args.mode = args.mode or "router"
    cfg = cfg_from_args(args)
    stop = stop_on_signals()
    with open_session(cfg) as session:
        log.info("routing on %s", ", ".join(cfg.listen) or "the configured endpoints")
        serve(session, Keys(cfg.prefix), args.id, stop, lambda: print("ready", flush=True))
    return 0
