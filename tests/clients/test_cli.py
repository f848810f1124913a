"""The `blind` console script: one entry point, every subcommand registered."""

import subprocess
import sys

import pytest

from clients.cli import build_parser


def test_every_subcommand_is_registered():
    parser = build_parser()
    (subparsers,) = [a for a in parser._actions if a.dest == "command"]
    expected = {"scene", "bench", "eval", "world", "planner", "router", "critic", "solve", "demo"}
    expected.add("secure")
    assert set(subparsers.choices) == expected


def test_unknown_subcommand_is_a_usage_error():
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["fly"])
    assert exit_info.value.code == 2


def test_console_script_runs_as_a_process():
    done = subprocess.run(
        [sys.executable, "-m", "clients.cli", "--help"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and "BLIND" in done.stdout
