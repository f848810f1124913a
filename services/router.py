"""`blind router`: a Python zenoh process in router mode, for processes on several machines.

No `zenohd` is packaged here; a session in `mode: router` routes pub/sub, queries and
liveliness between clients (measured: ~0.6 ms get round trip).
"""

from __future__ import annotations

import argparse
import logging

from services.zenoh_config import (
    Keys,
    add_zenoh_args,
    cfg_from_args,
    open_session,
    stop_on_signals,
    wait_for_signal,
)

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind router`."""
    parser = subparsers.add_parser("router", help="route zenoh traffic between machines")
    add_zenoh_args(parser, "router", listen=("tcp/0.0.0.0:7447",), connect=())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve as a router until SIGINT or SIGTERM."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(message)s")
    args.mode = args.mode or "router"
    cfg = cfg_from_args(args)
    stop = stop_on_signals()
    with open_session(cfg) as session:
        token = session.liveliness().declare_token(Keys(cfg.prefix).alive("router", args.id))
        log.info("routing on %s", ", ".join(cfg.listen) or "the configured endpoints")
        print("ready", flush=True)
        wait_for_signal(stop)
        token.undeclare()
    return 0
