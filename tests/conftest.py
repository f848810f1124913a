"""Fixtures shared by every test folder."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.system import Processes, stopped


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


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    """Processes stopped at the end of the test, whatever happened."""
    yield from stopped(tmp_path)


@pytest.fixture(scope="module")
def module_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Processes]:
    """Processes shared by the tests of one module, stopped at its end."""
    yield from stopped(tmp_path_factory.mktemp("processes"))


@pytest.fixture(scope="session", autouse=True)
def private_state_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Planners started by the tests keep their session logs in a folder of this test run
    (XDG_STATE_HOME, which child processes inherit), never in the user's own."""
    folder = tmp_path_factory.mktemp("state")
    os.environ["XDG_STATE_HOME"] = str(folder)
    return folder
