"""`blind critic oracle|console`: critics that review a planner's candidates over zenoh.

Both subscribe to `{p}/session/*/candidate`, review each candidate meant for them once, and put a
`CritiqueMsg`; a candidate put again after its critique was lost gets the same critique again.
"""

from __future__ import annotations

import argparse
import logging
import signal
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
    from blind_engine.map.occupancy import OccupancyGrid
    from sim_scenes.scene_spec import Scene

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


def run_console(args: argparse.Namespace) -> int:
    """A person's critic in the terminal for one session."""
    from clients.console import (
        HELP,
        AnswerError,
        Help,
        Show,
        format_segment,
        format_table,
        parse_answer,
        segment_rows,
    )
    from clients.critic_loop import CriticLoop
    from clients.world_view import world_view
    from sim_scenes.pictures import draw_candidate

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C must end input() too
    worlds: dict[str, tuple[Scene | None, OccupancyGrid | None]] = {}

    with open_session(cfg) as session:

        def review(msg: CandidateMsg) -> Accept | Critique | None:
            from blind_engine.loop.critique import Accept, Critique

            if msg.world not in worlds:
                worlds[msg.world] = world_view(session, keys, msg.world)
            scene, grid = worlds[msg.world]
            rows = segment_rows(msg.ee_positions, msg.segment_steps, grid)
            picture = draw_candidate(
                Path(args.out) / f"{msg.session}-{msg.iteration:02d}.png",
                f"session {msg.session}, candidate {msg.iteration}",
                msg.trajectory,
                msg.segment_steps,
                msg.ee_positions,
                scene,
                grid,
            )
            print(
                f"\ncandidate {msg.iteration} of at most {msg.budget} ({msg.method}, "
                f"world {msg.world})\n{format_table(rows)}\npicture: {picture}"
            )
            n = len(rows)
            while True:
                try:
                    text = input("critique> ")
                except EOFError:
                    stop.set()
                    return None
                try:
                    answer = parse_answer(text, n)
                except AnswerError as err:
                    print(f"{err}")
                    continue
                if isinstance(answer, Help):
                    print(HELP)
                elif isinstance(answer, Show):
                    print(
                        format_segment(
                            answer.index, msg.trajectory, msg.ee_positions, msg.segment_steps
                        )
                    )
                else:
                    return Accept() if answer.accept else Critique(answer.labels)

        loop = CriticLoop(session, keys, args.id, args.session)
        token = session.liveliness().declare_token(keys.alive("critic", args.id))
        print(
            f"console critic {args.id} waiting for candidates of session {args.session}", flush=True
        )
        try:
            return loop.serve(review, stop, until_result=True)
        except KeyboardInterrupt:
            print("\nleft the session without answering")
            return 130
        finally:
            token.undeclare()
            loop.close()


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind critic oracle` and `blind critic console`."""
    parser = subparsers.add_parser("critic", help="review candidates: oracle or console")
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
    console.add_argument("--out", default="out/console", help="folder for the pictures")
    add_zenoh_args(console, "console")
    console.set_defaults(func=run_console)
