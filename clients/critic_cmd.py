"""`blind critic oracle|console`: critics that review a planner's candidates over zenoh.

Both subscribe to `{p}/session/*/candidate`, review each candidate meant for them once, and put a
`CritiqueMsg`; a candidate put again after its critique was lost gets the same critique again.
"""

from __future__ import annotations

import argparse
import logging
import queue
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from services.messages import (
    CandidateMsg,
    CritiqueMsg,
    MessageError,
    Observation,
    ProblemMsg,
    ResultMsg,
    Truth,
    decode,
    encode,
)
from services.zenoh_config import (
    Keys,
    RemoteError,
    add_zenoh_args,
    cfg_from_args,
    open_session,
    query,
    stop_on_signals,
)

if TYPE_CHECKING:
    import threading

    import zenoh

    from blind_engine.loop.critique import Accept, Critique

log = logging.getLogger(__name__)

Review = Callable[[CandidateMsg], "Accept | Critique | None"]


def wait_query(
    session: zenoh.Session, key: str, cls: type, stop: threading.Event, timeout: float
) -> object:
    """Query key until it answers (a service may start later), at most timeout seconds."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return query(session, key, cls, timeout=2.0)
        except RemoteError as err:
            if stop.is_set() or time.monotonic() > deadline:
                raise RemoteError(f"{err} (gave up after {timeout} s)") from err
            log.info("waiting for %s: %s", key, err)
            stop.wait(0.5)


class CriticLoop:
    """Receives candidates on a zenoh thread; reviews them one at a time on the caller's thread."""

    def __init__(self, session: zenoh.Session, keys: Keys, critic_id: str, sessions: str) -> None:
        """Review candidates of `sessions` (a session id or `*`)."""
        self.session = session
        self.keys = keys
        self.critic_id = critic_id
        self.inbox: queue.Queue[tuple[float, CandidateMsg | ResultMsg]] = queue.Queue()
        #: critique sent per (session, iteration), and when
        self.answered: dict[tuple[str, int], tuple[float, bytes]] = {}
        self._subs = [
            session.declare_subscriber(keys.session(sessions, "candidate"), self._on_candidate),
            session.declare_subscriber(keys.session(sessions, "result"), self._on_result),
        ]

    def _on_candidate(self, sample: zenoh.Sample) -> None:
        try:
            self.inbox.put((time.monotonic(), decode(CandidateMsg, sample.payload.to_bytes())))
        except MessageError as err:
            log.warning("dropped a put on %s: %s", sample.key_expr, err)

    def _on_result(self, sample: zenoh.Sample) -> None:
        try:
            self.inbox.put((time.monotonic(), decode(ResultMsg, sample.payload.to_bytes())))
        except MessageError as err:
            log.warning("dropped a put on %s: %s", sample.key_expr, err)

    def serve(self, review: Review, stop: threading.Event, until_result: bool = False) -> int:
        """Review candidates until stop is set (or, with until_result, the first result)."""
        while not stop.is_set():
            try:
                received, item = self.inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            if isinstance(item, ResultMsg):
                if until_result:
                    print(f"session {item.session} ended: {item.status}", flush=True)
                    return 0 if item.success else 1
                continue
            key = (item.session, item.iteration)
            if key not in self.answered:
                verdict = review(item)
                if verdict is None:
                    continue
                labels = getattr(verdict, "labels", ())
                critique = CritiqueMsg(
                    item.session, self.critic_id, item.iteration, not labels, labels
                )
                self.answered[key] = (time.monotonic(), encode(critique))
            elif received < self.answered[key][0]:
                continue  # put again while we were reviewing it: answered already
            self.session.put(self.keys.session(item.session, "critique"), self.answered[key][1])
        return 0

    def close(self) -> None:
        """Undeclare the subscribers."""
        for sub in self._subs:
            sub.undeclare()


def to_candidate(msg: CandidateMsg) -> object:
    """The blind_engine Candidate of a wire candidate."""
    from blind_engine.loop.critique import Candidate

    return Candidate(
        msg.iteration, msg.trajectory, tuple(map(tuple, msg.segment_steps)), msg.ee_positions
    )


