"""Numba kernels for the Bouc-Wen hysteretic variable with a general exponent n.

Seed Eq. 3 with exponent n, ``dz/dt = -gamma*|v|*z*|z|**(n-1) - beta*v*|z|**n + A*v``,
divided by v: along a displacement step of sign s, with ``w = s*z`` and path length
``xi``,

    dw/dxi = g(w) = A - |w|**n * (beta + gamma*sign(w)),

a scalar autonomous ODE.  It is stiff near saturation (g'(w*) = -n*A/w*, about
-2e3 per rad for beta = 1e6, n = 2) but only because w sits at a stable fixed point.
The kernels integrate it in variables in which it is not stiff:

* loading side (w >= 0), ``b = beta + gamma > 0``, ``w* = (A/b)**(1/n)``,
  ``kappa = A/w*``: ``u = w/w* = 1 - sigma*exp(-q)`` (``sigma = +1`` below w*,
  ``-1`` above) gives ``dq/dxi = kappa * p(u)`` with ``p(u) = (1 - u**n)/(1 - u)``,
  which lies between 1 and n on [0, 1] and whose derivative in q vanishes at
  saturation: q grows linearly there and large steps are accurate;
* unloading side (w < 0) with ``b_u = beta - gamma > 0``: ``u = -w/w_u* = 1 - exp(-r)``,
  ``dr/dxi = -kappa_u * p(u)``; the path length to w = 0 is the quadrature
  ``(1/kappa_u) * int_0^r0 ds / p(1 - exp(-s))`` (smooth, bounded integrand);
* unloading side with ``b_u <= 0``: g >= A > 0 and the ODE is not stiff; w is
  integrated directly and the length to w = 0 is ``int_w0^0 dw / g(w)``.

Near w = 0, where ``|w|**n`` is not smooth for non-integer n, the start from
w = 0 and the length to w = 0 use their series in ``eps = b |w|^n / A`` up to
eps^2 (for eps <= 1e-4, relative error ~1e-12).  Each piece uses an adaptive
Dormand-Prince 5(4) step with error control (relative
tolerance ``tol`` on q, r and the path lengths); the zero crossing is located by the
quadrature, so the switch of gamma's sign is exact to that tolerance.

A step that the error control cannot make accurate enough is accepted at the
step-size floor (or the integration stops at the iteration cap); the path kernel counts
the samples where that happened and :class:`~mrid.models.BoucWen` warns
(:class:`~mrid.exceptions.IntegrationWarning`).

The derivatives of this discrete solution with respect to (A, beta, gamma, n) come from
its tangent-linear twin, :mod:`mrid.models._bouc_wen_general_tangent` (the fit's exact
Jacobian); a change to the steps here must be mirrored there (a test compares the two
paths bit for bit and the derivatives with central differences).

Conditions: A > 0, beta + gamma > 0 (or beta = gamma = 0, z = z0 + A*x), n >= 1, and
|z0| below the unloading branch's unstable fixed point (A/(beta - gamma))**(1/n) when
beta > gamma.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, Solving ODEs I, Table 5.2)
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0
_A64, _A65 = 49.0 / 176.0, -5103.0 / 18656.0
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0
_E5, _E6, _E7 = -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0

#: iteration cap of one adaptive integration
_MAX_STEPS = 1_000_000
#: |b w^n / A| below which the series near w = 0 are used (relative error ~ eps^3)
_SERIES_EPS = 1e-4
#: an unloading step whose r ends within this (relative) margin of 0 is redone exactly
_CROSSING_MARGIN = 1e-6

# right-hand sides
_LOAD_Q = 0  # y = q, rhs = kappa*p(u), u = 1 - sigma*exp(-q)
_UNLOAD_R = 1  # y = r, rhs = -kappa*p(u), u = 1 - exp(-r)
_QUAD_R = 2  # y = xi, s = r, rhs = 1/(kappa*p(1 - exp(-s)))
_RAW_W = 3  # y = w, rhs = A - b(w)|w|^n
_QUAD_W = 4  # y = xi, s = w, rhs = 1/(A - b_u|s|^n)


@njit(cache=True, inline="always")
def _p(sigma: float, e: float, n: float) -> float:
    """(1 - u**n)/(1 - u) at u = 1 - sigma*e, accurate for small e."""
    se = sigma * e
    if se >= 1.0:
        return 1.0  # u = 0
    if e < 1e-300:
        return n
    return -math.expm1(n * math.log1p(-se)) / se


@njit(cache=True, inline="always")
def _rhs(mode: int, y: float, s: float, kappa: float, sigma: float, n: float,
         A: float, b_load: float, b_unload: float) -> float:
    if mode == _LOAD_Q:
        return kappa * _p(sigma, math.exp(-y), n)
    if mode == _UNLOAD_R:
        return -kappa * _p(1.0, math.exp(-y), n)
    if mode == _QUAD_R:
        return 1.0 / (kappa * _p(1.0, math.exp(-s), n))
    if mode == _RAW_W:
        b = b_load if y >= 0.0 else b_unload
        return A - b * abs(y) ** n
    return 1.0 / (A - b_unload * abs(s) ** n)


@njit(cache=True)
def _dopri(mode: int, y: float, s0: float, s1: float, dt0: float, rtol: float, atol: float,
           kappa: float, sigma: float, n: float, A: float, b_load: float,
           b_unload: float) -> tuple[float, float]:
    """Integrate dy/ds = rhs from s0 to s1 (s1 > s0); return (y(s1), status).

    ``status`` is 0, or has bit 1 set when a step failing the error test was accepted
    at the step-size floor ``1e-14 * span`` and bit 2 when the iteration cap stopped
    the integration before s1.
    """
    span = s1 - s0
    s = s0
    dt = min(dt0, span)
    k1 = _rhs(mode, y, s, kappa, sigma, n, A, b_load, b_unload)
    status = 0
    for _ in range(_MAX_STEPS):
        if s >= s1:
            break
        if s + dt > s1 or s + dt * 1.0000001 >= s1:
            dt = s1 - s
        k2 = _rhs(mode, y + dt * _A21 * k1, s + _C2 * dt, kappa, sigma, n, A, b_load, b_unload)
        k3 = _rhs(mode, y + dt * (_A31 * k1 + _A32 * k2), s + _C3 * dt,
                  kappa, sigma, n, A, b_load, b_unload)
        k4 = _rhs(mode, y + dt * (_A41 * k1 + _A42 * k2 + _A43 * k3), s + _C4 * dt,
                  kappa, sigma, n, A, b_load, b_unload)
        k5 = _rhs(mode, y + dt * (_A51 * k1 + _A52 * k2 + _A53 * k3 + _A54 * k4), s + _C5 * dt,
                  kappa, sigma, n, A, b_load, b_unload)
        k6 = _rhs(mode, y + dt * (_A61 * k1 + _A62 * k2 + _A63 * k3 + _A64 * k4 + _A65 * k5),
                  s + dt, kappa, sigma, n, A, b_load, b_unload)
        y_new = y + dt * (_B1 * k1 + _B3 * k3 + _B4 * k4 + _B5 * k5 + _B6 * k6)
        k7 = _rhs(mode, y_new, s + dt, kappa, sigma, n, A, b_load, b_unload)
        err = abs(dt * (_E1 * k1 + _E3 * k3 + _E4 * k4 + _E5 * k5 + _E6 * k6 + _E7 * k7))
        sc = atol + rtol * max(abs(y), abs(y_new))
        ratio = err / sc
        if ratio <= 1.0 or dt <= 1e-14 * span:
            if ratio > 1.0:
                status |= 1
            s += dt
            y = y_new
            k1 = k7
            fac = 5.0 if ratio == 0.0 else min(5.0, 0.9 * ratio ** -0.2)
            dt *= fac
        else:
            dt *= max(0.2, 0.9 * ratio ** -0.2)
    if s < s1:  # iteration cap: NaN (every caller reports it), never a silently short path
        return math.nan, status | 2
    return y, status


@njit(cache=True, inline="always")
def _series_from_zero(xi: float, A: float, b: float, n: float) -> float:
    """w(xi) from w(0) = 0 under dw/dxi = A - b|w|^n, for eps = b A^(n-1) xi^n small.

    ``w = A xi (1 - eps/(n+1) + n eps^2/((n+1)(2n+1)))`` with a relative error of
    order eps^3.
    """
    eps = b * A ** (n - 1.0) * xi**n
    return A * xi * (1.0 - eps / (n + 1.0) + n * eps * eps / ((n + 1.0) * (2.0 * n + 1.0)))


@njit(cache=True, inline="always")
def _series_distance(w: float, A: float, b: float, n: float) -> float:
    """Path length from w < 0 to 0 under dw/dxi = A - b|w|^n, for eps = b|w|^n/A small.

    ``int_w^0 dw'/(A - b|w'|^n) = (|w|/A)(1 + eps/(n+1) + eps^2/(2n+1))``, relative
    error of order eps^3.
    """
    a = abs(w)
    eps = b * a**n / A
    return a / A * (1.0 + eps / (n + 1.0) + eps * eps / (2.0 * n + 1.0))


@njit(cache=True)
def _load(w: float, h: float, A: float, b_load: float, n: float,
          tol: float) -> tuple[float, int]:
    """Advance w >= 0 over path length h on the loading branch; (w, integrator status)."""
    if b_load == 0.0:
        return w + A * h, 0  # beta = -gamma: dw/dxi = A exactly, no saturation
    if w == 0.0:
        # |w|^n is not smooth at 0 for non-integer n: start with the series
        delta = (_SERIES_EPS / (b_load * A ** (n - 1.0))) ** (1.0 / n)
        if h <= delta:
            return _series_from_zero(h, A, b_load, n), 0
        w = _series_from_zero(delta, A, b_load, n)
        h -= delta
    w_star = (A / b_load) ** (1.0 / n)
    u = w / w_star
    if u == 1.0 or h <= 0.0:
        return w, 0
    kappa = A / w_star
    if u < 1.0:
        sigma = 1.0
        e = 1.0 - u
    else:
        sigma = -1.0
        e = u - 1.0
    q0 = -math.log(e)
    q, st = _dopri(_LOAD_Q, q0, 0.0, h, h, tol, tol, kappa, sigma, n, A, b_load, 0.0)
    return w_star * (1.0 - sigma * math.exp(-q)), st


@njit(cache=True)
def _advance_w_status(w: float, h: float, A: float, beta: float, gamma: float, n: float,
                      tol: float) -> tuple[float, int]:
    """:func:`advance_w_general` and the integrators' status bits (see :func:`_dopri`)."""
    if h <= 0.0:
        return w, 0
    b_load = beta + gamma
    b_unload = beta - gamma
    if b_load == 0.0 and b_unload == 0.0:
        return w + A * h, 0  # beta = gamma = 0: dz/dx = A
    if w >= 0.0:
        return _load(w, h, A, b_load, n, tol)
    st = 0
    # size of w for the absolute tolerance (b_load = 0 when beta = -gamma: the other branch's)
    w_scale = (A / max(b_load, abs(b_unload))) ** (1.0 / n)
    if b_unload > 0.0:
        w_star = (A / b_unload) ** (1.0 / n)
        u = -w / w_star
        if u >= 1.0 and u <= 1.0 + 1e-9:
            return -w_star, 0  # on the unstable fixed point up to rounding: stays there
        if u > 1.0:  # beyond the unstable fixed point: diverges, integrate as is
            y, st = _dopri(_RAW_W, w, 0.0, h, h, tol, tol * w_scale, 0.0, 0.0, n, A,
                           b_load, b_unload)
            return y, st
        kappa = A / w_star
        r0 = -math.log1p(-u)
        # common case first: the step ends before w reaches 0 (r stays > 0)
        r, st = _dopri(_UNLOAD_R, r0, 0.0, h, h, tol, tol, kappa, 1.0, n, A, b_load, b_unload)
        if r > _CROSSING_MARGIN * max(r0, 1.0):
            return w_star * math.expm1(-r), st
        if b_unload * abs(w) ** n <= _SERIES_EPS * A:
            dist = _series_distance(w, A, b_unload, n)
        else:
            dist, st2 = _dopri(_QUAD_R, 0.0, 0.0, r0, r0, tol, tol / kappa, kappa, 1.0, n, A,
                               b_load, b_unload)
            st |= st2
        if dist >= h:
            return w_star * math.expm1(-max(r, 0.0)), st
    else:
        if -b_unload * abs(w) ** n <= _SERIES_EPS * A:
            dist = _series_distance(w, A, b_unload, n)
        else:
            dist, st = _dopri(_QUAD_W, 0.0, w, 0.0, -w, tol, tol * w_scale / A, 0.0, 0.0, n,
                              A, b_load, b_unload)
        if dist >= h:
            y, st2 = _dopri(_RAW_W, w, 0.0, h, h, tol, tol * w_scale, 0.0, 0.0, n, A,
                            b_load, b_unload)
            return min(y, 0.0), st | st2
    wl, st2 = _load(0.0, h - dist, A, b_load, n, tol)
    return wl, st | st2


