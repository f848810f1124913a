"""Real `blind` processes for the service tests: started on free loopback ports, always stopped."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from clients.processes import ProcessGroup


class Processes(ProcessGroup):
    """Children of one test (or test module), each logging to its own file in a folder."""

    def wait_for(self, name: str, text: str, timeout: float) -> None:
        """Wait until `text` shows in the log of `name`; fail with the log otherwise."""
        deadline = time.monotonic() + timeout
        while text not in self.log(name):
            if self.children[name].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"{name} never wrote {text!r}; its log:\n{self.log(name)[-3000:]}")
            time.sleep(0.1)

    def stop_one(self, name: str) -> int | None:
        """SIGTERM one child and wait for it; its exit code."""
        return self.stop([name])[0]


def _stopped(folder: Path) -> Iterator[Processes]:
    procs = Processes(folder)
    try:
        yield procs
    finally:
        children = list(procs.children.values())
        procs.stop_all()
        assert all(c.poll() is not None for c in children)


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    """Processes stopped at the end of the test, whatever happened."""
    yield from _stopped(tmp_path)


@pytest.fixture(scope="module")
def module_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Processes]:
    """Processes shared by the tests of one module, stopped at its end."""
    yield from _stopped(tmp_path_factory.mktemp("processes"))
