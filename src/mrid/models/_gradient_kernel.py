"""Numba kernel of :func:`mrid.models.base.velocity_from_displacement`.

A compiled loop that allocates only its result (long records stay within their
memory budget); in a module of its own so that importing the models imports no numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def gradient_into(out: np.ndarray, t: np.ndarray, x: np.ndarray) -> None:
    """Second-order finite differences on a non-uniform grid (np.gradient, edge_order=2)."""
    n = x.shape[0]
    if n == 2:
        d = (x[1] - x[0]) / (t[1] - t[0])
        out[0] = d
        out[1] = d
        return
    for i in range(1, n - 1):
        h1 = t[i] - t[i - 1]
        h2 = t[i + 1] - t[i]
        out[i] = (h1 * h1 * x[i + 1] - h2 * h2 * x[i - 1] + (h2 * h2 - h1 * h1) * x[i]) / (
            h1 * h2 * (h1 + h2)
        )
    h1 = t[1] - t[0]
    h2 = t[2] - t[1]
    out[0] = (
        -(2.0 * h1 + h2) / (h1 * (h1 + h2)) * x[0]
        + (h1 + h2) / (h1 * h2) * x[1]
        - h1 / (h2 * (h1 + h2)) * x[2]
    )
    h1 = t[n - 2] - t[n - 3]
    h2 = t[n - 1] - t[n - 2]
    out[n - 1] = (
        h2 / (h1 * (h1 + h2)) * x[n - 3]
        - (h1 + h2) / (h1 * h2) * x[n - 2]
        + (2.0 * h2 + h1) / (h2 * (h1 + h2)) * x[n - 1]
    )
