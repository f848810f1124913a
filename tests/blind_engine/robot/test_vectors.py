"""The 3-vector helpers give numpy's own results bit for bit."""

from __future__ import annotations

import numpy as np

from blind_engine.robot.vectors import cross, norms


def test_norms_are_numpys_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(size=(300, 40, 3)) * rng.uniform(0.0, 10.0, (300, 40, 1))
    np.testing.assert_array_equal(norms(v), np.linalg.norm(v, axis=-1))
    strided = v[::3, 5:, :]  # a view, as the planner's gathers and differences may hand over
    np.testing.assert_array_equal(norms(strided), np.linalg.norm(strided, axis=-1))
    np.testing.assert_array_equal(
        norms(np.diff(v, axis=0)), np.linalg.norm(np.diff(v, axis=0), axis=2)
    )


def test_cross_is_numpys_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(200, 3, 7)), rng.normal(size=(200, 3, 1))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b, axis=1))
