"""`blind scene show`: writes the picture of a task's scene and says where."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from clients.cli import main


def test_scene_show_writes_a_png_and_prints_its_path(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "pictures" / "box.png"
    assert main(["scene", "show", "box", "--variation", "2", "--out", str(out)]) == 0
    assert str(out.resolve()) in capsys.readouterr().out
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 400 and image.shape[1] > 800
    assert np.std(image[..., :3]) > 0.05  # drawn, not blank


def test_scene_show_rejects_an_unknown_task(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["scene", "show", "oven", "--out", str(tmp_path / "x.png")]) == 2
    assert "unknown task 'oven'" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
