"""`blind critic oracle|console|web`: critics that review a planner's candidates over zenoh.

Each reviews the candidates meant for it once through `clients.critic_loop.CriticLoop` and puts a
`CritiqueMsg`; a candidate put again after its critique was lost gets the same critique again.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from clients.cli_args import add_zenoh_args, cfg_from_args, given
from services.messages import (
    CandidateMsg,
    ProblemMsg,
    Truth,
)
from services.zenoh_config import Keys, RemoteError, open_session, stop_on_signals

if TYPE_CHECKING:
    from blind_engine.loop.critique import Accept, Critique

log = logging.getLogger(__name__)


def run_oracle(args: argparse.Namespace) -> int:
    """Review, with the exact checker on the world's truth, the candidates of one world."""
    from clients.critic_loop import CriticLoop, to_candidate, wait_query
    from clients.oracle import OracleCritic
    from services.scene_messages import scene_from_messages
    from sim_scenes.ground_truth import GroundTruth

    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s critic {args.id} %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    with open_session(cfg) as session:
        try:
            problem = wait_query(
                session, keys.world(args.world, "problem"), ProblemMsg, stop, args.wait
            )
            truth = wait_query(session, keys.world(args.world, "truth"), Truth, stop, args.wait)
        except RemoteError as err:
            if stop.is_set():
                return 0
            log.error("cannot review for world %s: %s", args.world, err)
            return 2
        oracle = OracleCritic(
            GroundTruth(scene_from_messages(problem, truth)),
            problem.goal_q,
            **given(args, goal_tolerance="goal_tolerance"),
        )

        def review(msg: CandidateMsg) -> Accept | Critique | None:
            if msg.world != args.world or msg.critic != args.id:
                return None
            started = time.perf_counter()
            verdict = oracle.review(to_candidate(msg))
            labels = getattr(verdict, "labels", None)
            bad = [k + 1 for k, good in enumerate(labels or ()) if not good]
            said = "accept" if labels is None else f"bad segments {bad}" if bad else "goal missed"
            log.info(
                "session %s iteration %d: %s (reviewed in %.1f ms)",
                msg.session,
                msg.iteration,
                said,
                1000 * (time.perf_counter() - started),
            )
            return verdict

        loop = CriticLoop(session, keys, args.id, "*")
        token = session.liveliness().declare_token(keys.alive("critic", args.id))
        print("ready", flush=True)
        try:
            return loop.serve(review, stop)
        finally:
            token.undeclare()
            loop.close()


def _checked(ident: str, what: str, command: str) -> str | None:
    """The id of a --session or --world option, or None after saying why it is refused."""
    from clients.critic_loop import checked_id

    try:
        return checked_id(ident, what)
    except ValueError as err:
        print(f"blind critic {command}: {err}", file=sys.stderr)
        return None


def run_console(args: argparse.Namespace) -> int:
    """A person's critic in the terminal for one session."""
    from clients.console_critic import ConsoleCfg, ConsoleCritic

    sid = _checked(args.session, "session", "console")
    if sid is None:
        return 2
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    console_cfg = ConsoleCfg(**given(args, out="out", wait="wait"))
    with open_session(cfg) as session:
        critic = ConsoleCritic(session, keys, args.id, sid, console_cfg, stop)
        token = session.liveliness().declare_token(keys.alive("critic", args.id))
        try:
            if not critic.wait_until_alive():
                return 0 if stop.is_set() else 2
            print(f"console critic {args.id} waiting for candidates of session {sid}", flush=True)
            return critic.run()
        finally:
            token.undeclare()


def run_web(args: argparse.Namespace) -> int:
    """The 3-D web page critic for one session, or for the sessions of one world."""
    from clients.web_critic import WebCritic, WebCriticCfg
    from clients.web_page import PageCfg

    sid, world = args.session, args.world
    if (sid or world) != _checked(sid or world, "session" if sid else "world", "web"):
        return 2
    logging.basicConfig(level=logging.INFO, format=f"%(asctime)s critic {args.id} %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    page = PageCfg(**given(args, fps="fps"))
    web_cfg = WebCriticCfg(page=page, **given(args, host="host", port="port"))
    with open_session(cfg) as session:
        critic = WebCritic(session, keys, args.id, sid, world, web_cfg)
        token = session.liveliness().declare_token(keys.alive("critic", args.id))
        what = f"session {sid}" if sid else f"world {world} (critic {args.id})"
        print(f"web critic for {what}: page at {critic.url}", flush=True)
        try:
            return critic.serve(stop)
        finally:
            token.undeclare()


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind critic oracle` and `blind critic console`."""
    parser = subparsers.add_parser("critic", help="review candidates: oracle, console or web")
    roles = parser.add_subparsers(dest="critic_role", required=True, metavar="KIND")
    oracle = roles.add_parser("oracle", help="exact checker on a world's full geometry")
    oracle.add_argument("--world", required=True, help="id of the world whose candidates to review")
    oracle.add_argument("--wait", type=float, default=120.0, help="seconds to wait for the world")
    oracle.add_argument(
        "--goal-tolerance", type=float, help="rad or m per joint at the goal (default 1e-3)"
    )
    add_zenoh_args(oracle, "oracle")
    oracle.set_defaults(func=run_oracle)
    console = roles.add_parser("console", help="a person's critic in this terminal")
    console.add_argument("--session", required=True, help="session id printed by blind solve")
    console.add_argument("--out", type=Path, help="folder for the pictures (default out/console)")
    console.add_argument(
        "--wait", type=float, help="seconds to wait for a session no planner knows (default 60)"
    )
    add_zenoh_args(console, "console")
    console.set_defaults(func=run_console)
    web = roles.add_parser("web", help="a 3-D page in the browser for people to critique on")
    target = web.add_mutually_exclusive_group(required=True)
    target.add_argument("--session", help="session id printed by blind solve")
    target.add_argument("--world", help="every session on this world that names this critic")
    web.add_argument("--host", help="address to serve the page on (default 127.0.0.1)")
    web.add_argument("--port", type=int, help="port of the page (default 8080; 0: any free)")
    web.add_argument(
        "--fps", type=float, help="frames per second of the moving arm (default 10; 0: still)"
    )
    add_zenoh_args(web, "web")
    web.set_defaults(func=run_web)
