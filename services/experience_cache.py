"""Experience graphs shared by a planner's sessions: G_exp is planned once per world, map,
settings and graph seed, kept in memory and on disk, and reused by every session on that world
(Algorithm 1 allows reusing G_exp for new problems in the same world).

A graph is stored in the format `blind eval` saves (`ExperienceGraph.to_npz_bytes`) as
`<folder>/<world>_<key>.npz`; a world where no G_exp can be planned gets `<world>_<key>.none`
holding the reason, so its graph methods' sessions fail at once, as in the evaluation. Only one
session builds a given graph; the others wait for it (`fetch_or_claim`).
"""

from __future__ import annotations

import functools
import hashlib
import os
import threading
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from services.messages import Observation

#: graphs (or reasons) kept in memory; the rest are read from disk again when needed
IN_MEMORY: int = 32
#: characters of the key in file names (64 bits of the sha256)
KEY_CHARS: int = 16


@functools.cache
def code_digest() -> str:
    """A digest of the planning code and robot model (blind_engine, sim_scenes): a graph planned
    by other code is another graph."""
    import blind_engine
    import sim_scenes

    h = hashlib.sha256()
    for package in (blind_engine, sim_scenes):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".toml", ".urdf"):
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def map_bytes(observation: Observation) -> bytes:
    """The observed map as the planner sees it (origin, resolution, voxel states), as bytes: a
    new sensing of the same map (another `seq` or `stamp`) is the same map."""
    states = observation.grid_states
    return b"".join(
        (
            observation.grid_origin.tobytes(),
            np.float64(observation.resolution).tobytes(),
            np.asarray(states.shape, dtype="<i8").tobytes(),
            states.tobytes(),
        )
    )


def graph_key(world: str, problem: bytes, grid: bytes, settings: str, seed: int) -> str:
    """What identifies a G_exp: the world, its problem (encoded ProblemMsg), its observed map
    (origin, resolution and voxel states as bytes), the methods' settings, the graph seed and the
    code that plans it."""
    h = hashlib.sha256(f"{world}|{seed}|{settings}|{code_digest()}|".encode())
    for part in (problem, grid):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


class ExperienceCache:
    """Graphs by key: npz bytes (a graph), str (why none can be planned), or unknown (None)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self._memory: OrderedDict[str, bytes | str] = OrderedDict()
        self._lock = threading.Lock()
        self._builders: dict[str, threading.Lock] = {}

    def _path(self, world: str, key: str, suffix: str) -> Path:
        return self.folder / f"{world}_{key[:KEY_CHARS]}{suffix}"

    def get(self, world: str, key: str) -> bytes | str | None:
        """The graph of key (npz bytes), the reason it cannot be planned, or None if unknown."""
        with self._lock:
            if key in self._memory:
                self._memory.move_to_end(key)
                return self._memory[key]
        graph, none = self._path(world, key, ".npz"), self._path(world, key, ".none")
        if graph.exists():
            found: bytes | str = graph.read_bytes()
        elif none.exists():
            found = none.read_text()
        else:
            return None
        self._remember(key, found)
        return found

    def _remember(self, key: str, value: bytes | str) -> None:
        with self._lock:
            self._memory[key] = value
            while len(self._memory) > IN_MEMORY:
                self._memory.popitem(last=False)

    def fetch_or_claim(self, world: str, key: str, check: Callable[[], None]) -> bytes | str | None:
        """The graph of key if known; else None, and the caller must build it and `put` it (or
        `release` the claim). Waits while another caller builds it, calling check (which raises
        to give up) twice a second."""
        while True:
            found = self.get(world, key)
            if found is not None:
                return found
            with self._lock:
                builder = self._builders.setdefault(key, threading.Lock())
            if builder.acquire(timeout=0.5):
                found = self.get(world, key)
                if found is None:
                    return None
                builder.release()
                return found
            check()

    def put(self, world: str, key: str, value: bytes | str) -> None:
        """Keep a graph (npz bytes) or the reason there is none, on disk then in memory, and
        release the caller's claim."""
        path = self._path(world, key, ".npz" if isinstance(value, bytes) else ".none")
        partial = path.with_suffix(f".{os.getpid()}.part")
        partial.write_bytes(value if isinstance(value, bytes) else value.encode())
        partial.replace(path)
        self._remember(key, value)
        self.release(key)

    def release(self, key: str) -> None:
        """Give up a claim without a graph (the builder died): the next waiter builds it."""
        with self._lock:
            builder = self._builders.get(key)
        if builder is not None and builder.locked():
            builder.release()
