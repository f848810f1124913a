"""`blind eval --check RECORDS`: replay recorded episodes with their seeds and report differences.

A change meant to keep behaviour must give, episode for episode, the same trajectories, efforts,
labels and verdicts as the records made before it. The selected episodes are run again exactly as
`blind eval` ran them (same base seed, feature set, budget and graph protocol; records without
one shared a G_exp per world; experience graphs planned afresh
in a temporary folder, so that a change to their planning shows too), and each replay is compared
field by field with its record; floats must be equal, not close.
"""

from __future__ import annotations

import gzip
import json
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from clients.eval_plan import Episode, EvalCfg, episode_seed
from clients.evaluation import run_planned

#: episode fields that must be equal, in the order a difference is looked for (those a record
#: lacks, e.g. `end` in records made before it existed, are skipped)
EPISODE_FIELDS: tuple[str, ...] = ("success", "end", "status", "teaching_effort", "fallback")
#: per-iteration fields that must be equal (those a record lacks, e.g. over zenoh, are skipped)
ITERATION_FIELDS: tuple[str, ...] = (
    "path",
    "planner_status",
    "targets_met",
    "labels",
    "bad_segments",
    "contacts",
    "reaches_goal",
)
#: float fields, equal to within the check's tolerance (0: bit-identical): per episode, and per
#: iteration
FLOAT_FIELDS: tuple[str, ...] = ("path_length", "trajectory")
ITERATION_FLOATS: tuple[str, ...] = ("weights",)


@dataclass(frozen=True)
class Selection:
    """Which recorded episodes to replay; None selects every value found in the records."""

    tasks: tuple[str, ...] | None = None
    methods: tuple[str, ...] | None = None
    variations: tuple[int, ...] | None = None
    #: run numbers 0..runs-1
    runs: int | None = None

    def __call__(self, record: dict[str, Any]) -> bool:
        """Whether a record is selected."""
        return (
            (self.tasks is None or record["task"] in self.tasks)
            and (self.methods is None or record["method"] in self.methods)
            and (self.variations is None or record["variation"] in self.variations)
            and (self.runs is None or record["run"] < self.runs)
        )


@dataclass(frozen=True)
class Mismatch:
    """An episode whose replay differs from its record, at its first differing field."""

    #: (task, method, variation, run)
    key: tuple[str, str, int, int]
    #: where the difference is, e.g. `iterations[2].labels` or `trajectory[13][4]`
    field: str
    recorded: Any
    replayed: Any

    def __str__(self) -> str:
        task, method, variation, run = self.key
        return (
            f"{task} {method} v{variation} run {run}: {self.field} recorded "
            f"{_short(self.recorded)}, replayed {_short(self.replayed)}"
        )


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 120 else text[:117] + "..."