def run_oracle(args: argparse.Namespace) -> int:
    """Review, with the exact checker on the world's truth, the candidates of one world."""
    from clients.oracle import OracleCritic
    from services.world import scene_from_messages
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
            GroundTruth(scene_from_messages(problem, truth)), problem.goal_q, args.goal_tolerance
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


def draw_candidate(
    msg: CandidateMsg, observation: Observation | None, truth: Truth | None, path: Path
) -> Path:
    """A PNG of the gripper path per segment over the observed map and the world (side, top)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    occupied = (
        observation.grid_origin
        + (np.argwhere(observation.grid_states == 1) + 0.5) * observation.resolution
        if observation is not None
        else np.zeros((0, 3))
    )
    for ax, (i, j, name) in zip(axes, ((0, 2, "side (x-z)"), (0, 1, "top (x-y)")), strict=True):
        ax.scatter(occupied[:, i], occupied[:, j], s=1, c="0.6", label="observed occupied")
        for shape in (*truth.solids, *truth.hazards) if truth is not None else ():
            half = (
                shape.size / 2
                if shape.kind == "box"
                else np.array([shape.size[0], shape.size[0], shape.size[1] / 2])
            )
            corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * half
            world = corners @ shape.pose[:3, :3].T + shape.pose[:3, 3]
            lo, hi = world.min(axis=0), world.max(axis=0)
            ax.add_patch(
                plt.Rectangle(
                    (lo[i], lo[j]),
                    hi[i] - lo[i],
                    hi[j] - lo[j],
                    fill=False,
                    ec=shape.colour,
                    ls="-" if shape.sensed else "--",
                )
            )
        for k, (a, b) in enumerate(msg.segment_steps):
            seg = msg.ee_positions[a : b + 1]
            ax.plot(seg[:, i], seg[:, j], "-o", ms=2, label=f"segment {k + 1}")
            ax.annotate(str(k + 1), seg[len(seg) // 2, [i, j]], fontsize=9, weight="bold")
        ax.set_title(name)
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"session {msg.session}, candidate {msg.iteration} "
        "(dashed: hazards and solids the camera cannot see)"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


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

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(message)s")
    cfg = cfg_from_args(args)
    keys = Keys(cfg.prefix)
    stop = stop_on_signals()
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C must end input() too
    worlds: dict[str, tuple[Observation | None, Truth | None]] = {}

    with open_session(cfg) as session:

        def world_of(name: str) -> tuple[Observation | None, Truth | None]:
            if name not in worlds:
                found = []
                for what, cls in (("observation", Observation), ("truth", Truth)):
                    try:
                        found.append(query(session, keys.world(name, what), cls))
                    except RemoteError as err:
                        print(f"(no {what} of world {name}: {err})")
                        found.append(None)
                worlds[name] = (found[0], found[1])
            return worlds[name]

        def review(msg: CandidateMsg) -> Accept | Critique | None:
            from blind_engine.loop.critique import Accept, Critique
            from blind_engine.map.occupancy import OccupancyGrid

            observation, truth = world_of(msg.world)
            grid = (
                OccupancyGrid(
                    observation.grid_origin, observation.resolution, observation.grid_states
                )
                if observation is not None
                else None
            )
            rows = segment_rows(msg.ee_positions, msg.segment_steps, grid)
            picture = draw_candidate(
                msg, observation, truth, Path(args.out) / f"{msg.session}-{msg.iteration:02d}.png"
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
        "--goal-tolerance", type=float, default=1e-3, help="rad or m per joint at the goal"
    )
    add_zenoh_args(oracle, "oracle")
    oracle.set_defaults(func=run_oracle)
    console = roles.add_parser("console", help="a person's critic in this terminal")
    console.add_argument("--session", required=True, help="session id printed by blind solve")
    console.add_argument("--out", default="out/console", help="folder for the pictures")
    add_zenoh_args(console, "console")
    console.set_defaults(func=run_console)
