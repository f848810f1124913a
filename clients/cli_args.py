"""Command-line options shared by the `blind` commands: zenoh endpoints, and filling a config
dataclass from the options a person actually gave (so each default is written once, in the
dataclass)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from services.wire import ID_PATTERN
from services.zenoh_config import ANY_LOOPBACK, DEFAULT_ENDPOINT, ZenohCfg


def parse_names(text: str, allowed: Sequence[str], what: str) -> tuple[str, ...]:
    """Comma-separated names, each one of `allowed`, or `all` for every one of them."""
    if text.strip() == "all":
        return tuple(allowed)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in allowed]
    if not names or unknown:
        raise ValueError(
            f"unknown {what} {unknown or text!r}; choose from {', '.join(allowed)} or 'all'"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"{what} {text!r} names one more than once")
    return names


def given(args: argparse.Namespace, **fields: str) -> dict[str, object]:
    """Config fields (field name -> option dest) of the options that were given (not None)."""
    return {f: getattr(args, o) for f, o in fields.items() if getattr(args, o) is not None}


def add_zenoh_args(
    parser: argparse.ArgumentParser,
    role: str,
    listen: tuple[str, ...] = (ANY_LOOPBACK,),
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,),
) -> None:
    """Add --id, --prefix, --zenoh-config, --mode, --listen, --connect with a role's defaults."""
    parser.add_argument("--id", default=role, help=f"this process's id (default {role})")
    parser.add_argument("--prefix", default="blind", help="key expression prefix")
    parser.add_argument("--zenoh-config", metavar="FILE", help="zenoh JSON5 configuration")
    parser.add_argument("--mode", choices=("peer", "client", "router"), help="zenoh mode")
    parser.add_argument(
        "--listen", action="append", metavar="ENDPOINT", help=f"default {','.join(listen)}"
    )
    parser.add_argument(
        "--connect", action="append", metavar="ENDPOINT", help=f"default {','.join(connect)}"
    )
    parser.set_defaults(default_listen=listen, default_connect=connect)


def cfg_from_args(args: argparse.Namespace) -> ZenohCfg:
    """ZenohCfg from parsed options; with a config file, only the options given override it."""
    if not ID_PATTERN.fullmatch(args.id):
        raise ValueError(f"--id must match {ID_PATTERN.pattern}, got {args.id!r}")
    if args.zenoh_config:
        return ZenohCfg(
            config_file=args.zenoh_config,
            mode=args.mode,
            listen=tuple(args.listen or ()),
            connect=tuple(args.connect or ()),
            prefix=args.prefix,
        )
    mode = args.mode or "peer"
    default_listen = () if mode == "client" else args.default_listen
    return ZenohCfg(
        mode=mode,
        listen=tuple(args.listen or default_listen),
        connect=tuple(args.connect or args.default_connect),
        prefix=args.prefix,
    )
