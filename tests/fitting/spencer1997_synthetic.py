"""A Spencer et al. (1997) damper driven as Spencer identified it: random displacement and a
random switching command voltage through the first-order filter, solved by a reference
integrator (scipy's Radau at tight tolerance, the filter continuous), not by mrid's kernels.

Used by the varying-command tests and benchmarks (issue 20).  SI throughout: m, m/s, N, V.
"""

from __future__ import annotations

import numpy as np

from mrid.models import SPENCER_1997_SI

FS = 3000.0  # sampling rate [Hz]
V_MAX = 2.25  # top of the command voltage [V]


def random_displacement(n: int, rng: np.random.Generator, fs: float = FS, band: float = 20.0,
                        rms: float = 0.004) -> np.ndarray:
    """Band-limited (0 to ``band`` Hz) Gaussian displacement with RMS ``rms`` [m]; peaks near +-1 cm."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(4, band, fs=fs, output="sos")
    x = sosfiltfilt(sos, rng.standard_normal(n + 2000))[1000:-1000]
    return x * (rms / np.std(x))


def switching_command(n: int, rng: np.random.Generator, fs: float = FS, hold=(0.005, 0.05)) -> np.ndarray:
    """A command voltage that jumps to a uniform random level in [0, V_MAX] every 5-50 ms [V]."""
    out = np.empty(n)
    i = 0
    while i < n:
        k = int(rng.uniform(*hold) * fs)
        out[i:i + max(k, 1)] = rng.uniform(0.0, V_MAX)
        i += max(k, 1)
    return out


def spencer_reference(t: np.ndarray, x: np.ndarray, command: np.ndarray, p: dict | None = None,
                      rtol: float = 1e-10) -> np.ndarray:
    """Force [N] of Spencer's model under displacement ``x`` [m] (linear between samples) and the
    command [V] of sample i held over the step ending at sample i, through ``du/dt = -eta (u - v)``.

    The filter starts at rest at the first command; y starts relaxed at x[0], z at 0.
    """
    from scipy.integrate import solve_ivp

    p = dict(SPENCER_1997_SI if p is None else p)
    n = t.size
    out = np.empty(n)
    state = np.array([x[0], 0.0, command[0]])  # y, z, u

    def rhs(_s, s, xa, va, cmd):
        y, z, u = s
        xx = xa + va * (_s)
        alpha = p["alpha_a"] + p["alpha_b"] * u
        c0 = p["c0a"] + p["c0b"] * u
        c1 = p["c1a"] + p["c1b"] * u
        ydot = (alpha * z + c0 * va + p["k0"] * (xx - y)) / (c0 + c1)
        r = va - ydot
        zdot = -p["gamma"] * abs(r) * z * abs(z) - p["beta"] * r * z * z + p["A"] * r
        return [ydot, zdot, -p["eta"] * (u - cmd)]

    v_out = np.gradient(x, t, edge_order=2)

    def force(s, i):
        y, z, u = s
        alpha = p["alpha_a"] + p["alpha_b"] * u
        c0 = p["c0a"] + p["c0b"] * u
        c1 = p["c1a"] + p["c1b"] * u
        ydot = (alpha * z + c0 * v_out[i] + p["k0"] * (x[i] - y)) / (c0 + c1)
        return c1 * ydot + p["k1"] * (x[i] - p["x0"])

    out[0] = force(state, 0)
    for i in range(1, n):
        T = t[i] - t[i - 1]
        va = (x[i] - x[i - 1]) / T
        sol = solve_ivp(rhs, (0.0, T), state, method="Radau", rtol=rtol, atol=[1e-12, 1e-12, 1e-12],
                        args=(x[i - 1], va, command[i]))
        state = sol.y[:, -1]
        out[i] = force(state, i)
    return out
