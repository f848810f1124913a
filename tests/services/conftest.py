"""Real `blind` processes for the service tests: started on free loopback ports, always stopped."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from clients.demo import spawn, stop


class Processes:
    """Children of one test, each logging to its own file under tmp_path."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.children: dict[str, subprocess.Popen] = {}

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        """Start `blind ARGS` as `name` (a name may be reused once its process has stopped)."""
        log = open(self.folder / f"{name}.log", "ab")  # noqa: SIM115 (the child holds it)
        self.children[name] = spawn(args, log)
        log.close()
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


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    """Processes stopped at the end of the test, whatever happened; none may be left running."""
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        codes = stop(list(procs.children.values()))
        assert all(c.poll() is not None for c in procs.children.values()), codes
