"""`blind demo --json`: three service processes solve the nominal Box, report, and all stop; with
`--secure` the same through a router with TLS, passwords and access control."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.timeout(400)
@pytest.mark.parametrize("secure", [False, True], ids=["peers", "secure"])
def test_demo_solves_box_and_stops_everything(
    tmp_path: Path, running_with: Callable[[str], list[int]], secure: bool
) -> None:
    out = tmp_path / "demo"
    extra = ["--secure"] if secure else []
    done = subprocess.run(
        [sys.executable, "-m", "clients.cli", "demo", "--json", "--out", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=380,
        check=False,
    )
    lines = done.stdout.strip().splitlines()
    summary = json.loads(lines[-1])
    assert {"status", "accepted", "teaching_effort", "path_length", "session"} <= set(summary)
    assert "teaching effort:" in done.stdout and "picture:" in done.stdout, done.stdout
    assert Path(summary["picture"]).stat().st_size > 10_000
    record = json.loads(Path(summary["record"]).read_text())
    assert record["result"]["session"] == summary["session"]
    prefix = done.stdout.split("key prefix ", 1)[1].split(",", 1)[0]
    assert running_with(prefix) == [], "a service of the demo is still running"
    assert "services exited with" not in done.stdout, done.stdout
    assert summary["accepted"], f"Box nominal not solved: {summary['status']}"
    assert done.returncode == 0 and 1 <= summary["teaching_effort"] <= 20
    assert summary["secure"] is secure
    assert ("secure router on tls/" in done.stdout) is secure, done.stdout

    from sim_scenes.ground_truth import GroundTruth
    from sim_scenes.scene import make_scene

    truth = GroundTruth(make_scene("box", 0))
    trajectory = np.array(record["trajectory"])
    for a, b in itertools.pairwise(trajectory):
        assert truth.check_motion(a, b) == []
