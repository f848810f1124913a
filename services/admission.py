"""What a planner checks before it takes a session: the request names a known method and
feature set (the defaults filled in), and the world gives its problem and map in time."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from typing import TYPE_CHECKING

from services.messages import Observation, ProblemMsg, SessionEnd, SolveRequest
from services.wire import quote
from services.zenoh_config import Keys, RemoteError, query

if TYPE_CHECKING:
    import zenoh


def fill_defaults(request: SolveRequest) -> SolveRequest:
    """The request with the method's defaults, named in the session's candidates and result;
    ValueError for an unknown method or feature set."""
    from blind_engine.loop.config import BlindCfg
    from blind_engine.methods.registry import METHOD_NAMES
    from blind_engine.task.features import DEFAULT_FEATURES, FEATURE_SETS

    request = replace(
        request,
        budget=request.budget or BlindCfg().budget,
        features=request.features or DEFAULT_FEATURES,
    )
    if request.method not in METHOD_NAMES:
        raise ValueError(f"method must be one of {METHOD_NAMES}, got {quote(request.method)}")
    if request.features not in FEATURE_SETS:
        raise ValueError(
            f"features must be one of {list(FEATURE_SETS)}, got {quote(request.features)}"
        )
    return request


def fetch_world(
    session: zenoh.Session, keys: Keys, world: str, timeout: float, stop: threading.Event
) -> tuple[ProblemMsg, Observation]:
    """The world's problem and observation, retrying until timeout s have passed in all;
    RemoteError (`world unavailable: ...`) when it does not give them."""
    deadline = time.monotonic() + timeout

    def fetch(what: str, cls: type) -> object:
        while True:
            left = deadline - time.monotonic()
            try:
                return query(session, keys.world(world, what), cls, timeout=max(left, 0.5))
            except RemoteError as err:
                if stop.is_set() or time.monotonic() > deadline:
                    raise RemoteError(
                        f"{SessionEnd.WORLD_UNAVAILABLE}: world {world!r} gave no {what} within "
                        f"{timeout:g} s ({err})"
                    ) from err
                stop.wait(0.2)

    problem = fetch("problem", ProblemMsg)
    observation = fetch("observation", Observation)
    return problem, observation  # type: ignore[return-value]