@njit(cache=True)
def advance_w_general(w: float, h: float, A: float, beta: float, gamma: float, n: float,
                      tol: float) -> float:
    """Advance w = sign(dx)*z over a path length h >= 0 (seed Eq. 3, exponent n)."""
    return _advance_w_status(w, h, A, beta, gamma, n, tol)[0]


@njit(cache=True)
def step_z_general(z: float, dx: float, A: float, beta: float, gamma: float, n: float,
                   tol: float) -> float:
    """New z after a displacement increment dx [rad or m] (seed Eq. 3, exponent n)."""
    if dx > 0.0:
        return advance_w_general(z, dx, A, beta, gamma, n, tol)
    if dx < 0.0:
        return -advance_w_general(-z, -dx, A, beta, gamma, n, tol)
    return z


@njit(cache=True, nogil=True)
def torque_path_general_into(out: np.ndarray, x: np.ndarray, v: np.ndarray, alpha: float,
                             c: float, A: float, beta: float, gamma: float, n: float,
                             z0: float, tol: float, torque: bool) -> int:
    """Fill ``out`` with c*v + alpha*z (``torque`` true) or z along the path ``x``.

    Returns the number of samples whose step hit an integrator's step-size floor or
    iteration cap (0 when every step met the tolerance); the caller warns.
    """
    m = x.shape[0]
    z = z0
    b_load = beta + gamma
    # |z| <= max(|z0|, (A/b_load)^(1/n)) holds exactly for gamma >= 0; enforce it against
    # rounding near the unstable fixed point (gamma ~ 0)
    z_bound = max(abs(z0), (A / b_load) ** (1.0 / n)) if b_load > 0.0 else math.inf
    if gamma < 0.0:
        z_bound = math.inf
    flagged = 0
    for i in range(m):
        if i > 0:
            dx = x[i] - x[i - 1]
            st = 0
            if dx > 0.0:
                z, st = _advance_w_status(z, dx, A, beta, gamma, n, tol)
            elif dx < 0.0:
                w, st = _advance_w_status(-z, -dx, A, beta, gamma, n, tol)
                z = -w
            if st:
                flagged += 1
            z = min(max(z, -z_bound), z_bound)
        out[i] = c * v[i] + alpha * z if torque else z
    return flagged
