"""Tangent-linear version of the general-n Bouc-Wen path kernel (issue 12).

:func:`z_path_general_tangent_into` returns z along a path, the same values as
:func:`mrid.models._bouc_wen_general.torque_path_general_into` (the same operations in
the same order: equal bit for bit), and dz/d(A, beta, gamma, n), the derivative of that
discrete solution:

* every accepted Dormand-Prince step is differentiated (stages and all) with its step
  size held as the error control chose it, as a fraction of the piece's span, so a
  piece whose end moves with the parameters (the length left after the series start or
  after the zero crossing, the quadrature up to r0) moves all its steps with it;
* the transformations (w* = (A/b)^(1/n), kappa = A/w*, q0 = -log(1 - w/w*),
  r0 = -log1p(w/w_u*)), the series near w = 0, the series start's length delta and the
  zero-crossing length (quadrature or series) are differentiated in closed form;
* the clamp of |z| to max(|z0|, w*) passes the bound's derivative on.

Rejected steps and the error test are not differentiated (they only choose the step
sizes).  The parameter directions are fixed: column j of the tangent is d/dA, d/dbeta,
d/dgamma, d/dn (:data:`SENSITIVITY_PARAMETERS`), so dA = (1, 0, 0, 0),
d(beta + gamma) = (0, 1, 1, 0), d(beta - gamma) = (0, 1, -1, 0), dn = (0, 0, 0, 1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._bouc_wen_general import (
    _A21,
    _A31,
    _A32,
    _A41,
    _A42,
    _A43,
    _A51,
    _A52,
    _A53,
    _A54,
    _A61,
    _A62,
    _A63,
    _A64,
    _A65,
    _B1,
    _B3,
    _B4,
    _B5,
    _B6,
    _C2,
    _C3,
    _C4,
    _C5,
    _CROSSING_MARGIN,
    _E1,
    _E3,
    _E4,
    _E5,
    _E6,
    _E7,
    _LOAD_Q,
    _MAX_STEPS,
    _QUAD_R,
    _QUAD_W,
    _RAW_W,
    _SERIES_EPS,
    _UNLOAD_R,
    _rhs,
    _series_distance,
    _series_from_zero,
)

#: parameter order of the tangent kernel's columns
SENSITIVITY_PARAMETERS = ("A", "beta", "gamma", "n")

_K = 4  # tangent directions


@njit(cache=True, inline="always")
def _p_partials(sigma: float, e: float, n: float) -> tuple[float, float, float]:
    """p(u) at u = 1 - sigma*e (as :func:`_p`), dp/dq with e = exp(-q), and dp/dn.

    ``dp/dq = p - n u**(n-1)`` and ``dp/dn = -u**n log(u)/(1 - u)``, in the same branches
    as :func:`_p` (constant where it is).
    """
    se = sigma * e
    if se >= 1.0:
        return 1.0, 0.0, 0.0
    if e < 1e-300:
        return n, 0.0, 1.0
    lg = math.log1p(-se)
    p = -math.expm1(n * lg) / se
    return p, p - n * math.exp((n - 1.0) * lg), -math.exp(n * lg) * lg / se


@njit(cache=True)
def _rhs_partials(mode: int, y: float, s: float, kappa: float, sigma: float, n: float,
                  A: float, b_load: float, b_unload: float, dkappa: np.ndarray):
    """Partial derivatives of :func:`_rhs`: (d/dy, d/ds, and the four parameter
    directions with kappa's derivative ``dkappa`` along them)."""
    f_y = f_s = f_k = f_A = f_bl = f_bu = f_n = 0.0
    if mode == _LOAD_Q or mode == _UNLOAD_R:
        sg = sigma if mode == _LOAD_Q else 1.0
        sign = 1.0 if mode == _LOAD_Q else -1.0
        p, p_q, p_n = _p_partials(sg, math.exp(-y), n)
        f_y = sign * kappa * p_q
        f_k = sign * p
        f_n = sign * kappa * p_n
    elif mode == _QUAD_R:
        p, p_q, p_n = _p_partials(1.0, math.exp(-s), n)
        f = 1.0 / (kappa * p)
        f_s = -f * p_q / p
        f_k = -f / kappa
        f_n = -f * p_n / p
    elif mode == _RAW_W:
        a = abs(y)
        if a > 0.0:
            b = b_load if y >= 0.0 else b_unload
            an = a**n
            f_y = -b * n * an / y
            f_n = -b * an * math.log(a)
            if y >= 0.0:
                f_bl = -an
            else:
                f_bu = -an
        f_A = 1.0
    else:  # _QUAD_W
        a = abs(s)
        an = a**n if a > 0.0 else 0.0
        f = 1.0 / (A - b_unload * an)
        f2 = f * f
        f_A = -f2
        f_bu = f2 * an
        if a > 0.0:
            f_s = f2 * b_unload * n * an / s
            f_n = f2 * b_unload * an * math.log(a)
    return (f_y, f_s, f_k * dkappa[0] + f_A, f_k * dkappa[1] + f_bl + f_bu,
            f_k * dkappa[2] + f_bl - f_bu, f_k * dkappa[3] + f_n)


@njit(cache=True, inline="always")
def _stage_tangent(pt, j: int, dY: float, dS: float) -> float:
    return pt[0] * dY + pt[1] * dS + pt[2 + j]


@njit(cache=True)
def _dopri_tangent(mode: int, y: float, dy: np.ndarray, s0: float, ds0: np.ndarray,
                   s1: float, ds1: np.ndarray, dt0: float, rtol: float, atol: float,
                   kappa: float, dkappa: np.ndarray, sigma: float, n: float, A: float,
                   b_load: float, b_unload: float) -> tuple[float, int]:
    """:func:`mrid.models._bouc_wen_general._dopri` (same values) and, in ``dy`` (in
    place), the tangent of y(s1) given those of y(s0), s0 and s1 (``ds0``, ``ds1``) and
    of kappa."""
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
        y2 = y + dt * _A21 * k1
        k2 = _rhs(mode, y2, s + _C2 * dt, kappa, sigma, n, A, b_load, b_unload)
        y3 = y + dt * (_A31 * k1 + _A32 * k2)
        k3 = _rhs(mode, y3, s + _C3 * dt, kappa, sigma, n, A, b_load, b_unload)
        y4 = y + dt * (_A41 * k1 + _A42 * k2 + _A43 * k3)
        k4 = _rhs(mode, y4, s + _C4 * dt, kappa, sigma, n, A, b_load, b_unload)
        y5 = y + dt * (_A51 * k1 + _A52 * k2 + _A53 * k3 + _A54 * k4)
        k5 = _rhs(mode, y5, s + _C5 * dt, kappa, sigma, n, A, b_load, b_unload)
        y6 = y + dt * (_A61 * k1 + _A62 * k2 + _A63 * k3 + _A64 * k4 + _A65 * k5)
        k6 = _rhs(mode, y6, s + dt, kappa, sigma, n, A, b_load, b_unload)
        y_new = y + dt * (_B1 * k1 + _B3 * k3 + _B4 * k4 + _B5 * k5 + _B6 * k6)
        k7 = _rhs(mode, y_new, s + dt, kappa, sigma, n, A, b_load, b_unload)
        err = abs(dt * (_E1 * k1 + _E3 * k3 + _E4 * k4 + _E5 * k5 + _E6 * k6 + _E7 * k7))
        sc = atol + rtol * max(abs(y), abs(y_new))
        ratio = err / sc
        if ratio <= 1.0 or dt <= 1e-14 * span:
            if ratio > 1.0:
                status |= 1
            _step_tangent(mode, dy, ds0, ds1, s0, span, s, dt, y, y2, y3, y4, y5, y6,
                          k1, k2, k3, k4, k5, k6, kappa, dkappa, sigma, n, A, b_load, b_unload)
            s += dt
            y = y_new
            k1 = k7
            fac = 5.0 if ratio == 0.0 else min(5.0, 0.9 * ratio ** -0.2)
            dt *= fac
        else:
            dt *= max(0.2, 0.9 * ratio ** -0.2)
    if s < s1:
        dy[:] = math.nan
        return math.nan, status | 2
    return y, status


@njit(cache=True)
def _step_tangent(mode, dy, ds0, ds1, s0, span, s, dt, y, y2, y3, y4, y5, y6,
                  k1, k2, k3, k4, k5, k6, kappa, dkappa, sigma, n, A, b_load, b_unload):
    """Advance the tangent ``dy`` over one accepted step (step = a fixed fraction of the
    span, so d dt = dt/span * d span; the abscissa's tangent follows)."""
    p1 = _rhs_partials(mode, y, s, kappa, sigma, n, A, b_load, b_unload, dkappa)
    p2 = _rhs_partials(mode, y2, s + _C2 * dt, kappa, sigma, n, A, b_load, b_unload, dkappa)
    p3 = _rhs_partials(mode, y3, s + _C3 * dt, kappa, sigma, n, A, b_load, b_unload, dkappa)
    p4 = _rhs_partials(mode, y4, s + _C4 * dt, kappa, sigma, n, A, b_load, b_unload, dkappa)
    p5 = _rhs_partials(mode, y5, s + _C5 * dt, kappa, sigma, n, A, b_load, b_unload, dkappa)
    p6 = _rhs_partials(mode, y6, s + dt, kappa, sigma, n, A, b_load, b_unload, dkappa)
    frac = (s - s0) / span
    for j in range(_K):
        dspan = ds1[j] - ds0[j]
        ddt = dt / span * dspan
        ds = ds0[j] + frac * dspan
        yj = dy[j]
        d1 = _stage_tangent(p1, j, yj, ds)
        d2 = _stage_tangent(p2, j, yj + ddt * _A21 * k1 + dt * _A21 * d1, ds + _C2 * ddt)
        d3 = _stage_tangent(p3, j, yj + ddt * (_A31 * k1 + _A32 * k2)
                            + dt * (_A31 * d1 + _A32 * d2), ds + _C3 * ddt)
        d4 = _stage_tangent(p4, j, yj + ddt * (_A41 * k1 + _A42 * k2 + _A43 * k3)
                            + dt * (_A41 * d1 + _A42 * d2 + _A43 * d3), ds + _C4 * ddt)
        d5 = _stage_tangent(p5, j, yj + ddt * (_A51 * k1 + _A52 * k2 + _A53 * k3 + _A54 * k4)
                            + dt * (_A51 * d1 + _A52 * d2 + _A53 * d3 + _A54 * d4),
                            ds + _C5 * ddt)
        d6 = _stage_tangent(p6, j, yj + ddt * (_A61 * k1 + _A62 * k2 + _A63 * k3 + _A64 * k4
                                               + _A65 * k5)
                            + dt * (_A61 * d1 + _A62 * d2 + _A63 * d3 + _A64 * d4 + _A65 * d5),
                            ds + ddt)
        dy[j] = (yj + ddt * (_B1 * k1 + _B3 * k3 + _B4 * k4 + _B5 * k5 + _B6 * k6)
                 + dt * (_B1 * d1 + _B3 * d3 + _B4 * d4 + _B5 * d5 + _B6 * d6))


@njit(cache=True, inline="always")
def _unit(j: int, which: int) -> float:
    """Component j of d(A), d(beta + gamma), d(beta - gamma), d(n) (which = 0..3)."""
    if which == 0:
        return 1.0 if j == 0 else 0.0
    if which == 1:
        return 1.0 if j == 1 or j == 2 else 0.0
    if which == 2:
        return 1.0 if j == 1 else (-1.0 if j == 2 else 0.0)
    return 1.0 if j == 3 else 0.0


@njit(cache=True)
def _fixed_point_tangent(A: float, b: float, n: float, bwhich: int, out: np.ndarray) -> float:
    """w* = (A/b)**(1/n) and its tangent into ``out``."""
    ws = (A / b) ** (1.0 / n)
    lg = math.log(A / b)
    for j in range(_K):
        out[j] = ws * ((_unit(j, 0) / A - _unit(j, bwhich) / b) / n - lg * _unit(j, 3) / (n * n))
    return ws


@njit(cache=True)
def _series_from_zero_tangent(xi: float, dxi: np.ndarray, A: float, b: float, n: float,
                              out: np.ndarray) -> float:
    """:func:`_series_from_zero` (b = beta + gamma) and its tangent into ``out``."""
    eps = b * A ** (n - 1.0) * xi**n
    n1 = n + 1.0
    n2 = 2.0 * n + 1.0
    S = 1.0 - eps / n1 + n * eps * eps / (n1 * n2)
    S_eps = -1.0 / n1 + 2.0 * n * eps / (n1 * n2)
    S_n = eps / (n1 * n1) + eps * eps * (1.0 - 2.0 * n * n) / (n1 * n2) ** 2
    lA = math.log(A)
    lx = math.log(xi)
    for j in range(_K):
        dA, db, dn = _unit(j, 0), _unit(j, 1), _unit(j, 3)
        deps = (db * A ** (n - 1.0) * xi**n
                + eps * ((n - 1.0) * dA / A + lA * dn + n * dxi[j] / xi + lx * dn))
        out[j] = (dA * xi + A * dxi[j]) * S + A * xi * (S_eps * deps + S_n * dn)
    return _series_from_zero(xi, A, b, n)


@njit(cache=True)
def _series_distance_tangent(w: float, dw: np.ndarray, A: float, b: float, n: float,
                             out: np.ndarray) -> float:
    """:func:`_series_distance` (w < 0, b = beta - gamma) and its tangent into ``out``."""
    a = abs(w)
    an = a**n
    eps = b * an / A
    n1 = n + 1.0
    n2 = 2.0 * n + 1.0
    D = 1.0 + eps / n1 + eps * eps / n2
    D_eps = 1.0 / n1 + 2.0 * eps / n2
    D_n = -eps / (n1 * n1) - 2.0 * eps * eps / (n2 * n2)
    la = math.log(a)
    for j in range(_K):
        dA, db, dn = _unit(j, 0), _unit(j, 2), _unit(j, 3)
        da = -dw[j]
        deps = (db * an + b * (n * an / a * da + an * la * dn)) / A - eps * dA / A
        out[j] = (da / A - a * dA / (A * A)) * D + a / A * (D_eps * deps + D_n * dn)
    return _series_distance(w, A, b, n)


@njit(cache=True)
def _load_tangent(w: float, dw: np.ndarray, h: float, dh: np.ndarray, A: float,
                  b_load: float, n: float, tol: float) -> tuple[float, int]:
    """:func:`mrid.models._bouc_wen_general._load`; ``dw`` (in: of w, out: of the result)
    in place, ``dh`` the tangent of h (not modified)."""
    if b_load == 0.0:
        for j in range(_K):
            dw[j] += _unit(j, 0) * h + A * dh[j]
        return w + A * h, 0
    dh_rest = dh.copy()
    if w == 0.0:
        delta = (_SERIES_EPS / (b_load * A ** (n - 1.0))) ** (1.0 / n)
        if h <= delta:
            return _series_from_zero_tangent(h, dh, A, b_load, n, dw), 0
        ld = math.log(_SERIES_EPS) - math.log(b_load) - (n - 1.0) * math.log(A)
        ddelta = np.empty(_K)
        for j in range(_K):
            dA, db, dn = _unit(j, 0), _unit(j, 1), _unit(j, 3)
            ddelta[j] = delta * (-dn * ld / (n * n)
                                 + (-db / b_load - (n - 1.0) * dA / A - math.log(A) * dn) / n)
            dh_rest[j] = dh[j] - ddelta[j]
        w = _series_from_zero_tangent(delta, ddelta, A, b_load, n, dw)
        h -= delta
    dws = np.empty(_K)
    w_star = _fixed_point_tangent(A, b_load, n, 1, dws)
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
    dkappa = np.empty(_K)
    dq = np.empty(_K)
    for j in range(_K):
        dkappa[j] = _unit(j, 0) / w_star - kappa * dws[j] / w_star
        du = dw[j] / w_star - u * dws[j] / w_star
        dq[j] = sigma * du / e  # q0 = -log(e), e = sigma*(1 - u)
    zero = np.zeros(_K)
    q, st = _dopri_tangent(_LOAD_Q, q0, dq, 0.0, zero, h, dh_rest, h, tol, tol, kappa, dkappa,
                           sigma, n, A, b_load, 0.0)
    eq = math.exp(-q)
    for j in range(_K):
        dw[j] = dws[j] * (1.0 - sigma * eq) + w_star * sigma * eq * dq[j]
    return w_star * (1.0 - sigma * math.exp(-q)), st


@njit(cache=True)
def _advance_w_tangent(w: float, dw: np.ndarray, h: float, A: float, beta: float,
                       gamma: float, n: float, tol: float) -> tuple[float, int]:
    """:func:`mrid.models._bouc_wen_general._advance_w_status` (same values) with the
    tangent of w in ``dw`` (in place); h is a fixed path length."""
    if h <= 0.0:
        return w, 0
    b_load = beta + gamma
    b_unload = beta - gamma
    zero = np.zeros(_K)
    if b_load == 0.0 and b_unload == 0.0:
        for j in range(_K):
            dw[j] += _unit(j, 0) * h
        return w + A * h, 0
    if w >= 0.0:
        return _load_tangent(w, dw, h, zero, A, b_load, n, tol)
    st = 0
    w_scale = (A / max(b_load, abs(b_unload))) ** (1.0 / n)
    ddist = np.empty(_K)
    if b_unload > 0.0:
        dws = np.empty(_K)
        w_star = _fixed_point_tangent(A, b_unload, n, 2, dws)
        u = -w / w_star
        if u >= 1.0 and u <= 1.0 + 1e-9:
            for j in range(_K):
                dw[j] = -dws[j]
            return -w_star, 0
        if u > 1.0:
            y, st = _dopri_tangent(_RAW_W, w, dw, 0.0, zero, h, zero, h, tol, tol * w_scale,
                                   0.0, zero, 0.0, n, A, b_load, b_unload)
            return y, st
        kappa = A / w_star
        r0 = -math.log1p(-u)
        dkappa = np.empty(_K)
        dr0 = np.empty(_K)
        dr = np.empty(_K)
        for j in range(_K):
            dkappa[j] = _unit(j, 0) / w_star - kappa * dws[j] / w_star
            du = -dw[j] / w_star - u * dws[j] / w_star
            dr0[j] = du / (1.0 - u)
            dr[j] = dr0[j]
        r, st = _dopri_tangent(_UNLOAD_R, r0, dr, 0.0, zero, h, zero, h, tol, tol, kappa,
                               dkappa, 1.0, n, A, b_load, b_unload)
        if r > _CROSSING_MARGIN * max(r0, 1.0):
            er = math.exp(-r)
            for j in range(_K):
                dw[j] = dws[j] * math.expm1(-r) - w_star * er * dr[j]
            return w_star * math.expm1(-r), st
        if b_unload * abs(w) ** n <= _SERIES_EPS * A:
            dist = _series_distance_tangent(w, dw, A, b_unload, n, ddist)
        else:
            ddist[:] = 0.0
            dist, st2 = _dopri_tangent(_QUAD_R, 0.0, ddist, 0.0, zero, r0, dr0, r0, tol,
                                       tol / kappa, kappa, dkappa, 1.0, n, A, b_load, b_unload)
            st |= st2
        if dist >= h:
            rr = max(r, 0.0)
            er = math.exp(-rr)
            for j in range(_K):
                drr = dr[j] if r > 0.0 else 0.0
                dw[j] = dws[j] * math.expm1(-rr) - w_star * er * drr
            return w_star * math.expm1(-max(r, 0.0)), st
    else:
        if -b_unload * abs(w) ** n <= _SERIES_EPS * A:
            dist = _series_distance_tangent(w, dw, A, b_unload, n, ddist)
        else:
            ddist[:] = 0.0
            dist, st = _dopri_tangent(_QUAD_W, 0.0, ddist, w, dw, 0.0, zero, -w, tol,
                                      tol * w_scale / A, 0.0, zero, 0.0, n, A, b_load, b_unload)
        if dist >= h:
            y, st2 = _dopri_tangent(_RAW_W, w, dw, 0.0, zero, h, zero, h, tol, tol * w_scale,
                                    0.0, zero, 0.0, n, A, b_load, b_unload)
            if y >= 0.0:
                dw[:] = 0.0
            return min(y, 0.0), st | st2
    # crossed w = 0 after the length dist: load from 0 over h - dist
    for j in range(_K):
        dw[j] = 0.0
        ddist[j] = -ddist[j]
    wl, st2 = _load_tangent(0.0, dw, h - dist, ddist, A, b_load, n, tol)
    return wl, st | st2


@njit(cache=True, nogil=True)
def z_path_general_tangent_into(out: np.ndarray, dout: np.ndarray, x: np.ndarray, A: float,
                                beta: float, gamma: float, n: float, z0: float,
                                tol: float) -> int:
    """z along ``x`` into ``out`` (the values of ``torque_path_general_into`` with
    ``torque`` false) and dz/d(A, beta, gamma, n) into ``dout`` [N, 4] (z0 held fixed).

    Returns the number of samples whose step hit an integrator's step-size floor or
    iteration cap, as the forward kernel does.
    """
    m = x.shape[0]
    z = z0
    b_load = beta + gamma
    z_bound = max(abs(z0), (A / b_load) ** (1.0 / n)) if b_load > 0.0 else math.inf
    if gamma < 0.0:
        z_bound = math.inf
    d_bound = np.zeros(_K)
    if b_load > 0.0:
        ws = _fixed_point_tangent(A, b_load, n, 1, d_bound)
        if abs(z0) >= ws:
            d_bound[:] = 0.0  # the bound is |z0|, held fixed
    dz = np.zeros(_K)
    dw = np.empty(_K)
    flagged = 0
    for i in range(m):
        if i > 0:
            dx = x[i] - x[i - 1]
            st = 0
            if dx > 0.0:
                dw[:] = dz
                z, st = _advance_w_tangent(z, dw, dx, A, beta, gamma, n, tol)
                dz[:] = dw
            elif dx < 0.0:
                dw[:] = -dz
                w, st = _advance_w_tangent(-z, dw, -dx, A, beta, gamma, n, tol)
                z = -w
                dz[:] = -dw
            if st:
                flagged += 1
            zc = min(max(z, -z_bound), z_bound)
            if zc != z:
                sb = 1.0 if zc > 0.0 else -1.0
                dz[:] = sb * d_bound
            z = zc
        out[i] = z
        dout[i, :] = dz
    return flagged
