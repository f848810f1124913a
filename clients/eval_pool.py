"""The evaluation's jobs run in worker processes (or in this one), each outcome recorded as it
finishes: a record appended to a log, a crash to the errors file.
"""

from __future__ import annotations

import json
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

from clients.eval_plan import ERRORS_FILE, Episode, EvalCfg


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


def _execute(
    job: Callable[[Any, EvalCfg], dict], items: Sequence[Any], cfg: EvalCfg
) -> Iterator[dict[str, Any]]:
    """Outcomes of job(item, cfg) as they finish, from cfg.workers processes (or this one)."""
    if cfg.workers == 1 or len(items) <= 1:
        for item in items:
            yield _attempt(job, item, cfg)
        return
    pool = ProcessPoolExecutor(
        max_workers=min(cfg.workers, len(items)), mp_context=get_context("spawn")
    )
    try:
        pending = {pool.submit(_attempt, job, item, cfg) for item in items}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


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
) -> list[dict]:
    """Run the jobs in the worker pool, recording each outcome as it finishes."""
    return record_outcomes(_execute(job, items, cfg), log, cfg, bar, job.__name__)
