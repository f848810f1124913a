"""`blind secure init DIR`: the files of a secure deployment (clients.credentials)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `blind secure init`."""
    parser = subparsers.add_parser("secure", help="credentials, certificates and access control")
    commands = parser.add_subparsers(dest="secure_command", required=True, metavar="SUBCOMMAND")
    init = commands.add_parser(
        "init",
        help="write (or complete) a secure deployment's folder",
        description=(
            "Writes a certificate authority, the router's and each identity's certificate, "
            "passwords, the router's configuration (TLS with client certificates, user/password, "
            "default-deny access control per identity) and each identity's client configuration. "
            "What the folder holds already is kept; run again with more identities to add them, "
            "then restart the router."
        ),
    )
    init.add_argument("folder", type=Path, help="the deployment's folder (keys are mode 600)")
    init.add_argument(
        "--identity",
        action="append",
        required=True,
        metavar="ROLE:ID",
        help="world:box0, planner:p1, critic:oracle, critic:alice, solve:alice ... (repeatable)",
    )
    init.add_argument("--endpoint", default="tls/127.0.0.1:7447", help="the router's endpoint")
    init.add_argument(
        "--host",
        action="append",
        help="the router's host names and addresses for its certificate (default 127.0.0.1, "
        "localhost)",
    )
    init.add_argument("--prefix", default="blind", help="key expression prefix")
    init.set_defaults(func=run_init)


def run_init(args: argparse.Namespace) -> int:
    """Write the deployment and say which file each process takes as --zenoh-config."""
    from clients.credentials import write_deployment
    from services.access import Identity

    try:
        identities = [Identity.parse(text) for text in args.identity]
        hosts = args.host or ["127.0.0.1", "localhost"]
        done = write_deployment(args.folder, identities, args.endpoint, hosts, args.prefix)
    except (ValueError, RuntimeError, OSError) as err:
        print(f"blind secure init: {err}", file=sys.stderr)
        return 2
    print(f"router: blind router --zenoh-config {done.router}")
    for user, path in done.clients.items():
        print(f"{user}: --zenoh-config {path}")
    return 0
