"""Command-line options and deploy/ files become the zenoh configuration the protocol expects."""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from pathlib import Path

import pytest

from clients.cli_args import add_zenoh_args, cfg_from_args
from clients.processes import free_port
from services import zenoh_config
from services.access import Identity, client_config, router_config
from services.zenoh_config import (
    ANY_LOOPBACK,
    DEFAULT_ENDPOINT,
    Keys,
    RemoteError,
    StopRequested,
    ZenohCfg,
    alive,
    build_config,
    open_session,
)

DEPLOY = Path(__file__).parents[2] / "deploy" / "zenoh"


def parse(argv: list[str], **defaults: tuple[str, ...]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_zenoh_args(parser, "planner", **defaults)
    return parser.parse_args(argv)


def test_defaults_are_loopback_peers_without_multicast() -> None:
    cfg = cfg_from_args(parse([]))
    assert cfg == ZenohCfg(mode="peer", listen=(ANY_LOOPBACK,), connect=(DEFAULT_ENDPOINT,))
    conf = build_config(cfg)
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == [ANY_LOOPBACK]
    world = cfg_from_args(parse([], listen=(DEFAULT_ENDPOINT,), connect=()))
    assert world.listen == (DEFAULT_ENDPOINT,) and world.connect == ()


def test_client_mode_does_not_listen_and_options_override_a_file() -> None:
    client = cfg_from_args(parse(["--mode", "client", "--connect", "tcp/10.0.0.1:7447"]))
    assert client.listen == () and client.connect == ("tcp/10.0.0.1:7447",)
    filed = cfg_from_args(
        parse(["--zenoh-config", str(DEPLOY / "client.json5"), "--connect", "tcp/10.0.0.2:7447"])
    )
    conf = build_config(filed)
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/10.0.0.2:7447"]
    for name in ("peer-loopback", "router", "client"):
        build_config(ZenohCfg(config_file=str(DEPLOY / f"{name}.json5"), mode=None))


def test_bad_ids_and_prefixes_are_refused() -> None:
    with pytest.raises(ValueError, match="--id must match"):
        cfg_from_args(parse(["--id", "a/b"]))
    with pytest.raises(ValueError, match="prefix must be chunks"):
        ZenohCfg(prefix="blind/*")


def test_alive_reports_missing_processes() -> None:
    cfg = ZenohCfg(listen=(), connect=(), prefix="lonely")
    with open_session(cfg) as session, pytest.raises(RemoteError, match="reaches no peer"):
        alive(session, Keys("lonely"), "planner", "*", timeout=0.1)


def test_waits_are_ended_by_their_stop_event() -> None:
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    cfg = ZenohCfg(listen=(), connect=(), prefix="lonely")
    with open_session(cfg) as session, pytest.raises(StopRequested):
        alive(session, Keys("lonely"), "planner", "*", timeout=60.0, stop=stop)


def test_a_process_that_reaches_nobody_says_what_it_waits_for(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setattr(zenoh_config, "RENDEZVOUS_GRACE", 0.2)
    nobody = f"tcp/127.0.0.1:{free_port()}"
    with caplog.at_level(logging.WARNING), open_session(ZenohCfg(listen=(), connect=(nobody,))):
        deadline = time.monotonic() + 10.0
        while "reaching no peer or router" not in caplog.text:
            assert time.monotonic() < deadline, caplog.text
            time.sleep(0.05)
    assert f"waiting for a process listening on {nobody} (the world or a router" in caplog.text


SECURE = DEPLOY.parent / "secure"
ROSTER = [
    Identity("world", "box0"),
    Identity("planner", "p1"),
    Identity("critic", "oracle"),
    Identity("critic", "alice"),
    Identity("solve", "alice"),
]


def _json5(path: Path) -> dict:
    lines = path.read_text().splitlines()
    return json.loads("".join(line for line in lines if not line.startswith("//")))


def test_the_secure_deploy_files_are_what_blind_secure_init_writes() -> None:
    """deploy/secure holds the example deployment's files, each loadable by zenoh and equal to
    what services.access makes for that roster (so the examples cannot drift from the code)."""
    folder = "/etc/blind/secure"
    router = router_config(
        "blind",
        ROSTER,
        "tls/0.0.0.0:7447",
        f"{folder}/ca.pem",
        f"{folder}/router.pem",
        f"{folder}/router.key",
        f"{folder}/credentials.txt",
    )
    assert _json5(SECURE / "router.json5") == router
    for who in ROSTER:
        path = SECURE / f"{who.user}.json5"
        client = client_config(
            who,
            "PASSWORD-FROM-credentials.txt",
            "tls/ROUTER_HOST:7447",
            f"{folder}/ca.pem",
            f"{folder}/{who.user}.pem",
            f"{folder}/{who.user}.key",
        )
        assert _json5(path) == client
    for path in SECURE.glob("*.json5"):
        build_config(ZenohCfg(config_file=str(path), mode=None))


def test_identities_are_a_role_and_an_id() -> None:
    assert Identity.parse("critic:alice").user == "critic.alice"
    for bad in ("alice", "admin:alice", "critic:a/b"):
        with pytest.raises(ValueError, match=r"role must be|is role:id|id must match"):
            Identity.parse(bad)
