"""What a client can learn of a world for showing it to a person: its scene (problem and full
geometry) and the robot's observed map, each None when the world does not give it."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from services.messages import Observation, ProblemMsg, Truth
from services.zenoh_config import Keys, RemoteError, query

if TYPE_CHECKING:
    import zenoh

    from blind_engine.map.occupancy import OccupancyGrid
    from sim_scenes.scene_spec import Scene

log = logging.getLogger(__name__)


def world_view(
    session: zenoh.Session, keys: Keys, world: str
) -> tuple[Scene | None, OccupancyGrid | None]:
    """The scene (problem and truth) and observed map of a world, for pictures; None for what
    the world does not give (it may be gone, or not let this process see its truth)."""
    from blind_engine.map.occupancy import OccupancyGrid
    from services.scene_messages import scene_from_messages

    found = {}
    for what, cls in (("problem", ProblemMsg), ("truth", Truth), ("observation", Observation)):
        try:
            found[what] = query(session, keys.world(world, what), cls)
        except RemoteError as err:
            log.warning("picture without the %s of %s: %s", what, world, err)
    scene = None
    if "problem" in found and "truth" in found:
        scene = scene_from_messages(found["problem"], found["truth"])
    seen = found.get("observation")
    grid = (
        None if seen is None else OccupancyGrid(seen.grid_origin, seen.resolution, seen.grid_states)
    )
    return scene, grid
