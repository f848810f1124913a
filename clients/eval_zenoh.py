"""`blind eval --via zenoh`: the scripted evaluation through running services, not in-process.

The episodes, seeds, feature set and budget are those of `clients.evaluation.plan_episodes`; each
episode is one session (its seed the solve request's seed) on one of N `blind planner`
processes, reviewed by the `blind critic oracle` of its world, all started here as zenoh peers
on loopback (this process listens on a free `tcp/127.0.0.1` port, the children connect to it).
Worlds are served one at a time: a `blind world` and its oracle per (task, variation).

Records go to the same `episodes.jsonl` (resumable, `via: "zenoh"`; a directory holding
in-process records is refused) and the same report. What the services cannot give is missing
from them: per iteration only `iteration`, `labels`, `bad_segments` and `critic` are kept (no
oracle contacts, goal check, timings, weights or guidance path), and there is no `reward_graph`,
so no reward plot. Graph methods use the G_exp of the evaluation's shared-graph protocol: each
session names its world's seed (`world_seed`) as its graph seed, the planner plans that G_exp
once per world and shares it, so the records are those of the in-process evaluation in every
field they hold. `wall_time` is the planner's session time (worker start, world fetch and
critique round trips included); `prepare_time` is the world's and oracle's start-up, charged to
the world's first episode. A service that dies ends the evaluation with ServiceDiedError;
finished episodes stay recorded.
"""

from __future__ import annotations

import os
import queue
import shutil
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from clients.eval_plan import (
    RECORDS_FILE,
    Episode,
    EvalCfg,
    graph_key,
    load_records,
    plan_episodes,
    world_seed,
)
from clients.eval_pool import record_outcomes
from clients.evaluation import EvalResult
from clients.processes import ProcessGroup, free_port
from clients.session_client import FollowCfg, SessionLog, solve_remote
from services.messages import SERVICE_ENDS, SolveRequest
from services.zenoh_config import ANY_LOOPBACK, Keys, RemoteError, ZenohCfg, alive, open_session


@dataclass(frozen=True)
class ZenohEvalCfg:
    """How the evaluation runs its services."""

    #: `blind planner` processes; each serves one session at a time
    planners: int = 2
    #: seconds one session may take
    session_timeout: float = 1800.0
    #: seconds a world, oracle or planner may take to come up
    startup_timeout: float = 300.0

    def __post_init__(self) -> None:
        if self.planners < 1 or self.session_timeout <= 0 or self.startup_timeout <= 0:
            raise ValueError(
                f"need planners >= 1 and positive timeouts, got {self.planners}, "
                f"{self.session_timeout}, {self.startup_timeout}"
            )


def wait_alive(
    services: ProcessGroup, session: Any, keys: Keys, role: str, ident: str, timeout: float
) -> None:
    """Wait for the liveliness token of role/ident while watching the children."""
    deadline = time.monotonic() + timeout
    while True:
        services.check()
        try:
            alive(session, keys, role, ident, 0.5)
            return
        except RemoteError:
            if time.monotonic() > deadline:
                raise RemoteError(
                    f"{role} {ident} not alive after {timeout} s; see {services.folder}"
                ) from None


@contextmanager
def running_services(out: Path) -> Iterator[tuple[ProcessGroup, Any, Keys]]:
    """A zenoh peer listening on a free loopback port and the services connecting to it.

    Every child is stopped on leaving, also on Ctrl-C or SIGTERM (turned into KeyboardInterrupt).
    """
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    hub = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"blind-eval-{os.getpid()}"
    services = ProcessGroup(logs, ("--prefix", prefix, "--listen", ANY_LOOPBACK, "--connect", hub))
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        with open_session(ZenohCfg(listen=(hub,), connect=(), prefix=prefix)) as session:
            try:
                yield services, session, Keys(prefix)
            finally:
                services.stop_all()
    finally:
        signal.signal(signal.SIGTERM, previous)


def episode_record(
    episode: Episode, cfg: EvalCfg, log: SessionLog, prepare_time: float
) -> dict[str, Any]:
    """The evaluation record of an episode run as a session, in the in-process record's form.

    The wire's stand-ins for "none" (effort = candidates shown, an empty trajectory, length 0)
    become None again, as in `EpisodeResult`.
    """
    result = log.result
    assert result is not None
    approved = result.trajectory.tolist() if len(result.trajectory) else None
    iterations = [
        {
            "iteration": c.iteration,
            "labels": None if c.accept else list(c.labels),
            "bad_segments": [k for k, good in enumerate(c.labels) if not good],
            "critic": c.critic,
        }
        for c in sorted(log.critiques, key=lambda c: c.iteration)
    ]
    return {
        "task": episode.task,
        "method": episode.method,
        "variation": episode.variation,
        "run": episode.run,
        "seed": episode.seed,
        "features": cfg.features,
        "budget": cfg.budget,
        "graphs": cfg.graphs,
        "success": result.success,
        "status": result.status,
        # TRAJOPT has no critique loop: its in-process records hold no effort
        "teaching_effort": None if episode.method == "trajopt" else result.teaching_effort,
        "path_length": result.path_length if approved is not None else None,
        "wall_time": result.wall_time,
        "prepare_time": prepare_time,
        "iterations": iterations,
        "trajectory": approved,
        "via": "zenoh",
        "planner": result.planner,
        "session": result.session,
    }


