"""`blind solve`: ask a planner for a session, follow it, print (and record) its result.

With `--json` the last line on stdout is the result summary as JSON (`ResultMsg.summary()`
plus `picture` and `record` when `--out` is given).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from clients.cli_args import add_zenoh_args, cfg_from_args, given


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind solve`; request options not given take SolveRequest's defaults."""
    parser = subparsers.add_parser("solve", help="solve a world's problem with a planner")
    parser.add_argument("--world", required=True, help="world id")
    parser.add_argument("--critic", required=True, help="id of the critic that reviews")
    parser.add_argument("--method", help="blind (default), grid_gto, pblind, ...")
    parser.add_argument("--budget", type=int, help="most candidates shown, N_q (the method's)")
    parser.add_argument("--seed", type=int, help="seed of the session (default 0)")
    parser.add_argument("--features", help="feature set (default: the method's)")
    parser.add_argument("--planner", help="planner id (default: the first one alive)")
    parser.add_argument("--timeout", type=float, help="seconds for the whole session")
    parser.add_argument("--wait", type=float, help="seconds to wait for a planner")
    parser.add_argument("--out", help="folder for the record (JSON) and picture (PNG)")
    parser.add_argument("--execute", action="store_true", help="execute an accepted trajectory")
    parser.add_argument("--json", action="store_true", help="last stdout line: result as JSON")
    add_zenoh_args(parser, "solve")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Submit one session and print its progress and result; exit 0 when it succeeded."""
    from clients.session_client import (
        FollowCfg,
        describe,
        describe_execution,
        error_summary,
        execute,
        follow,
        start_session,
        write_record,
    )
    from services.messages import SolveRequest
    from services.wire import MessageError
    from services.zenoh_config import Keys, RemoteError, open_session, stop_on_signals

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s solve %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop_on_signals()
    try:
        fields = given(args, method="method", budget="budget", seed="seed", features="features")
        request = SolveRequest(args.world, args.critic, **fields)
        timing = FollowCfg(**given(args, session_timeout="timeout", planner_wait="wait"))
    except (MessageError, ValueError) as err:
        print(f"blind solve: {err}", flush=True)
        return 2
    with open_session(cfg) as session:
        token = session.liveliness().declare_token(keys.alive("solve", args.id))
        try:
            planner, sid = start_session(session, keys, request, args.planner, timing)
            print(
                f"session {sid} on planner {planner}: {request.method} on {args.world}, critic "
                f"{args.critic}",
                flush=True,
            )
            record = follow(
                session,
                keys,
                sid,
                planner,
                request.critic,
                timing.session_timeout,
                lambda e: print(describe(e), flush=True),
            )
            result = record.result
            assert result is not None
            summary = result.summary()
            print(
                f"session {result.session}: {result.status}; teaching effort "
                f"{result.teaching_effort}, success {result.success}, path length "
                f"{result.path_length:.2f} rad, {result.wall_time:.1f} s",
                flush=True,
            )
            if args.execute and result.accepted:
                run_ = execute(session, keys, args.world, result.trajectory)
                summary["executed_contacts"] = list(run_.contacts)
                print(describe_execution(run_), flush=True)
            if args.out:
                summary.update(write_record(session, keys, record, Path(args.out)))
                print(f"record: {summary['record']}", flush=True)
                if "picture" in summary:
                    print(f"picture: {summary['picture']}", flush=True)
        except RemoteError as err:
            print(f"error: {err}", flush=True)
            if args.json:
                print(json.dumps(error_summary(str(err))), flush=True)
            return 2
        finally:
            token.undeclare()
    if args.json:
        print(json.dumps(summary), flush=True)
    return 0 if result.success else 1
