"""Numba kernels for the Bouc-Wen hysteretic variable with n = 2, stepped exactly.

With the seed's Eq. 3, ``dz/dt = -gamma*|v|*z*|z| - beta*v*z**2 + A*v``, z depends only
on the displacement path.  Along a step of displacement ``dx`` with sign ``s`` put
``w = s*z`` and ``xi = |dx|``; then

    dw/dxi = A - b(w) * w**2,   b = beta + gamma  (w >= 0),  b = beta - gamma  (w < 0)

a Riccati equation with constant coefficients on each side of w = 0.  Its solution
over a length h, written so that one formula covers the tanh (A*b > 0), tan
(A*b < 0) and linear (b = 0) branches, is

    w(h) = (w0 + A*f) / (1 + b*w0*f),   f = tanh(k*h)/k,  tan(k*h)/k  or  h,  k = sqrt(|A*b|)

When w0 < 0 the step is split where w reaches 0 (it always moves towards the
loading branch there) and continued with the other b.  This is exact for a
displacement that is linear between samples, whatever the sampling rate or the
stiffness (beta up to 1e6 and beyond), and costs one tanh per sample.

Conditions: A > 0 and beta + gamma > 0 (otherwise z is unbounded on loading).

:func:`z_path_tangent_into` also returns dz/d(A, beta, gamma), the exact derivative
of this discrete path (each branch of the step differentiated as written).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import _bouc_wen_runs as _scalar

# one source for the closed-form pieces: the numpy run path's scalar functions, compiled
_SERIES = _scalar._SERIES  # |k^2 h^2| below which the series of tanh(x)/x is used
_FIXED_POINT_SLACK = _scalar._FIXED_POINT_SLACK  # band of b*w^2 - A held on the unstable fixed point
_HALF_PI_SQ = (0.5 * math.pi) ** 2  # (k h)^2 limit of the tan branch before its pole

#: tanh(k h)/k for k2 = k^2 > 0, tan(|k| h)/|k| for k2 < 0, h for k2 = 0
_riccati_gain = njit(cache=True, inline="always")(_scalar._gain)
#: path length after which w < 0 reaches 0 under dw/dxi = A - b w^2 (inf if never)
_distance_to_zero = njit(cache=True, inline="always")(_scalar._distance_to_zero)


@njit(cache=True)
def _advance_unloading(w: float, h: float, A: float, b_load: float, b_unload: float) -> float:
    """Advance w < 0 exactly over h >= 0, crossing to the loading branch if it reaches 0.

    The common case, a step that stays on the unloading side, costs one gain: the
    unloading formula is evaluated first and accepted when it is still negative
    (the unloading solution is monotone, so a negative end value means no crossing).
    On the tan branch this test is only valid while |k| h < pi/2 (before the pole).
    A state within rounding of the unstable fixed point ``-sqrt(A/b_unload)`` (z
    saturated and gamma = 0) stays there; farther beyond, z diverges as the ODE does.
    Otherwise the crossing point is computed (one atanh/atan) and the rest of the
    step continues on the loading branch from w = 0.
    """
    k2 = A * b_unload
    if k2 > 0.0:
        q = b_unload * w * w
        if abs(q - A) <= A * _FIXED_POINT_SLACK:
            # on the unstable fixed point -sqrt(A/b_unload) up to rounding (gamma = 0
            # after saturation, where a saturated z is the fixed point in floating
            # point): stay there rather than let a rounding error grow into a departure
            # or a blow-up (_bouc_wen_runs takes the same convention)
            return -math.sqrt(A / b_unload)
    if k2 * h * h > -_HALF_PI_SQ:
        f = _riccati_gain(k2, h)
        den = 1.0 + b_unload * w * f
        if den > 0.0:
            wn = (w + A * f) / den
            if wn < 0.0:
                return wn
    xi = _distance_to_zero(w, A, b_unload)
    if xi >= h:
        f = _riccati_gain(k2, h)
        den = 1.0 + b_unload * w * f
        if den <= 0.0:
            # w sits on the unstable fixed point -sqrt(A/b_unload) (gamma = 0 after
            # saturation, tanh rounded to 1): the exact solution stays there
            return w
        return (w + A * f) / den
    return A * _riccati_gain(A * b_load, h - xi)


@njit(cache=True)
def advance_w(w: float, h: float, A: float, b_load: float, b_unload: float) -> float:
    """Advance w = sign(dx)*z exactly over a path length h >= 0.

    ``b_load = beta + gamma`` applies for w >= 0, ``b_unload = beta - gamma`` for w < 0.
    """
    if w < 0.0:
        return _advance_unloading(w, h, A, b_load, b_unload)
    f = _riccati_gain(A * b_load, h)
    return (w + A * f) / (1.0 + b_load * w * f)


@njit(cache=True)
def step_z(z: float, dx: float, A: float, beta: float, gamma: float) -> float:
    """Exact new z after a displacement increment dx (n = 2, seed Eq. 3)."""
    if dx > 0.0:
        return advance_w(z, dx, A, beta + gamma, beta - gamma)
    if dx < 0.0:
        return -advance_w(-z, -dx, A, beta + gamma, beta - gamma)
    return z


@njit(cache=True, nogil=True)
def z_path_into(
    out: np.ndarray, x: np.ndarray, A: float, beta: float, gamma: float, z0: float
) -> None:
    """Fill ``out`` with z at every sample of the displacement path ``x`` (z[0] = z0).

    Two passes over ``out`` (which must not be ``x``): the loading-branch gains
    ``f_i``, which do not depend on z, are computed first into ``out`` (independent
    iterations, so the transcendental calls pipeline), then the z recurrence, a
    Moebius map per sample, overwrites them.  No allocation.
    """
    _z_recurrence(out, x, A, beta, gamma, z0, out, 0.0, 0.0, False)


@njit(cache=True, inline="always")
def _z_recurrence(out, x, A, beta, gamma, z0, v, alpha, c, torque):
    """z path into ``out``; with ``torque`` true write c*v + alpha*z instead."""
    n = x.shape[0]
    if n == 0:
        return
    b_load = beta + gamma
    b_unload = beta - gamma
    k2 = A * b_load
    for i in range(1, n):
        out[i] = _riccati_gain(k2, abs(x[i] - x[i - 1]))
    # |z| <= max(|z0|, sqrt(A/b_load)) holds exactly for gamma >= 0; enforce it against
    # rounding, which near the unstable fixed point (gamma ~ 0) would otherwise grow
    z_bound = max(abs(z0), math.sqrt(A / b_load)) if b_load > 0.0 else math.inf
    if gamma < 0.0:
        z_bound = math.inf
    z = z0
    out[0] = c * v[0] + alpha * z if torque else z
    for i in range(1, n):
        dx = x[i] - x[i - 1]
        if dx > 0.0:
            if z >= 0.0:
                f = out[i]
                z = (z + A * f) / (1.0 + b_load * z * f)
            else:
                z = _advance_unloading(z, dx, A, b_load, b_unload)
        elif dx < 0.0:
            w = -z
            if w >= 0.0:
                f = out[i]
                w = (w + A * f) / (1.0 + b_load * w * f)
            else:
                w = _advance_unloading(w, -dx, A, b_load, b_unload)
            z = -w
        z = min(max(z, -z_bound), z_bound)
        out[i] = c * v[i] + alpha * z if torque else z


@njit(cache=True, nogil=True)
def torque_path_into(
    out: np.ndarray, x: np.ndarray, v: np.ndarray, alpha: float, c: float, A: float,
    beta: float, gamma: float, z0: float,
) -> None:
    """Fill ``out`` with the seed's Eq. 2 torque c*v + alpha*z along the path ``x``.

    ``out`` must not alias ``x`` or ``v``.  Same exact step as :func:`z_path_into`.
    """
    _z_recurrence(out, x, A, beta, gamma, z0, v, alpha, c, True)


@njit(cache=True)
def z_path(x: np.ndarray, A: float, beta: float, gamma: float, z0: float) -> np.ndarray:
    """z at every sample of the displacement path ``x`` [m or rad]; z[0] = z0."""
    out = np.empty(x.shape[0])
    z_path_into(out, x, A, beta, gamma, z0)
    return out


@njit(cache=True, parallel=True)
def torque_batch_into(
    out: np.ndarray, x: np.ndarray, v: np.ndarray, params: np.ndarray, z0: np.ndarray
) -> None:
    """Eq. 2 torque for K parameter sets, in parallel over the sets.

    ``out`` is [K, N]; ``x`` and ``v`` are [K, N] (one record per set) or [1, N] (one
    record shared by all sets); ``params`` is [K, 5] with columns
    (alpha, c, A, beta, gamma); ``z0`` is [K].
    """
    K = params.shape[0]
    per_set = 0 if x.shape[0] == 1 else 1
    for k in prange(K):
        r = k * per_set
        torque_path_into(out[k], x[r], v[r], params[k, 0], params[k, 1], params[k, 2],
                         params[k, 3], params[k, 4], z0[k])


# --- sensitivities ---------------------------------------------------------------------
# The derivative of the exact step with respect to (A, beta, gamma), written in the same
# branches as the step itself, so that it is the exact derivative of the discrete path.
# With b = beta + gamma (loading) or beta - gamma (unloading) and the Moebius map
# w1 = (w + A f)/(1 + b w f), f = f(k2 = A b, h):
#   dw1/dw = (1 - k2 f^2)/D^2,  dw1/df = (A - b w^2)/D^2,  dw1/dA|f = f/D,
#   dw1/db|f = -w1 w f/D,   D = 1 + b w f,
#   df/dk2 = (h (1 - k2 f^2) - f)/(2 k2)   (tanh and tan branches alike; series near 0),
#   df/dh = 1 - k2 f^2.
#: parameter order of the tangent kernel's columns
SENSITIVITY_PARAMETERS = ("A", "beta", "gamma")


@njit(cache=True, inline="always")
def _gain_dk2(k2: float, h: float, f: float) -> float:
    """d f / d k2 of :func:`_riccati_gain` at fixed h."""
    x2 = k2 * h * h
    if abs(x2) < _SERIES:
        return h * h * h * (-1.0 / 3.0 + 4.0 * x2 / 15.0 - 51.0 * x2 * x2 / 315.0)
    return (h * (1.0 - k2 * f * f) - f) / (2.0 * k2)


@njit(cache=True)
def _moebius_tangent(w, dw, A, b, f, h, dA, db, out_dw):
    """w1 = (w + A f)/(1 + b w f) with f = gain(A b, h); its tangent into out_dw[j]."""
    k2 = A * b
    den = 1.0 + b * w * f
    w1 = (w + A * f) / den
    d2 = den * den
    c_w = (1.0 - k2 * f * f) / d2
    c_f = (A - b * w * w) / d2
    g = _gain_dk2(k2, h, f)
    for j in range(3):
        df = g * (dA[j] * b + A * db[j])
        out_dw[j] = c_w * dw[j] + c_f * df + f / den * dA[j] - w1 * w * f / den * db[j]
    return w1


@njit(cache=True)
def _distance_tangent(w, dw, A, b, dA, db, out_dxi):
    """Tangent of :func:`_distance_to_zero` (finite branch): xi = q G(Y), q = -w/A,
    Y = A b q^2, dG/dY = (1/(1 - Y) - G)/(2 Y) (series 1/3 + 2Y/5 + 3Y^2/7 near 0)."""
    q = -w / A
    Y = A * b * q * q
    if abs(Y) < _SERIES:
        G = 1.0 + Y / 3.0 + Y * Y / 5.0 + Y * Y * Y / 7.0
        dG = 1.0 / 3.0 + 2.0 * Y / 5.0 + 3.0 * Y * Y / 7.0
    else:
        if Y > 0.0:
            y = math.sqrt(Y)
            G = math.atanh(y) / y
        else:
            y = math.sqrt(-Y)
            G = math.atan(y) / y
        dG = (1.0 / (1.0 - Y) - G) / (2.0 * Y)
    for j in range(3):
        dq = -dw[j] / A + w * dA[j] / (A * A)
        dY = dA[j] * b * q * q + A * db[j] * q * q + 2.0 * A * b * q * dq
        out_dxi[j] = dq * G + q * dG * dY


@njit(cache=True)
def _unloading_tangent(w, dw, h, A, b_load, b_unload, dA, dbl, dbu, out_dw, tmp):
    """:func:`_advance_unloading` and its tangent (same branches, same values)."""
    k2 = A * b_unload
    if k2 > 0.0:
        q = b_unload * w * w
        if abs(q - A) <= A * _FIXED_POINT_SLACK:
            ws = math.sqrt(A / b_unload)
            for j in range(3):
                out_dw[j] = -0.5 * ws * (dA[j] / A - dbu[j] / b_unload)
            return -ws
    if k2 * h * h > -_HALF_PI_SQ:
        f = _riccati_gain(k2, h)
        den = 1.0 + b_unload * w * f
        if den > 0.0:
            wn = (w + A * f) / den
            if wn < 0.0:
                return _moebius_tangent(w, dw, A, b_unload, f, h, dA, dbu, out_dw)
    xi = _distance_to_zero(w, A, b_unload)
    if xi >= h:
        f = _riccati_gain(k2, h)
        den = 1.0 + b_unload * w * f
        if den <= 0.0:
            for j in range(3):
                out_dw[j] = dw[j]
            return w
        return _moebius_tangent(w, dw, A, b_unload, f, h, dA, dbu, out_dw)
    _distance_tangent(w, dw, A, b_unload, dA, dbu, tmp)
    kl = A * b_load
    rest = h - xi
    g = _riccati_gain(kl, rest)
    g_k2 = _gain_dk2(kl, rest, g)
    g_h = 1.0 - kl * g * g
    for j in range(3):
        out_dw[j] = dA[j] * g + A * (g_k2 * (dA[j] * b_load + A * dbl[j]) - g_h * tmp[j])
    return A * g


@njit(cache=True, nogil=True)
def z_path_tangent_into(out: np.ndarray, dout: np.ndarray, x: np.ndarray, A: float,
                        beta: float, gamma: float, z0: float) -> None:
    """z along ``x`` into ``out`` (the same values as :func:`z_path_into`) and
    dz/d(A, beta, gamma) into ``dout`` [N, 3] (:data:`SENSITIVITY_PARAMETERS` order;
    z0 held fixed)."""
    n = x.shape[0]
    if n == 0:
        return
    b_load = beta + gamma
    b_unload = beta - gamma
    dA = np.array([1.0, 0.0, 0.0])
    dbl = np.array([0.0, 1.0, 1.0])
    dbu = np.array([0.0, 1.0, -1.0])
    zs = math.sqrt(A / b_load) if b_load > 0.0 else math.inf
    z_bound = max(abs(z0), zs) if b_load > 0.0 else math.inf
    bound_from_z0 = abs(z0) >= zs
    if gamma < 0.0:
        z_bound = math.inf
    dz = np.zeros(3)
    dw = np.zeros(3)
    dwn = np.zeros(3)
    tmp = np.zeros(3)
    z = z0
    out[0] = z
    dout[0, :] = 0.0
    k2 = A * b_load
    for i in range(1, n):
        dx = x[i] - x[i - 1]
        if dx != 0.0:
            s = 1.0 if dx > 0.0 else -1.0
            w = s * z
            for j in range(3):
                dw[j] = s * dz[j]
            h = abs(dx)
            if w >= 0.0:
                f = _riccati_gain(k2, h)
                w = _moebius_tangent(w, dw, A, b_load, f, h, dA, dbl, dwn)
            else:
                w = _unloading_tangent(w, dw, h, A, b_load, b_unload, dA, dbl, dbu, dwn, tmp)
            z = s * w
            for j in range(3):
                dz[j] = s * dwn[j]
        if z > z_bound or z < -z_bound:
            sb = 1.0 if z > 0.0 else -1.0
            z = sb * z_bound
            for j in range(3):
                dz[j] = 0.0 if bound_from_z0 else sb * 0.5 * zs * (dA[j] / A - dbl[j] / b_load)
        out[i] = z
        for j in range(3):
            dout[i, j] = dz[j]
