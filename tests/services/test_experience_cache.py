"""Experience graphs shared per world: one session builds a graph, the others wait and reuse it;
another map, seed or world is another graph; a builder that dies hands the claim on."""

from __future__ import annotations

import threading
from pathlib import Path

from services.experience_cache import ExperienceCache, graph_key


def test_a_graph_is_built_once_and_found_again_on_disk(tmp_path: Path) -> None:
    key = graph_key("box0", b"problem", b"grid", "settings", 0)
    assert len({key, graph_key("box0", b"problem", b"grid2", "settings", 0),
                graph_key("box0", b"problem", b"grid", "settings", 1),
                graph_key("box1", b"problem", b"grid", "settings", 0),
                graph_key("box0", b"problem", b"grid", "other", 0)}) == 5  # fmt: skip
    cache = ExperienceCache(tmp_path)
    assert cache.fetch_or_claim("box0", key, lambda: None) is None, "first caller builds it"
    got: list[bytes | str | None] = []
    waiter = threading.Thread(
        target=lambda: got.append(cache.fetch_or_claim("box0", key, lambda: None))
    )
    waiter.start()
    waiter.join(1.2)
    assert waiter.is_alive() and not got, "a second caller waits for the builder"
    cache.put("box0", key, b"npz bytes")
    waiter.join(5.0)
    assert got == [b"npz bytes"]
    assert ExperienceCache(tmp_path).get("box0", key) == b"npz bytes", "kept on disk"
    none = graph_key("box0", b"problem", b"grid", "settings", 7)
    assert cache.fetch_or_claim("box0", none, lambda: None) is None
    cache.put("box0", none, "no trajectory could be planned")
    assert ExperienceCache(tmp_path).get("box0", none) == "no trajectory could be planned"
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".none", ".npz"]


def test_a_builder_that_gives_up_hands_the_claim_to_a_waiter(tmp_path: Path) -> None:
    cache = ExperienceCache(tmp_path)
    key = graph_key("box0", b"p", b"g", "s", 0)
    assert cache.fetch_or_claim("box0", key, lambda: None) is None
    got: list[bytes | str | None] = []
    waiter = threading.Thread(
        target=lambda: got.append(cache.fetch_or_claim("box0", key, lambda: None))
    )
    waiter.start()
    cache.release(key)
    waiter.join(5.0)
    assert got == [None], "the waiter now builds it"
