"""Workspace cells: a motion activates the cells its body passes through, and only those."""

from __future__ import annotations

import numpy as np
import pytest

from blind_engine.task.cells import CellCfg, fit_cells, resample


def point_body(qs: np.ndarray) -> np.ndarray:
    """A one-point body at the first three joints."""
    return np.asarray(qs)[:, None, :3]


def test_a_motion_activates_the_cells_it_passes_through_and_not_far_ones() -> None:
    cells = fit_cells(np.array([[0.0, 0, 0], [1.0, 1, 1]]), point_body, CellCfg(spacing=0.1))
    centres = cells.centres()
    through = np.array([[0.2, 0.5, 0.5], [0.8, 0.5, 0.5]])
    a = cells.motions(through[:1], through[1:]).toarray()[0]
    assert a.shape == (cells.n_features,)
    on_line = (np.abs(centres[:, 1] - 0.5) < 1e-9) & (np.abs(centres[:, 2] - 0.5) < 1e-9)
    on_line &= (centres[:, 0] > 0.19) & (centres[:, 0] < 0.81)
    sampled = np.isin(np.round(centres[:, 0], 6), np.round(np.linspace(0.2, 0.8, 5), 6))
    np.testing.assert_allclose(a[on_line & sampled], 1.0)
    far = np.linalg.norm(centres - [0.5, 0.5, 0.5], axis=1) > 0.45
    assert np.all(a[far] == 0)
    assert np.all((a >= 0) & (a <= 1))


def test_segments_are_resampled_within_their_own_waypoints() -> None:
    trajectory = np.arange(11, dtype=float)[:, None] * np.ones((1, 8))
    configs = resample(trajectory, ((0, 4), (4, 10)), 3)
    np.testing.assert_allclose(configs[:, :, 0], [[0, 2, 4], [4, 7, 10]])


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(ValueError, match="spacing"):
        CellCfg(spacing=0.0)
