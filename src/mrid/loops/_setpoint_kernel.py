"""Numba kernel of the setpoint grouping: one pass over a measured current trace."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def setpoint_starts(current: np.ndarray, tolerance: float, persist: int) -> np.ndarray:
    """First sample index of every run of samples within ``tolerance`` of the run's mean.

    A sample farther than ``tolerance`` [A] from the running mean of the current run
    starts a new run only when the next ``persist`` samples are also that far (a lone
    noise spike stays in its run).  Returns the start indices, the first being 0.
    """
    n = current.shape[0]
    starts = np.empty(n, dtype=np.int64)
    starts[0] = 0
    m = 1
    total = current[0]
    count = 1.0
    k = 1
    while k < n:
        ref = total / count
        if abs(current[k] - ref) > tolerance:
            away = True
            stop = min(n, k + 1 + persist)
            for j in range(k + 1, stop):
                if abs(current[j] - ref) <= tolerance:
                    away = False
                    break
            if away:
                starts[m] = k
                m += 1
                total = current[k]
                count = 1.0
                k += 1
                continue
        total += current[k]
        count += 1.0
        k += 1
    return starts[:m]
