"""A secure deployment's zenoh configurations: who each process is, and what the router lets it do.

Every process of a secure deployment is an `Identity` (a role and the id it serves under) and
logs in to the router with a user name and password (zenoh's usrpwd) over TLS with a client
certificate whose common name is the same user name (mTLS); the router's access control
(`default_permission: deny`) then allows each user exactly the flows of its role, pinned to its
own ids wherever the key holds one:

- world W: serves `{p}/world/W/*`, puts `{p}/world/W/observation`; gets nothing.
- planner P: serves `{p}/planner/P/solve` and the status and cancel of its own sessions (ids
  `P-...`), puts their candidates and results, receives critiques; gets a world's problem and
  observation.
- critic C: receives candidates and results, puts on `{p}/session/*/critique/C` only; gets a
  world's problem, observation and truth, and status.
- solve S: receives candidates, critiques and results; gets solve, status, cancel, a world's
  problem, observation and execute (only a solve client may cancel a session).

Every role may watch liveliness tokens and declare its own. Truth goes to critics, who judge
with the full world as a person would see it, and never to planners. In zenoh 1.x a default-deny
ACL needs both directions of each flow: a put is allowed as `put` ingress at the sender's link
and `put` egress at each receiver's, a get as `query` ingress / egress and `reply` ingress /
egress. This module only builds the configurations (plain dicts); `clients.secure_cmd` writes
them, with the credentials and certificates, to a folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from services.wire import ID_PATTERN, quote

#: the roles of a deployment
ROLES: tuple[str, ...] = ("world", "planner", "critic", "solve")
#: how long a client keeps trying to reach the router before it fails, ms
CONNECT_MS: int = 60_000
#: the router drops messages larger than this (the largest real one, an observation, is 0.7 MB)
MAX_MESSAGE_BYTES: int = 16 * 1024 * 1024


@dataclass(frozen=True)
class Identity:
    """One process of a secure deployment."""

    #: one of ROLES
    role: str
    #: the id it serves under (world, planner or critic id; any name for a solve client)
    ident: str

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {quote(self.role)}")
        if not ID_PATTERN.fullmatch(self.ident):
            raise ValueError(f"id must match {ID_PATTERN.pattern}, got {quote(self.ident)}")

    @property
    def user(self) -> str:
        """Its user name and certificate common name, e.g. `critic.alice`."""
        return f"{self.role}.{self.ident}"

    @classmethod
    def parse(cls, text: str) -> Identity:
        """An identity from `role:id` (e.g. `critic:alice`)."""
        role, sep, ident = text.partition(":")
        if not sep:
            raise ValueError(f"an identity is role:id, e.g. critic:alice; got {quote(text)}")
        return cls(role, ident)


def _rule(rid: str, messages: list[str], flows: list[str], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "messages": messages,
        "flows": flows,
        "permission": "allow",
        "key_exprs": keys,
    }


def _get(keys: list[str]) -> list[tuple[list[str], list[str], list[str]]]:
    """The flows of getting keys: the query leaves the asker, the reply comes back to it."""
    return [(["query"], ["ingress"], keys), (["reply"], ["egress"], keys)]


def _serve(keys: list[str]) -> list[tuple[list[str], list[str], list[str]]]:
    """The flows of serving queryables on keys."""
    return [(["declare_queryable", "reply"], ["ingress"], keys), (["query"], ["egress"], keys)]


def _receive(keys: list[str]) -> list[tuple[list[str], list[str], list[str]]]:
    """The flows of subscribing to puts on keys."""
    return [(["declare_subscriber"], ["ingress"], keys), (["put"], ["egress"], keys)]


def _flows(p: str, who: Identity) -> list[tuple[list[str], list[str], list[str]]]:
    """(messages, flows, key expressions) an identity's role may use."""
    i, world, session = who.ident, f"{p}/world/*", f"{p}/session/*"
    flows = [
        (["liveliness_query", "declare_liveliness_subscriber"], ["ingress"], [f"{p}/alive/**"]),
        (["liveliness_token"], ["egress"], [f"{p}/alive/**"]),
        (["liveliness_token"], ["ingress"], [f"{p}/alive/{who.role}/{i}"]),
    ]
    if who.role == "world":
        own = [f"{p}/world/{i}/{what}" for what in ("observation", "problem", "truth", "execute")]
        flows += [*_serve(own), (["put"], ["ingress"], [f"{p}/world/{i}/observation"])]
    elif who.role == "planner":
        mine = f"{p}/session/{i}-$*"
        flows += _serve([f"{p}/planner/{i}/solve", f"{mine}/status", f"{mine}/cancel"])
        flows += [(["put"], ["ingress"], [f"{mine}/candidate", f"{mine}/result"])]
        flows += _receive([f"{session}/critique/*"])
        flows += _get([f"{world}/problem", f"{world}/observation"])
    elif who.role == "critic":
        flows += _receive([f"{session}/candidate", f"{session}/result"])
        flows += [(["put"], ["ingress"], [f"{session}/critique/{i}"])]
        flows += _get([f"{world}/{w}" for w in ("problem", "observation", "truth")])
        flows += _get([f"{session}/status"])
    else:
        flows += _get([f"{p}/planner/*/solve", f"{session}/status", f"{session}/cancel"])
        flows += _get([f"{world}/{w}" for w in ("problem", "observation", "execute")])
        flows += _receive([f"{session}/candidate", f"{session}/result", f"{session}/critique/*"])
    return flows


def access_control(prefix: str, identities: Sequence[Identity]) -> dict[str, Any]:
    """The router's `access_control` section: deny by default, one policy per identity."""
    rules, subjects, policies = [], [], []
    for who in identities:
        ids = []
        for n, (messages, flows, keys) in enumerate(_flows(prefix, who)):
            ids.append(f"{who.user}/{n}")
            rules.append(_rule(ids[-1], messages, flows, keys))
        subject = f"subject/{who.user}"
        subjects.append({"id": subject, "usernames": [who.user], "cert_common_names": [who.user]})
        policies.append({"id": f"policy/{who.user}", "subjects": [subject], "rules": ids})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _no_scouting() -> dict[str, Any]:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def router_config(
    prefix: str,
    identities: Sequence[Identity],
    endpoint: str,
    ca: str,
    certificate: str,
    key: str,
    credentials: str,
) -> dict[str, Any]:
    """The secure router: TLS with client certificates on `endpoint` only, user/password from
    the `credentials` file, the access control of the identities, a bound on message size."""
    return {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": _no_scouting(),
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": ca,
                    "listen_certificate": certificate,
                    "listen_private_key": key,
                    "enable_mtls": True,
                },
                "rx": {"max_message_size": MAX_MESSAGE_BYTES},
            },
            "auth": {"usrpwd": {"dictionary_file": credentials}},
        },
        "access_control": access_control(prefix, identities),
    }


def client_config(
    who: Identity, password: str, endpoint: str, ca: str, certificate: str, key: str
) -> dict[str, Any]:
    """A process's configuration: client mode to the router's TLS endpoint, its certificate
    (mTLS; the client must enable it too, or it sends none) and its user and password."""
    return {
        "mode": "client",
        # keep trying the router for a while (it may start after its clients), then fail
        "connect": {"endpoints": [endpoint], "timeout_ms": CONNECT_MS},
        "scouting": _no_scouting(),
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": ca,
                    "enable_mtls": True,
                    "connect_certificate": certificate,
                    "connect_private_key": key,
                },
                "rx": {"max_message_size": MAX_MESSAGE_BYTES},
            },
            "auth": {"usrpwd": {"user": who.user, "password": password}},
        },
    }
