"""`blind solve`: ask a planner for a session, follow it, print (and record) its result.

With `--json` the last line on stdout is the result summary as JSON (`ResultMsg.summary()`
plus `picture` and `record` when `--out` is given). Ctrl-C or SIGTERM cancels the session and
exits (code 130); a planner that restarts is waited for (its sessions resume).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from clients.cli_args import add_zenoh_args, cfg_from_args, given

if TYPE_CHECKING:
    import threading

    import zenoh

    from clients.session_client import FollowCfg
    from services.messages import SolveRequest
    from services.zenoh_config import Keys

#: exit code after Ctrl-C or SIGTERM
INTERRUPTED: int = 130


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind solve`; options not given take SolveRequest's and FollowCfg's defaults."""
    parser = subparsers.add_parser("solve", help="solve a world's problem with a planner")
    parser.add_argument("--world", required=True, help="world id")
    parser.add_argument("--critic", required=True, help="id of the critic that reviews")
    parser.add_argument("--method", help="blind (default), grid_gto, pblind, ...")
    parser.add_argument("--budget", type=int, help="most candidates shown, N_q (the method's)")
    parser.add_argument("--seed", type=int, help="seed of the session (default 0)")
    parser.add_argument(
        "--graph-seed", type=int, help="seed of the world's shared experience graph (default 0)"
    )
    parser.add_argument("--features", help="feature set (default: the method's)")
    parser.add_argument(
        "--planner", help="planner id (default: each live one in turn until one takes it)"
    )
    parser.add_argument("--timeout", type=float, help="seconds for the whole session")
    parser.add_argument("--wait", type=float, help="seconds to wait for a planner")
    parser.add_argument("--out", help="folder for the record (JSON) and picture (PNG)")
    parser.add_argument("--execute", action="store_true", help="execute an accepted trajectory")
    parser.add_argument("--json", action="store_true", help="last stdout line: result as JSON")
    add_zenoh_args(parser, "solve")
    parser.set_defaults(func=run)


def say(text: str) -> None:
    """One progress line on stdout."""
    print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    """Submit one session and print its progress and result; exit 0 when it succeeded."""
    from clients.session_client import FollowCfg, error_summary, start_session
    from services.messages import SolveRequest
    from services.wire import MessageError
    from services.zenoh_config import (
        Keys,
        RemoteError,
        StopRequested,
        open_session,
        stop_on_signals,
    )

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s solve %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    try:
        fields = given(
            args,
            method="method",
            budget="budget",
            seed="seed",
            features="features",
            graph_seed="graph_seed",
        )
        request = SolveRequest(args.world, args.critic, **fields)
        timing = FollowCfg(**given(args, session_timeout="timeout", planner_wait="wait"))
    except (MessageError, ValueError) as err:
        print(f"blind solve: {err}", flush=True)
        return 2
    with open_session(cfg) as session:
        token = session.liveliness().declare_token(keys.alive("solve", args.id))
        try:
            planner, sid = start_session(session, keys, request, args.planner, timing, say, stop)
            say(f"session {sid} on planner {planner}: {request.method} on {args.world}, critic "
                f"{args.critic}")  # fmt: skip
            summary, code = _follow(session, keys, request, planner, sid, timing, stop, args)
        except RemoteError as err:
            say(f"error: {err}")
            summary, code = error_summary(str(err)), 2
        except StopRequested:
            say("stopped before a planner took the session")
            summary, code = None, INTERRUPTED
        finally:
            token.undeclare()
    if args.json and summary is not None:
        print(json.dumps(summary), flush=True)
    return code


def _follow(
    session: zenoh.Session,
    keys: Keys,
    request: SolveRequest,
    planner: str,
    sid: str,
    timing: FollowCfg,
    stop: threading.Event,
    args: argparse.Namespace,
) -> tuple[dict | None, int]:
    """Follow the session; on Ctrl-C cancel it. Record and picture are written before the
    trajectory is executed, so a world that is gone by then loses nothing but the execution."""
    from clients.session_client import (
        cancel,
        describe,
        describe_execution,
        execute,
        follow,
        write_record,
    )
    from services.zenoh_config import RemoteError, StopRequested

    try:
        record = follow(
            session,
            keys,
            sid,
            planner,
            request.critic,
            timing,
            lambda e: say(describe(e)),
            stop,
            say,
        )
    except StopRequested:
        try:
            status = cancel(session, keys, sid)
            say(f"session {sid} cancelled ({status.result.status if status.result else ''})")
        except RemoteError as err:
            say(f"session {sid} not cancelled: {err}; it runs on at planner {planner}")
        return None, INTERRUPTED
    result = record.result
    assert result is not None
    summary = result.summary()
    say(
        f"session {result.session}: {result.status}; teaching effort {result.teaching_effort}, "
        f"success {result.success}, path length {result.path_length:.2f} rad, "
        f"{result.wall_time:.1f} s"
    )
    if args.out:
        summary.update(write_record(session, keys, record, Path(args.out)))
        say(f"record: {summary['record']}")
        if "picture" in summary:
            say(f"picture: {summary['picture']}")
    if args.execute and result.accepted:
        try:
            run_ = execute(session, keys, args.world, result.trajectory)
        except RemoteError as err:
            say(f"not executed: {err}")
            summary["execute_error"] = str(err)
            return summary, 2
        summary["executed_contacts"] = list(run_.contacts)
        say(describe_execution(run_))
    return summary, 0 if result.success else 1
