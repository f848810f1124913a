"""Where the evaluation's jobs run (an `Engine`: this machine's worker processes, or a Dask
cluster), each outcome recorded as it finishes: a record appended to a log, a crash to the
errors file. The engine decides only where a job runs, never what it computes: every episode is
seeded by itself, so the records are the same on every engine."""

from __future__ import annotations

import json
import os
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol

from tqdm import tqdm

from clients.eval_plan import ERRORS_FILE, Episode, EvalCfg
from services.zenoh_config import die_with_parent


def _attempt(job: Callable[[Any, EvalCfg], dict], item: Any, cfg: EvalCfg) -> dict[str, Any]:
    """Run one job in a worker; a crash becomes an error entry, logged and retried on resume."""
    try:
        return {"done": job(item, cfg)}
    except Exception as err:
        return {
            "error": {
                "job": job.__name__,
                "item": asdict(item) if isinstance(item, Episode) else list(item),
                "error": f"{type(err).__name__}: {err}",
                "traceback": traceback.format_exc(),
            }
        }


def _die_with(parent: int) -> None:
    """In a worker: end with the evaluation that started it (killed, or ended by a signal
    without a clean shutdown), rather than run on its jobs; also if it is gone already."""
    die_with_parent()
    if os.getppid() != parent:
        os._exit(1)


class Engine(Protocol):
    """Where the evaluation's jobs run: this machine's worker processes, or a cluster."""

    def run(
        self, job: Callable[[Any, EvalCfg], dict], items: Sequence[Any], cfg: EvalCfg
    ) -> Iterator[dict[str, Any]]:
        """Outcomes of job(item, cfg) (see `_attempt`), as they finish."""
        ...


@dataclass(frozen=True)
class LocalEngine:
    """Spawned worker processes of this machine (one: the jobs run in this process); a
    worker ends when the evaluation's process does."""

    workers: int

    def run(
        self, job: Callable[[Any, EvalCfg], dict], items: Sequence[Any], cfg: EvalCfg
    ) -> Iterator[dict[str, Any]]:
        """Outcomes of the jobs, from `workers` processes (or this one)."""
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield _attempt(job, item, cfg)
            return
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(items)),
            mp_context=get_context("spawn"),
            initializer=_die_with,
            initargs=(os.getpid(),),
        )
        try:
            pending = {pool.submit(_attempt, job, item, cfg) for item in items}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    yield future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True)
class DaskEngine:
    """The workers of a running Dask distributed cluster (its scheduler's address). They must
    import this package and see the evaluation's output folder (one machine, or a shared
    filesystem): records are written here, experience graphs where the workers plan them."""

    scheduler: str

    def run(
        self, job: Callable[[Any, EvalCfg], dict], items: Sequence[Any], cfg: EvalCfg
    ) -> Iterator[dict[str, Any]]:
        """Outcomes of the jobs, from the cluster's workers, as they finish."""
        from distributed import Client, as_completed

        with Client(self.scheduler) as client:
            futures = [client.submit(_attempt, job, item, cfg, pure=False) for item in items]
            try:
                for future in as_completed(futures):
                    yield future.result()
            finally:
                client.cancel(futures)


def record_outcomes(
    outcomes: Iterable[dict], log: Path, cfg: EvalCfg, bar: tqdm, label: str
) -> list[dict]:
    """Append each finished outcome's record to `log` and each failure to the errors file, as
    they arrive (so an interrupted run resumes); return the error entries."""
    errors: list[dict] = []
    with open(log, "a") as f:
        for outcome in outcomes:
            if "done" in outcome:
                f.write(json.dumps(outcome["done"]) + "\n")
                f.flush()
            else:
                error = outcome["error"]
                errors.append(error)
                with open(cfg.out / ERRORS_FILE, "a") as err_file:
                    err_file.write(json.dumps(error) + "\n")
                bar.write(f"{label}{error['item']} failed: {error['error']}")
            bar.update()
    return errors


def run_jobs(
    job: Callable[[Any, EvalCfg], dict],
    items: Sequence[Any],
    cfg: EvalCfg,
    log: Path,
    bar: tqdm,
    engine: Engine,
) -> list[dict]:
    """Run the jobs on the engine, recording each outcome as it finishes."""
    return record_outcomes(engine.run(job, items, cfg), log, cfg, bar, job.__name__)
