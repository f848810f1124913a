"""`blind planner`: the planner service as a command (services.planner.serve)."""

from __future__ import annotations

import argparse
import logging

from clients.cli_args import add_zenoh_args, cfg_from_args, given
from services.zenoh_config import Keys, open_session, stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind planner`; options not given take PlannerCfg's and RemoteCriticCfg's defaults."""
    parser = subparsers.add_parser("planner", help="serve BLIND sessions over zenoh")
    parser.add_argument("--repeat", type=float, help="seconds between re-puts of a candidate")
    parser.add_argument("--critic-timeout", type=float, help="seconds to wait for one critique")
    parser.add_argument("--world-timeout", type=float, help="seconds to wait for the world")
    parser.add_argument("--keep", type=float, help="seconds a finished session stays answerable")
    parser.add_argument("--max-sessions", type=int, help="sessions served at once")
    add_zenoh_args(parser, "planner")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve sessions until SIGINT or SIGTERM."""
    from services.planner import PlannerCfg, serve
    from services.remote_critic import RemoteCriticCfg

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s planner {args.id} %(message)s")
    zcfg = cfg_from_args(args)
    try:
        critic = RemoteCriticCfg(**given(args, repeat="repeat", timeout="critic_timeout"))
        cfg = PlannerCfg(
            critic=critic,
            **given(args, world_timeout="world_timeout", keep="keep", max_sessions="max_sessions"),
        )
    except ValueError as err:
        print(f"blind planner: {err}", flush=True)
        return 2
    stop = stop_on_signals()
    with open_session(zcfg) as session:
        serve(session, Keys(zcfg.prefix), args.id, cfg, stop, lambda: print("ready", flush=True))
    return 0
