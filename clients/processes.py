"""Child `blind` processes of a command (the demo, the evaluation over zenoh, the tests): started
with their own log file, ended with SIGTERM and then SIGKILL, and ended by the kernel too should
their parent die first (PR_SET_PDEATHSIG), so that no service is left behind."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from services.zenoh_config import die_with_parent


class ServiceDiedError(RuntimeError):
    """A child process exited while it was needed."""


def spawned_workers(parents: set[int]) -> list[int]:
    """Pids of the spawned multiprocessing workers (children running `spawn_main`) of the
    processes `parents`, read from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
            if ppid in parents and b"spawn_main" in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except (OSError, ValueError):
            continue
    return found


def free_port() -> int:
    """A TCP port of 127.0.0.1 that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def spawn(args: Sequence[str], log: IO[bytes] | int | None) -> subprocess.Popen:
    """Start `blind ARGS...` as a child that the kernel ends if this process dies first."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "clients.cli", *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
        preexec_fn=die_with_parent,
    )


def stop(children: Sequence[subprocess.Popen], timeout: float = 15.0) -> list[int | None]:
    """SIGTERM every child, wait up to timeout s, SIGKILL the rest; their exit codes."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for child in children:
        try:
            child.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait(5.0)
    return [child.returncode for child in children]


def last_line(path: Path) -> str:
    """The last non-empty line of a log file ("" if there is none)."""
    if not path.exists():
        return ""
    lines = [line for line in path.read_text(errors="replace").splitlines() if line.strip()]
    return lines[-1] if lines else ""


class ProcessGroup:
    """Named children, each logging to `<folder>/<name>.log`; a name may be reused once its
    process has stopped."""

    def __init__(self, folder: Path, common: Sequence[str] = ()) -> None:
        """Children get `common` options after their own (e.g. prefix and endpoints)."""
        self.folder = folder
        self.common = tuple(common)
        self.children: dict[str, subprocess.Popen] = {}
        folder.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, args: Sequence[str]) -> subprocess.Popen:
        """Start `blind ARGS... COMMON...` as `name`."""
        with open(self.folder / f"{name}.log", "ab") as log:
            self.children[name] = spawn([*args, *self.common], log)
        return self.children[name]

    def log(self, name: str) -> str:
        """Everything `name` has written so far."""
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def dead(self) -> dict[str, int]:
        """Exit codes of the children that have exited, by name."""
        return {n: c.returncode for n, c in self.children.items() if c.poll() is not None}

    def check(self) -> None:
        """ServiceDiedError naming the children that exited, with their last log line."""
        dead = self.dead()
        if dead:
            words = {n: last_line(self.folder / f"{n}.log") for n in dead}
            raise ServiceDiedError(f"services exited early: codes {dead}, last words {words}")

    def stop(self, names: Sequence[str]) -> list[int | None]:
        """SIGTERM (then SIGKILL) the named children and forget them; their exit codes."""
        return stop([self.children.pop(n) for n in names if n in self.children])

    def stop_all(self) -> dict[str, int | None]:
        """Stop every child; their exit codes by name."""
        names = list(self.children)
        return dict(zip(names, self.stop(names), strict=True))
