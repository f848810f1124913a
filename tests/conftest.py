"""Fixtures shared by every test folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


def _running_with(text: str) -> list[int]:
    """Pids of the processes whose command line contains text (read from /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in cmdline:
                pids.append(int(entry.name))
    return pids


@pytest.fixture(scope="session")
def running_with() -> Callable[[str], list[int]]:
    """The function giving the pids of processes whose command line holds a text."""
    return _running_with