def _error(episode: Episode, message: str) -> dict[str, Any]:
    return {"job": "session", "item": asdict(episode), "error": message, "traceback": ""}


def _run_world(
    world: tuple[str, int],
    episodes: Sequence[Episode],
    cfg: EvalCfg,
    zcfg: ZenohEvalCfg,
    services: ProcessGroup,
    session: Any,
    keys: Keys,
) -> Iterator[dict[str, Any]]:
    """Start a world and its oracle, run its episodes on the planners, stop them; outcomes."""
    task, variation = world
    wid, oracle = f"{task}-v{variation}", f"oracle-{task}-v{variation}"
    started = time.perf_counter()
    services.start(wid, ["world", "--id", wid, "--task", task, "--variation", str(variation)])
    services.start(
        oracle,
        [
            *("critic", "oracle", "--id", oracle, "--world", wid),
            *("--wait", str(zcfg.startup_timeout), "--goal-tolerance", repr(cfg.goal_tolerance)),
        ],
    )
    try:
        wait_alive(services, session, keys, "world", wid, zcfg.startup_timeout)
        wait_alive(services, session, keys, "critic", oracle, zcfg.startup_timeout)
        prepare = [time.perf_counter() - started]
        todo: queue.Queue[Episode] = queue.Queue()
        for episode in episodes:
            todo.put(episode)
        outcomes: queue.Queue[dict[str, Any]] = queue.Queue()
        timing = FollowCfg(session_timeout=zcfg.session_timeout)

        def serve(planner: str) -> None:
            while True:
                try:
                    episode = todo.get_nowait()
                except queue.Empty:
                    return
                graph_seed = world_seed(cfg.seed, task, variation, graph_key(cfg, episode)[2])
                request = SolveRequest(
                    wid, oracle, episode.method, cfg.budget, episode.seed, cfg.features, graph_seed
                )
                try:
                    log = solve_remote(session, keys, request, planner, timing)
                except Exception as err:  # reported as the episode's error; the rest go on
                    outcomes.put({"error": _error(episode, f"{type(err).__name__}: {err}")})
                    continue
                assert log.result is not None
                if log.result.end in SERVICE_ENDS:
                    outcomes.put({"error": _error(episode, log.result.status)})
                else:
                    first = prepare.pop() if prepare else 0.0
                    outcomes.put({"done": episode_record(episode, cfg, log, first)})

        workers = [
            threading.Thread(target=serve, args=(f"planner{i}",), daemon=True)
            for i in range(zcfg.planners)
        ]
        for worker in workers:
            worker.start()
        for _ in episodes:
            while True:
                try:
                    yield outcomes.get(timeout=0.5)
                    break
                except queue.Empty:
                    services.check()
    finally:
        services.stop([wid, oracle])


def run_zenoh_evaluation(cfg: EvalCfg, zcfg: ZenohEvalCfg) -> EvalResult:
    """Run the episodes of cfg not yet in its records through services, then write the report."""
    from clients.eval_report import write_report

    start = time.perf_counter()
    cfg.out.mkdir(parents=True, exist_ok=True)
    planned = plan_episodes(cfg)
    path = cfg.out / RECORDS_FILE
    done = load_records(path, planned, cfg)
    inprocess = sorted(key for key, rec in done.items() if rec.get("via") != "zenoh")
    if inprocess:
        raise ValueError(
            f"{path} holds in-process records (first {inprocess[0]}, {len(inprocess)} in all), "
            "with fields sessions cannot give: use another --out"
        )
    todo = [e for e in planned if e.key not in done]
    worlds: dict[tuple[str, int], list[Episode]] = {}
    for episode in todo:
        worlds.setdefault((episode.task, episode.variation), []).append(episode)
    errors: list[dict] = []
    bars = {"disable": not cfg.progress, "dynamic_ncols": True}
    initial = len(planned) - len(todo)
    if todo:
        with (
            running_services(cfg.out) as (services, session, keys),
            tqdm(total=len(planned), initial=initial, unit="episode", **bars) as bar,
        ):
            for i in range(zcfg.planners):
                state = str(services.folder / f"planner{i}-state")
                shutil.rmtree(state, ignore_errors=True)  # an earlier run's sessions are not ours
                services.start(
                    f"planner{i}", ["planner", "--id", f"planner{i}", "--state-dir", state]
                )
            for i in range(zcfg.planners):
                wait_alive(services, session, keys, "planner", f"planner{i}", zcfg.startup_timeout)
            for world, episodes in worlds.items():
                bar.set_description(f"{world[0]} v{world[1]}")
                outcomes = _run_world(world, episodes, cfg, zcfg, services, session, keys)
                errors += record_outcomes(outcomes, path, cfg, bar, "")
    done = load_records(path, planned, cfg)
    records_ = tuple(done[e.key] for e in planned if e.key in done)
    summary = write_report(records_, cfg.tasks, cfg.methods, cfg.out)
    return EvalResult(records_, summary, tuple(errors), len(todo), 0, time.perf_counter() - start)
