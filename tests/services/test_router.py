"""`blind router` routes queries, puts and liveliness between two clients, and stops on SIGTERM."""

from __future__ import annotations

import json
import threading
import time
from typing import TYPE_CHECKING

import pytest

from clients.processes import free_port
from services.zenoh_config import ZenohCfg, open_session

if TYPE_CHECKING:
    from tests.system import Processes


@pytest.mark.timeout(60)
def test_router_joins_two_clients(processes: Processes) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    processes.start("router", ["router", "--id", "r1", "--listen", endpoint])
    processes.wait_for("router", "ready", 20.0)
    client = ZenohCfg(mode="client", listen=(), connect=(endpoint,), prefix="t")
    with open_session(client) as a, open_session(client) as b:
        got = threading.Event()
        queryable = a.declare_queryable("t/echo", lambda q: q.reply(q.key_expr, b"pong"))
        subscriber = a.declare_subscriber("t/topic", lambda s: got.set())
        time.sleep(0.5)
        replies = [r.ok.payload.to_bytes() for r in b.get("t/echo", timeout=5.0) if r.ok]
        b.put("t/topic", b"x")
        tokens = {str(r.ok.key_expr) for r in b.liveliness().get("blind/alive/**") if r.ok}
        assert replies == [b"pong"]
        assert got.wait(5.0)
        assert tokens == {"blind/alive/router/r1"}
        queryable.undeclare()
        subscriber.undeclare()
    assert processes.stop_one("router") == 0


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_every_role_in_client_mode_through_the_router(processes: Processes) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    processes.start("router", ["router", "--listen", endpoint])
    processes.wait_for("router", "ready", 20.0)
    client = ["--prefix", "via-router", "--mode", "client", "--connect", endpoint]
    processes.start("world", ["world", "--id", "box0", *client])
    processes.start("planner", ["planner", "--id", "p1", *client])
    processes.start("oracle", ["critic", "oracle", "--world", "box0", *client])
    solve = ["solve", "--world", "box0", "--critic", "oracle", "--method", "trajopt", "--json"]
    assert processes.start("solve", [*solve, *client]).wait(180.0) in (0, 1)
    summary = json.loads(processes.log("solve").strip().splitlines()[-1])
    assert summary["teaching_effort"] == 1 and summary["status"] != "", summary
    assert "critic oracle:" in processes.log("solve")
    names = ("oracle", "planner", "world", "router")
    assert [processes.stop_one(name) for name in names] == [0] * 4
