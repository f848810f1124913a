"""Real `blind` processes for the service tests: started on free loopback ports, always stopped."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from clients.demo import spawn, stop


class Processes:
    """Children of one test (or test module), each logging to its own file in a folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.children: dict[str, subprocess.Popen] = {}

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        """Start `blind ARGS` as `name` (a name may be reused once its process has stopped)."""
        with open(self.folder / f"{name}.log", "ab") as log:
            self.children[name] = spawn(args, log)
        return self.children[name]

    def log(self, name: str) -> str:
        """Everything `name` has written so far."""
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def wait_for(self, name: str, text: str, timeout: float) -> None:
        """Wait until `text` shows in the log of `name`; fail with the log otherwise."""
        deadline = time.monotonic() + timeout
        while text not in self.log(name):
            if self.children[name].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"{name} never wrote {text!r}; its log:\n{self.log(name)[-3000:]}")
            time.sleep(0.1)

    def stop(self, name: str) -> int | None:
        """SIGTERM one child and wait for it; its exit code."""
        return stop([self.children[name]])[0]

    def stop_all(self) -> list[int | None]:
        """SIGTERM every child and wait for them all; their exit codes."""
        return stop(list(self.children.values()))


def _stopped(folder: Path) -> Iterator[Processes]:
    procs = Processes(folder)
    try:
        yield procs
    finally:
        procs.stop_all()
        assert all(c.poll() is not None for c in procs.children.values())


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    """Processes stopped at the end of the test, whatever happened."""
    yield from _stopped(tmp_path)


@pytest.fixture(scope="module")
def module_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Processes]:
    """Processes shared by the tests of one module, stopped at its end."""
    yield from _stopped(tmp_path_factory.mktemp("processes"))