def read_records(path: Path) -> list[dict[str, Any]]:
    """The records of an `episodes.jsonl` or `episodes.jsonl.gz` file; ValueError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no records file at {path}")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as f:
        lines = [line for line in f.read().splitlines() if line.strip()]
    try:
        return [json.loads(line) for line in lines]
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} holds a line that is not JSON: {err}") from err


def first_difference(
    recorded: dict[str, Any], replayed: dict[str, Any], tolerance: float = 0.0
) -> tuple[str, Any, Any]:
    """The first field (name, recorded value, replayed value) where two records differ, or
    ("", None, None) when they agree: discrete fields exactly, floats to within tolerance
    relative to max(1, |value|). Discrete fields are compared first, so that a real change of
    outcome is named before the float noise it causes."""
    for name in EPISODE_FIELDS:
        if name in recorded and recorded[name] != replayed.get(name):
            return name, recorded.get(name), replayed.get(name)
    ours, theirs = recorded.get("iterations", []), replayed.get("iterations", [])
    if len(ours) != len(theirs):
        return "iterations (count)", len(ours), len(theirs)
    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        for name in ITERATION_FIELDS:
            if name in a and a[name] != b.get(name):
                return f"iterations[{i}].{name}", a[name], b.get(name)
    for name in FLOAT_FIELDS:
        where = _float_difference(recorded.get(name), replayed.get(name), tolerance)
        if where is not None:
            return f"{name}{where[0]}", where[1], where[2]
    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        for name in ITERATION_FLOATS:
            where = _float_difference(a.get(name), b.get(name), tolerance) if name in a else None
            if where is not None:
                return f"iterations[{i}].{name}{where[0]}", where[1], where[2]
    return "", None, None


def _float_difference(a: Any, b: Any, tolerance: float) -> tuple[str, Any, Any] | None:
    """Where two JSON values of floats (nested lists, None) first differ beyond tolerance:
    (index suffix such as `[13][4]`, a, b), or None."""
    if a is None or b is None or isinstance(a, (int, float)) or isinstance(b, (int, float)):
        if a is None or b is None:
            return None if a is b else ("", a, b)
        if not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
            return "", a, b
        return None if abs(a - b) <= tolerance * max(1.0, abs(a)) else ("", a, b)
    if len(a) != len(b):
        return " (length)", len(a), len(b)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        inner = _float_difference(x, y, tolerance)
        if inner is not None:
            return f"[{i}]{inner[0]}", inner[1], inner[2]
    return None


def replay(
    records: Sequence[dict[str, Any]],
    seed: int,
    workers: int,
    progress: bool,
    tolerance: float = 0.0,
) -> list[Mismatch]:
    """Run the recorded episodes again; the mismatches (an episode that failed to run is one)."""
    groups: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for record in records:
        protocol = record.get("graphs", "shared")
        groups.setdefault((record["features"], record["budget"], protocol), []).append(record)
    mismatches = []
    for (features, budget, protocol), group in groups.items():
        episodes = []
        for r in group:
            ep = Episode(r["task"], r["method"], r["variation"], r["run"], r["seed"])
            if episode_seed(seed, *ep.key) != ep.seed:
                raise ValueError(
                    f"episode {ep.key} was recorded with a base seed other than {seed}; "
                    "pass the evaluation's --seed"
                )
            episodes.append(ep)
        with tempfile.TemporaryDirectory(prefix="blind-check-") as out:
            cfg = EvalCfg(
                out=Path(out),
                tasks=tuple(dict.fromkeys(e.task for e in episodes)),
                methods=tuple(dict.fromkeys(e.method for e in episodes)),
                variations=tuple(sorted({e.variation for e in episodes})),
                workers=workers,
                features=features,
                seed=seed,
                budget=budget,
                progress=progress,
                graphs=protocol,
            )
            done, errors, _, _ = run_planned(cfg, episodes)
        by_key = {(r["task"], r["method"], r["variation"], r["run"]): r for r in done}
        failed = {tuple(e["item"].values())[:4]: e["error"] for e in errors if "item" in e}
        for record, episode in zip(group, episodes, strict=True):
            replayed = by_key.get(episode.key)
            if replayed is None:
                reason = failed.get(episode.key, "no record was written")
                mismatches.append(Mismatch(episode.key, "replay", "a record", reason))
                continue
            name, a, b = first_difference(record, replayed, tolerance)
            if name:
                mismatches.append(Mismatch(episode.key, name, a, b))
    return mismatches


def check(
    path: Path,
    selection: Selection,
    seed: int,
    workers: int,
    progress: bool,
    tolerance: float = 0.0,
) -> tuple[int, list[Mismatch]]:
    """Replay the selected records of a file: (episodes replayed, mismatches)."""
    chosen = [r for r in read_records(path) if selection(r)]
    if not chosen:
        raise ValueError(f"no episode of {path} matches {selection}")
    zenoh = [r for r in chosen if r.get("via") == "zenoh"]
    if zenoh:
        raise ValueError(
            f"{len(zenoh)} selected records were made over zenoh (e.g. {zenoh[0]['task']} "
            f"{zenoh[0]['method']} v{zenoh[0]['variation']}); replay in-process records"
        )
    return len(chosen), replay(chosen, seed, workers, progress, tolerance)
