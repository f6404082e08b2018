"""Numba kernel of Spencer et al.'s (1997) modified Bouc-Wen model: a stiff 2-state ODE.

States y (internal displacement of the dashpot c1) and z (hysteretic variable):

    ydot = (alpha*z + c0*v + k0*(x - y)) / (c0 + c1)
    r    = v - ydot
    zdot = -gamma*|r|*z*|z|**(n-1) - beta*r*|z|**n + A*r

driven by a displacement that is linear between samples (v constant on each
interval).  The fast time scales (about 1e-4 s with Spencer's parameters) make the
system stiff at usual sampling rates, so each interval is integrated by an
adaptive 4th-order Rosenbrock method (Kaps-Rentrop form with Shampine's
coefficients, gamma = 1/2, A-stable, embedded 3rd-order error estimate) on the
autonomous system (x, y, z) with x' = v and an analytic Jacobian.  The step size is
carried over from one interval to the next.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GAM = 0.5
_A21 = 2.0
_A31, _A32 = 48.0 / 25.0, 6.0 / 25.0
_C21 = -8.0
_C31, _C32 = 372.0 / 25.0, 12.0 / 5.0
_C41, _C42, _C43 = -112.0 / 125.0, -54.0 / 125.0, -2.0 / 5.0
_B1, _B2, _B3, _B4 = 19.0 / 9.0, 0.5, 25.0 / 108.0, 125.0 / 108.0
_E1, _E2, _E3, _E4 = 17.0 / 54.0, 7.0 / 36.0, 0.0, 125.0 / 108.0


@njit(cache=True, inline="always")
def _pow(z: float, n: float) -> float:
    a = abs(z)
    return a * a if n == 2.0 else a**n


@njit(cache=True, inline="always")
def _rhs(x: float, y: float, z: float, v: float, alpha: float, c0: float, C: float,
         k0: float, A: float, beta: float, gamma: float, n: float) -> tuple[float, float]:
    ydot = (alpha * z + c0 * v + k0 * (x - y)) / C
    r = v - ydot
    zn = _pow(z, n)
    zn1 = zn / abs(z) if z != 0.0 else (1.0 if n == 1.0 else 0.0)
    zdot = r * (A - beta * zn) - gamma * abs(r) * z * zn1
    return ydot, zdot


@njit(cache=True)
def spencer_path_into(
    out: np.ndarray, t: np.ndarray, x: np.ndarray, v_out: np.ndarray,
    alpha: float, c0: float, c1: float, k0: float, k1: float, x0: float,
    A: float, beta: float, gamma: float, n: float, y0: float, z0: float,
    tol: float, state_out: np.ndarray,
) -> int:
    """Force c1*ydot + k1*(x - x0) at every sample into ``out``; return the step count.

    ``v_out`` is the velocity used in the output's ydot at each sample (the
    state integration uses the piecewise-constant ``dx/dt`` of each interval).
    ``state_out`` (length 2) receives the final (y, z).  ``tol`` is the relative
    tolerance; absolute tolerances are ``tol`` times the displacement scale (y) and
    the saturation value (A/(beta+gamma))**(1/n) (z).
    """
    m = x.shape[0]
    C = c0 + c1
    xs = 0.0
    for i in range(m):
        xs = max(xs, abs(x[i]))
    atol_y = tol * max(xs, 1e-12)
    atol_z = tol * (A / (beta + gamma)) ** (1.0 / n) if beta + gamma > 0.0 else tol
    y = y0
    z = z0
    steps = 0
    h = 0.0
    ig = 1.0 / C
    for i in range(m):
        if i > 0:
            T = t[i] - t[i - 1]
            v = (x[i] - x[i - 1]) / T
            xa = x[i - 1]
            tau = 0.0
            if h <= 0.0 or h > T:
                h = T
            while tau < T:
                if tau + h >= T * (1.0 - 1e-12):
                    h = T - tau
                xx = xa + v * tau
                # Jacobian of (ydot, zdot) with respect to (x, y, z)
                ydot, zdot = _rhs(xx, y, z, v, alpha, c0, C, k0, A, beta, gamma, n)
                r = v - ydot
                zn = _pow(z, n)
                zn1 = zn / abs(z) if z != 0.0 else (1.0 if n == 1.0 else 0.0)
                sr = 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)
                sz = 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
                dG_dr = A - beta * zn - gamma * sr * z * zn1
                dG_dz = -(r * beta * sz + gamma * abs(r)) * n * zn1
                jyx = k0 * ig
                jyy = -k0 * ig
                jyz = alpha * ig
                jzx = -dG_dr * jyx
                jzy = -dG_dr * jyy
                jzz = dG_dz - dG_dr * jyz
                # W = I/(gam h) - J on (y, z); the x row of J is zero
                d = 1.0 / (_GAM * h)
                w11 = d - jyy
                w12 = -jyz
                w21 = -jzy
                w22 = d - jzz
                det = w11 * w22 - w12 * w21
                # stage 1
                gx1 = v / d
                b1 = ydot + jyx * gx1
                b2 = zdot + jzx * gx1
                gy1 = (b1 * w22 - w12 * b2) / det
                gz1 = (w11 * b2 - w21 * b1) / det
                # stage 2
                fy, fz = _rhs(xx + _A21 * gx1, y + _A21 * gy1, z + _A21 * gz1, v,
                              alpha, c0, C, k0, A, beta, gamma, n)
                gx2 = (v + _C21 * gx1 / h) / d
                b1 = fy + _C21 * gy1 / h + jyx * gx2
                b2 = fz + _C21 * gz1 / h + jzx * gx2
                gy2 = (b1 * w22 - w12 * b2) / det
                gz2 = (w11 * b2 - w21 * b1) / det
                # stage 3
                fy, fz = _rhs(xx + _A31 * gx1 + _A32 * gx2, y + _A31 * gy1 + _A32 * gy2,
                              z + _A31 * gz1 + _A32 * gz2, v, alpha, c0, C, k0, A, beta,
                              gamma, n)
                gx3 = (v + (_C31 * gx1 + _C32 * gx2) / h) / d
                b1 = fy + (_C31 * gy1 + _C32 * gy2) / h + jyx * gx3
                b2 = fz + (_C31 * gz1 + _C32 * gz2) / h + jzx * gx3
                gy3 = (b1 * w22 - w12 * b2) / det
                gz3 = (w11 * b2 - w21 * b1) / det
                # stage 4 (same function value as stage 3)
                gx4 = (v + (_C41 * gx1 + _C42 * gx2 + _C43 * gx3) / h) / d
                b1 = fy + (_C41 * gy1 + _C42 * gy2 + _C43 * gy3) / h + jyx * gx4
                b2 = fz + (_C41 * gz1 + _C42 * gz2 + _C43 * gz3) / h + jzx * gx4
                gy4 = (b1 * w22 - w12 * b2) / det
                gz4 = (w11 * b2 - w21 * b1) / det
                yn = y + _B1 * gy1 + _B2 * gy2 + _B3 * gy3 + _B4 * gy4
                zn_ = z + _B1 * gz1 + _B2 * gz2 + _B3 * gz3 + _B4 * gz4
                ey = _E1 * gy1 + _E2 * gy2 + _E3 * gy3 + _E4 * gy4
                ez = _E1 * gz1 + _E2 * gz2 + _E3 * gz3 + _E4 * gz4
                sy = atol_y + tol * max(abs(y), abs(yn))
                szc = atol_z + tol * max(abs(z), abs(zn_))
                err = max(abs(ey) / sy, abs(ez) / szc)
                steps += 1
                if err <= 1.0 or h <= 1e-14 * T:
                    tau += h
                    y = yn
                    z = zn_
                    fac = 4.0 if err < 1e-8 else min(4.0, 0.9 * err**-0.25)
                    h *= fac
                else:
                    h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
                if not (math.isfinite(y) and math.isfinite(z)):
                    out[i:] = math.nan
                    state_out[0] = y
                    state_out[1] = z
                    return steps
        ydot_i = (alpha * z + c0 * v_out[i] + k0 * (x[i] - y)) / C
        out[i] = c1 * ydot_i + k1 * (x[i] - x0)
    state_out[0] = y
    state_out[1] = z
    return steps
