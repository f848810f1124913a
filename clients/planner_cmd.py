"""`blind planner`: the planner service as a command (services.planner.serve)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from clients.cli_args import add_zenoh_args, cfg_from_args, given
from services.zenoh_config import Keys, open_session, stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind planner`; options not given take PlannerCfg's, SessionCfg's and
    RemoteCriticCfg's defaults."""
    parser = subparsers.add_parser("planner", help="serve BLIND sessions over zenoh")
    parser.add_argument("--repeat", type=float, help="seconds between re-puts of a candidate")
    parser.add_argument("--critic-timeout", type=float, help="seconds to wait for one critique")
    parser.add_argument(
        "--join-timeout", type=float, help="seconds a session's critic may be absent (default 60)"
    )
    parser.add_argument(
        "--worker-restarts", type=int, help="restarts of a crashed session worker (default 2)"
    )
    parser.add_argument(
        "--world-timeout", type=float, help="seconds a request waits for its world (default 5)"
    )
    parser.add_argument("--keep", type=float, help="seconds a finished session stays answerable")
    parser.add_argument("--max-sessions", type=int, help="sessions served at once")
    parser.add_argument(
        "--state-dir",
        type=Path,
        help="folder of the session log and experience graphs "
        "(default $XDG_STATE_HOME/blind/PREFIX/planner-ID, ~/.local/state when unset)",
    )
    add_zenoh_args(parser, "planner")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve sessions until SIGINT or SIGTERM (unfinished sessions stay in the log)."""
    from services.planner import PlannerCfg, serve
    from services.remote_critic import RemoteCriticCfg
    from services.session_log import LogBusyError
    from services.session_run import SessionCfg

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s planner {args.id} %(message)s")
    zcfg = cfg_from_args(args)
    try:
        critic = RemoteCriticCfg(**given(args, repeat="repeat", timeout="critic_timeout"))
        sessions = SessionCfg(
            critic=critic,
            **given(args, join_timeout="join_timeout", worker_restarts="worker_restarts"),
        )
        fields = given(
            args,
            world_timeout="world_timeout",
            keep="keep",
            max_sessions="max_sessions",
            state_dir="state_dir",
        )
        cfg = PlannerCfg(session=sessions, **fields)
    except ValueError as err:
        print(f"blind planner: {err}", flush=True)
        return 2
    stop = stop_on_signals()
    with open_session(zcfg) as session:
        try:
            serve(
                session, Keys(zcfg.prefix), args.id, cfg, stop, lambda: print("ready", flush=True)
            )
        except LogBusyError as err:
            print(f"blind planner: {err}", flush=True)
            return 2
    return 0
