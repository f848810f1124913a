"""`blind router` routes queries, puts and liveliness between two clients, and stops on SIGTERM."""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import pytest

from clients.demo import free_port
from services.zenoh_config import ZenohCfg, open_session

if TYPE_CHECKING:
    from conftest import Processes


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
    assert processes.stop("router") == 0
