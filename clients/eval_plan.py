"""What an evaluation runs: its settings, its episodes and their seeds, and the records of an
earlier run of it (an interrupted evaluation resumes from them).

Episodes are tasks x methods x variations x runs, each seeded from (task, method, variation, run)
through `np.random.SeedSequence`, so that a record is the same whichever worker made it.
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from blind_engine.loop.config import BlindCfg
from blind_engine.methods.config import MethodCfg
from blind_engine.methods.registry import (
    METHOD_NAMES,
)
from blind_engine.task.features import DEFAULT_FEATURES, FEATURE_SETS
from clients.oracle import GOAL_TOLERANCE

#: file names inside the output directory
RECORDS_FILE = "episodes.jsonl"

ERRORS_FILE = "errors.jsonl"


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode())


def episode_seed(base: int, task: str, method: str, variation: int, run: int) -> int:
    """The seed of one episode's generator, a function of the base seed and the episode alone."""
    spawn_key = (_name_key(task), _name_key(method), variation, run)
    return int(np.random.SeedSequence(base, spawn_key=spawn_key).generate_state(1, np.uint64)[0])


def world_seed(base: int, task: str, variation: int, run: int | None = None) -> int:
    """The seed of an experience graph: of a world's run (`run` given: each run plans its own) or
    of the world (shared by all its runs)."""
    spawn_key = (_name_key(task), variation) + (() if run is None else (run,))
    return int(np.random.SeedSequence(base, spawn_key=spawn_key).generate_state(1, np.uint64)[0])


#: the experience-graph protocols: "run" plans one G_exp per world and run, from the run's own
#: seed, so that runs are independent draws as in the paper; "shared" plans one per world for
#: all its runs (the protocol of the results before issue 14)
GRAPH_PROTOCOLS: tuple[str, ...] = ("run", "shared")

#: key of a G_exp: (task, variation, run), run None when the world's runs share it
GraphKey = tuple[str, int, int | None]


@dataclass(frozen=True)
class EvalCfg:
    """What to evaluate and where to write it."""

    #: output directory for the records, tables, CSVs and plots
    out: Path = Path("eval")
    #: task names (sim_scenes/tasks/*.toml)
    tasks: tuple[str, ...] = ("box", "stove")
    #: method names of blind_engine.methods.METHOD_NAMES
    methods: tuple[str, ...] = METHOD_NAMES
    #: variation numbers of each task
    variations: tuple[int, ...] = tuple(range(20))
    #: independent runs per variation (paper: 5)
    runs: int = 5
    #: worker processes; 1 runs the episodes in this process
    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    #: feature set of the reward (blind_engine.features.FEATURE_SETS)
    features: str = DEFAULT_FEATURES
    #: base seed of every episode and world seed
    seed: int = 0
    #: query budget N_q: a failure when more candidates would be needed
    budget: int = BlindCfg.budget
    #: joint tolerance of the oracle's goal check, rad or m
    goal_tolerance: float = GOAL_TOLERANCE
    #: draw a progress bar with an ETA on stderr
    progress: bool = True
    #: experience-graph protocol of GRAPH_PROTOCOLS
    graphs: str = "run"
    #: where the experience graphs are kept (default: OUT/experience); evaluations with the same
    #: seed and protocol may share one folder, and its graphs, if the planners are unchanged
    experience_dir: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for name in ("runs", "workers", "budget"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.graphs not in GRAPH_PROTOCOLS:
            raise ValueError(f"graphs must be one of {GRAPH_PROTOCOLS}, got {self.graphs!r}")
        if self.experience_dir is not None:
            object.__setattr__(self, "experience_dir", Path(self.experience_dir))
        if self.features not in FEATURE_SETS:
            raise ValueError(
                f"unknown feature set {self.features!r}; choose one of {sorted(FEATURE_SETS)}"
            )
        if not self.tasks or not self.methods or not self.variations:
            raise ValueError(
                f"nothing to evaluate: tasks {self.tasks}, methods {self.methods}, "
                f"variations {self.variations}"
            )


@dataclass(frozen=True)
class Episode:
    """One method on one world for one run, with its seed."""

    task: str
    method: str
    variation: int
    run: int
    seed: int

    @property
    def key(self) -> tuple[str, str, int, int]:
        """What identifies the episode in the records."""
        return (self.task, self.method, self.variation, self.run)


def graph_key(cfg: EvalCfg, episode: Episode) -> GraphKey:
    """The G_exp an episode's graph method plans on, under the evaluation's protocol."""
    return (episode.task, episode.variation, episode.run if cfg.graphs == "run" else None)


def plan_episodes(cfg: EvalCfg) -> list[Episode]:
    """Every episode of the evaluation, ordered world by world so that workers reuse worlds."""
    return [
        Episode(task, method, variation, run, episode_seed(cfg.seed, task, method, variation, run))
        for task in cfg.tasks
        for variation in cfg.variations
        for run in range(cfg.runs)
        for method in cfg.methods
    ]


def load_records(
    path: Path, planned: Sequence[Episode], cfg: EvalCfg
) -> dict[tuple[str, str, int, int], dict]:
    """Finished episodes of an earlier, interrupted evaluation in `path`, by episode key.

    A last line cut short by the interruption is dropped (the file is rewritten without it).
    Raises ValueError when a planned episode was recorded with another seed, feature set,
    budget or graph protocol (records without one used "shared"), since the two would not be the
    same experiment.
    """
    if not path.exists():
        return {}
    seeds = {e.key: e.seed for e in planned}
    lines = path.read_text().splitlines()
    records: dict[tuple[str, str, int, int], dict] = {}
    kept: list[str] = []
    for number, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as err:
            if number == len(lines):
                continue
            raise ValueError(
                f"{path}:{number} is not a JSON record ({err}); fix or remove it"
            ) from err
        key = (rec["task"], rec["method"], int(rec["variation"]), int(rec["run"]))
        if key in seeds:
            ours = {
                "seed": seeds[key],
                "features": cfg.features,
                "budget": cfg.budget,
                "graphs": cfg.graphs,
            }
            theirs = {name: rec[name] for name in ("seed", "features", "budget")}
            theirs["graphs"] = rec.get("graphs", "shared")
            if ours != theirs:
                raise ValueError(
                    f"{path}:{number}: episode {key} was recorded with {theirs}, this evaluation "
                    f"runs it with {ours}; use another --out"
                )
        records[key] = rec
        kept.append(line)
    if len(kept) != len(lines):
        path.write_text("".join(line + "\n" for line in kept))
    return records


def method_cfg(cfg: EvalCfg) -> MethodCfg:
    """The methods' settings for an evaluation: defaults with its budget and feature set."""
    return MethodCfg(blind=BlindCfg(budget=cfg.budget, features=cfg.features))
