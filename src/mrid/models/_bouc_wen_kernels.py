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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

_SERIES = 1e-4  # |k^2 h^2| below which the series of tanh(x)/x is used
_HALF_PI_SQ = (0.5 * math.pi) ** 2  # (k h)^2 limit of the tan branch before its pole
_FIXED_POINT_SLACK = 1e-9  # relative band of b*w^2 - A treated as the unstable fixed point


@njit(cache=True, inline="always")
def _riccati_gain(k2: float, h: float) -> float:
    """tanh(k h)/k for k2 = k^2 > 0, tan(|k| h)/|k| for k2 < 0, h for k2 = 0."""
    x2 = k2 * h * h
    if abs(x2) < _SERIES:
        # tanh(x)/x and tan(x)/x share one series in the signed x2
        return h * (1.0 - x2 / 3.0 + 2.0 * x2 * x2 / 15.0 - 17.0 * x2 * x2 * x2 / 315.0)
    if k2 > 0.0:
        k = math.sqrt(k2)
        # tanh(y) = -expm1(-2y)/(2 + expm1(-2y)): same accuracy (< 1 ulp here), faster
        e = math.expm1(-2.0 * k * h)
        return -e / ((2.0 + e) * k)
    k = math.sqrt(-k2)
    return math.tan(k * h) / k


@njit(cache=True, inline="always")
def _distance_to_zero(w: float, A: float, b: float) -> float:
    """Path length after which w < 0 reaches 0 under dw/dxi = A - b w^2 (inf if never)."""
    if A <= 0.0:
        return math.inf
    q = -w / A
    y2 = A * b * q * q
    if y2 >= 1.0:
        return math.inf  # at or beyond the unstable fixed point -sqrt(A/b)
    if abs(y2) < _SERIES:
        return q * (1.0 + y2 / 3.0 + y2 * y2 / 5.0 + y2 * y2 * y2 / 7.0)
    if y2 > 0.0:
        y = math.sqrt(y2)
        return q * math.atanh(y) / y
    y = math.sqrt(-y2)
    return q * math.atan(y) / y


@njit(cache=True, inline="always")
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
        if q >= A and q <= A * (1.0 + _FIXED_POINT_SLACK):
            # on the unstable fixed point -sqrt(A/b_unload) up to rounding (gamma = 0
            # after saturation): the exact solution stays there; do not let a rounding
            # error grow into a blow-up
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


@njit(cache=True)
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


@njit(cache=True)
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
