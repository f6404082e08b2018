"""Velocity from a sampled displacement, robust to noise and encoder quantisation."""

from __future__ import annotations

import numpy as np


def is_quantised(displacement: np.ndarray, max_levels_fraction: float = 0.05) -> bool:
    """True when the displacement moves in whole steps of one quantum (an encoder).

    The non-zero increments are all integer multiples of the smallest one, and
    they take few distinct values (at most ``max_levels_fraction`` of the samples).
    """
    dx = np.abs(np.diff(np.asarray(displacement, dtype=float)))
    dx = dx[dx > 0]
    if dx.size < 10:
        return False
    q = float(dx.min())
    steps = dx / q
    if np.max(np.abs(steps - np.round(steps))) > 1e-6 * max(1.0, float(steps.max())):
        return False
    return np.unique(np.round(steps)).size <= max_levels_fraction * dx.size


def savgol_displacement(time: np.ndarray, displacement: np.ndarray, frequency: float | None = None,
                        window: int | None = None, polyorder: int = 3) -> np.ndarray:
    """Displacement [rad or m] smoothed by the Savitzky-Golay filter of :func:`savgol_velocity`.

    Used for quantised encoder signals: the Bouc-Wen state responds to sub-count
    motion (the seed's yield displacement is about two counts of a 12-bit encoder),
    so the staircase is replaced by the local polynomial fit before z is computed.
    """
    from scipy.signal import savgol_filter

    x = np.asarray(displacement, dtype=float)
    window = _window(time, frequency, window, polyorder)
    if x.size < window:
        return x
    return savgol_filter(x, window, polyorder, deriv=0, mode="interp")


def velocity_bandwidth(time: np.ndarray, displacement: np.ndarray, share: float = 0.99) -> float | None:
    """Frequency below which ``share`` of the velocity's power lies [Hz] (a random excitation's
    highest frequency of note); None for a record too short or without motion.

    A random test has no one frequency: its filter windows are set by this bandwidth, so a
    0-20 Hz displacement is differentiated over a 20 Hz period, not over the period of its
    largest (often slow) component.
    """
    t = np.asarray(time, dtype=float)
    x = np.asarray(displacement, dtype=float)
    if x.size < 16:
        return None
    dt = float(np.mean(np.diff(t)))
    v = np.diff(x) / np.diff(t)  # the velocity's own spectrum: no leakage from a stroke that does not close
    f = np.fft.rfftfreq(v.size, dt)
    power = np.abs(np.fft.rfft((v - v.mean()) * np.hanning(v.size))) ** 2
    total = float(power.sum())
    if not total > 0:
        return None
    k = int(np.searchsorted(np.cumsum(power) / total, share))
    return float(f[min(k, f.size - 1)]) or None


def _window(time: np.ndarray, frequency: float | None, window: int | None, polyorder: int) -> int:
    if window is None:
        mean_dt = float(np.mean(np.diff(time)))
        per_cycle = 1.0 / (frequency * mean_dt) if frequency else 200.0
        window = int(round(per_cycle / 25.0))
    return max(window | 1, polyorder + 2 | 1)


def savgol_velocity(time: np.ndarray, displacement: np.ndarray, frequency: float | None = None,
                    window: int | None = None, polyorder: int = 3) -> np.ndarray:
    """Velocity [rad/s or m/s] by a Savitzky-Golay differentiator.

    Parameters
    ----------
    time : ndarray
        Sample times [s], strictly increasing; close to uniform.
    displacement : ndarray
        Displacement [rad or m].
    frequency : float, optional
        Excitation frequency [Hz]; sets the default window to about 1/25 of a period,
        wide enough to average out quantisation steps, narrow enough not to flatten
        the loop.
    window : int, optional
        Window length (made odd, at least ``polyorder + 2``) [samples].
    polyorder : int
        Order of the local polynomial.

    Returns
    -------
    ndarray
        Velocity at every sample; with fewer samples than a window, second-order
        finite differences.

    Notes
    -----
    Savitzky & Golay, Anal. Chem. 36 (1964) 1627, doi:10.1021/ac60214a047.  On a
    non-uniform grid (spread of dt above 1 %) finite differences on the actual grid
    (``numpy.gradient``) are used instead.
    """
    from scipy.signal import savgol_filter

    t = np.asarray(time, dtype=float)
    x = np.asarray(displacement, dtype=float)
    dt = np.diff(t)
    mean_dt = float(dt.mean())
    window = _window(t, frequency, window, polyorder)
    uniform = float(dt.std()) <= 0.01 * mean_dt
    if x.size < window or not uniform:  # second-order ends need 3 samples: a 2-sample record gets first-order
        return np.gradient(x, t, edge_order=2 if x.size > 2 else 1)
    return savgol_filter(x, window, polyorder, deriv=1, delta=mean_dt, mode="interp")
