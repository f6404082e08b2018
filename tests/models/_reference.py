"""Independent reference solutions (scipy ``solve_ivp``, Radau) for the model tests."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

RTOL = 1e-10


def _g(w: float, A: float, beta: float, gamma: float, n: float) -> float:
    b = beta + gamma if w >= 0.0 else beta - gamma
    return A - b * abs(w) ** n


def bouc_wen_z_time(t, x, A, beta, gamma, n=2.0, z0=0.0):
    """z of the seed's Eq. 3 in time, one Radau solve per sample interval (v constant)."""
    z = np.empty_like(x)
    z[0] = z0
    zs = max((A / (beta + gamma)) ** (1.0 / n), abs(z0), 1e-300)
    for i in range(1, len(x)):
        v = (x[i] - x[i - 1]) / (t[i] - t[i - 1])

        def rhs(_, y, v=v):
            zz = y[0]
            return [-gamma * abs(v) * zz * abs(zz) ** (n - 1) - beta * v * abs(zz) ** n + A * v]

        def jac(_, y, v=v):
            zz = y[0]
            d = -gamma * abs(v) * n * abs(zz) ** (n - 1) - beta * v * n * abs(zz) ** (n - 1) * np.sign(zz)
            return [[d]]

        sol = solve_ivp(rhs, (t[i - 1], t[i]), [z[i - 1]], method="Radau", rtol=RTOL,
                        atol=1e-14 * zs, jac=jac)
        z[i] = sol.y[0, -1]
    return z


def bouc_wen_z_path(x, A, beta, gamma, n=2.0, z0=0.0, stride=1, rtol=RTOL):
    """z along the displacement path at checkpoint samples; Radau in the path length.

    On a monotone run of sign s, ``d(s z)/dxi = A - |s z|^n (beta + gamma sign(s z))``
    (Eq. 3 divided by the velocity), and with the displacement linear between
    samples the path from sample i to sample j of the same run is ``|x_j - x_i|``.
    One Radau solve runs from checkpoint to checkpoint: every ``stride``-th sample
    and every reversal.  Returns (indices, z at those indices).
    """
    dx = np.diff(x)
    sgn = np.sign(dx)
    keep = {0, len(x) - 1}
    keep.update(range(0, len(x), stride))
    for i in range(1, len(dx)):
        if sgn[i] != sgn[i - 1]:
            keep.add(i)
    idx = np.array(sorted(keep))
    zs = max((A / (beta + gamma)) ** (1.0 / n), abs(z0), 1e-300)

    def rhs(_, y):
        return [_g(y[0], A, beta, gamma, n)]

    def jac(_, y):
        w = y[0]
        b = beta + gamma if w >= 0.0 else beta - gamma
        return [[-b * n * abs(w) ** (n - 1) * np.sign(w)]]

    z = np.empty(len(idx))
    z[0] = z0
    for k in range(1, len(idx)):
        d = x[idx[k]] - x[idx[k - 1]]
        if d == 0.0:
            z[k] = z[k - 1]
            continue
        s = np.sign(d)
        sol = solve_ivp(rhs, (0.0, abs(d)), [s * z[k - 1]], method="Radau", rtol=rtol,
                        atol=1e-15 * zs, jac=jac)
        z[k] = s * sol.y[0, -1]
    return idx, z


def spencer_force_time(t, x, v_out, p, y0, z0):
    """Spencer et al.'s force, one Radau solve per sample interval."""
    C = p["c0"] + p["c1"]
    A, beta, gamma, n = p["A"], p["beta"], p["gamma"], p["n"]
    zs = (A / (beta + gamma)) ** (1.0 / n)
    y, z = y0, z0
    F = np.empty_like(x)

    def force(i):
        yd = (p["alpha"] * z + p["c0"] * v_out[i] + p["k0"] * (x[i] - y)) / C
        return p["c1"] * yd + p["k1"] * (x[i] - p["x0"])

    F[0] = force(0)
    for i in range(1, len(x)):
        v = (x[i] - x[i - 1]) / (t[i] - t[i - 1])
        xa, ta = x[i - 1], t[i - 1]

        def rhs(tt, s, v=v, xa=xa, ta=ta):
            yy, zz = s
            xx = xa + v * (tt - ta)
            yd = (p["alpha"] * zz + p["c0"] * v + p["k0"] * (xx - yy)) / C
            r = v - yd
            zd = -gamma * abs(r) * zz * abs(zz) ** (n - 1) - beta * r * abs(zz) ** n + A * r
            return [yd, zd]

        sol = solve_ivp(rhs, (ta, t[i]), [y, z], method="Radau", rtol=RTOL,
                        atol=[1e-13 * max(np.abs(x).max(), 1e-12), 1e-13 * zs])
        y, z = sol.y[:, -1]
        F[i] = force(i)
    return F


def dahl_z_time(t, x, sigma, z0=0.0):
    """z of the Dahl model in time, one Radau solve per sample interval."""
    z = np.empty_like(x)
    z[0] = z0
    for i in range(1, len(x)):
        v = (x[i] - x[i - 1]) / (t[i] - t[i - 1])
        sol = solve_ivp(lambda _, y, v=v: [sigma * (v - abs(v) * y[0])], (t[i - 1], t[i]),
                        [z[i - 1]], method="Radau", rtol=RTOL, atol=1e-14)
        z[i] = sol.y[0, -1]
    return z


def shoelace(x, f):
    """Enclosed area of the closed polygon (x, f) [N*m*rad]: the EDC of one cycle."""
    return 0.5 * abs(np.dot(x, np.roll(f, -1)) - np.dot(np.roll(x, -1), f))
