"""Arithmetic on many 3-vectors at once, with the results of numpy's general routines bit for bit
and without their overhead (the planner calls them thousands of times a solve)."""

from __future__ import annotations

import numpy as np


def norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms (...,) of vectors (..., 3), summed in order as np.linalg.norm(v, axis=-1)
    sums them (which costs ~4x as much: a temporary and a general reduction)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = x * x
    out += y * y
    out += z * z
    return np.sqrt(out, out=out)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products along axis 1 of arrays (M, 3, ...) that broadcast, as np.cross computes
    them (np.cross costs ~20-60 us a call in overhead)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )
