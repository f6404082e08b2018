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

**Sensitivities** (:func:`spencer_sensitivity_path_into`): the derivatives of the
output with respect to the parameters are those of the discrete solution, obtained
by differentiating each accepted Rosenbrock step (stages, Jacobian and all) with the
step sizes held at the values the error control chose ("internal differentiation";
for a Rosenbrock method with the exact Jacobian this is the same as applying the
method to the tangent-linear system).  The second derivatives this needs are the
directional derivatives of the Jacobian, written out below (``_jac_tangent``).

**Step-size floor**: a step that fails the error test at the floor ``1e-14 * T`` is
accepted anyway (the model cannot be integrated more finely); the kernels count
such steps and the caller warns.
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit

from ._stepping import step_cfunc

#: parameter order of the sensitivity kernels' ``wrt`` indices
SENSITIVITY_PARAMETERS = ("alpha", "c0", "c1", "k0", "A", "beta", "gamma", "n")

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


@njit(cache=True, inline="always")
def _powers(z: float, n: float) -> tuple[float, float, float]:
    """|z|**n, |z|**(n-1), |z|**(n-2) (0 where the power of 0 is 0)."""
    a = abs(z)
    if n == 2.0:
        return a * a, a, 1.0
    if a == 0.0:
        return 0.0, (1.0 if n == 1.0 else 0.0), 0.0
    zn = a**n
    return zn, zn / a, zn / (a * a)


@njit(cache=True, inline="always")
def _point(x: float, y: float, z: float, v: float, alpha: float, c0: float, C: float,
           k0: float, A: float, beta: float, gamma: float, n: float):
    """Direction-independent quantities at (x, y, z) for :func:`_tangent`."""
    ydot = (alpha * z + c0 * v + k0 * (x - y)) / C
    r = v - ydot
    zn, zn1, zn2 = _powers(z, n)
    sz = 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
    sr = 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)
    lz = math.log(abs(z)) if z != 0.0 else 0.0
    return ydot, r, zn, zn1, zn2, sz, sr, lz


@njit(cache=True, inline="always")
def _tangent(pt, x: float, y: float, z: float, dy: float, dz: float, dp: np.ndarray, v: float,
             alpha: float, c0: float, C: float, k0: float, A: float, beta: float,
             gamma: float, n: float):
    """Directional derivatives at (x, y, z) along the state tangent (dy, dz) and the
    parameter direction ``dp`` (SENSITIVITY_PARAMETERS order) of ydot, zdot and of the
    Jacobian entries jyx, jyz, jzx, jzy, jzz of the step (jyy = -jyx); ``pt`` is
    :func:`_point` at (x, y, z)."""
    ydot, r, zn, zn1, zn2, sz, sr, lz = pt
    da, dc0, dc1, dk0, dA, db, dg, dn = dp[0], dp[1], dp[2], dp[3], dp[4], dp[5], dp[6], dp[7]
    dC = dc0 + dc1
    dydot = (da * z + alpha * dz + dc0 * v + dk0 * (x - y) - k0 * dy - ydot * dC) / C
    dr = -dydot
    dzn = zn * dn * lz + n * zn1 * sz * dz
    dzn1 = zn1 * dn * lz + (n - 1.0) * zn2 * sz * dz
    ar = abs(r)
    dar = sr * dr
    dzdot = (dr * (A - beta * zn) + r * (dA - db * zn - beta * dzn)
             - dg * ar * z * zn1 - gamma * dar * z * zn1 - gamma * ar * (dz * zn1 + z * dzn1))
    jyx = k0 / C
    jyz = alpha / C
    djyx = (dk0 - jyx * dC) / C
    djyz = (da - jyz * dC) / C
    dG_dr = A - beta * zn - gamma * sr * z * zn1
    ddG_dr = dA - db * zn - beta * dzn - dg * sr * z * zn1 - gamma * sr * (dz * zn1 + z * dzn1)
    q = r * beta * sz + gamma * ar
    dq = dr * beta * sz + r * db * sz + dg * ar + gamma * dar
    ddG_dz = -dq * n * zn1 - q * (dn * zn1 + n * dzn1)
    djzx = -ddG_dr * jyx - dG_dr * djyx
    djzy = ddG_dr * jyx + dG_dr * djyx  # jzy = -dG_dr * jyy = dG_dr * jyx
    djzz = ddG_dz - ddG_dr * jyz - dG_dr * djyz
    return dydot, dzdot, djyx, djyz, djzx, djzy, djzz


@njit(cache=True, inline="always")
def _trial(xx, y, z, v, h, alpha, c0, C, k0, A, beta, gamma, n):
    """One Rosenbrock trial step of length h from (xx, y, z): the new (y, z), the embedded
    error estimate and the stage values the tangent of the step needs."""
    ig = 1.0 / C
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
    x2, y2, z2 = xx + _A21 * gx1, y + _A21 * gy1, z + _A21 * gz1
    fy, fz = _rhs(x2, y2, z2, v, alpha, c0, C, k0, A, beta, gamma, n)
    gx2 = (v + _C21 * gx1 / h) / d
    b1 = fy + _C21 * gy1 / h + jyx * gx2
    b2 = fz + _C21 * gz1 / h + jzx * gx2
    gy2 = (b1 * w22 - w12 * b2) / det
    gz2 = (w11 * b2 - w21 * b1) / det
    # stage 3
    x3 = xx + _A31 * gx1 + _A32 * gx2
    y3 = y + _A31 * gy1 + _A32 * gy2
    z3 = z + _A31 * gz1 + _A32 * gz2
    fy, fz = _rhs(x3, y3, z3, v, alpha, c0, C, k0, A, beta, gamma, n)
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
    return (yn, zn_, ey, ez, x2, y2, z2, x3, y3, z3, gx1, gx2, gx3, gx4, gy1, gz1, gy2, gz2, gy3, gz3,
            gy4, gz4, w11, w12, w21, w22, det)


@njit(cache=True, nogil=True)
def spencer_path_into(
    out: np.ndarray, t: np.ndarray, x: np.ndarray, v_out: np.ndarray,
    alpha: float, c0: float, c1: float, k0: float, k1: float, x0: float,
    A: float, beta: float, gamma: float, n: float, y0: float, z0: float,
    tol: float, state_out: np.ndarray,
) -> int:
    """Force c1*ydot + k1*(x - x0) at every sample into ``out``; return the step count.

    ``v_out`` is the velocity used in the output's ydot at each sample (the
    state integration uses the piecewise-constant ``dx/dt`` of each interval).
    ``state_out`` (length 2, or 3 to also receive the number of steps accepted at
    the step-size floor) receives the final (y, z).  ``tol`` is the relative
    tolerance; absolute tolerances are ``tol`` times the displacement scale (y) and
    the saturation value (A/(beta+gamma))**(1/n) (z).
    """
    wrt = np.empty(0, dtype=np.int64)
    dout = np.empty((out.shape[0], 0))
    return _spencer_core(out, t, x, v_out, alpha, c0, c1, k0, k1, x0, A, beta, gamma, n,
                         y0, z0, tol, state_out, wrt, dout)


@njit(cache=True, nogil=True)
def spencer_sensitivity_path_into(
    out: np.ndarray, t: np.ndarray, x: np.ndarray, v_out: np.ndarray,
    alpha: float, c0: float, c1: float, k0: float, k1: float, x0: float,
    A: float, beta: float, gamma: float, n: float, y0: float, z0: float,
    tol: float, state_out: np.ndarray, wrt: np.ndarray, dout: np.ndarray,
) -> int:
    """As :func:`spencer_path_into`, and ``dout[:, j]`` = d out / d parameter ``wrt[j]``.

    ``wrt`` holds indices into :data:`SENSITIVITY_PARAMETERS`; ``dout`` is [N, len(wrt)].
    The derivative with respect to ``k1`` and ``x0`` (output only) is left to the caller.
    """
    return _spencer_core(out, t, x, v_out, alpha, c0, c1, k0, k1, x0, A, beta, gamma, n,
                         y0, z0, tol, state_out, wrt, dout)


@njit(cache=True, inline="always")
def _output(i, out, dout, S, dp_all, x, v_out, y, z, alpha, c0, c1, C, k0, k1, x0):
    """Force at sample i and its sensitivities (y, z tangents in S)."""
    ydot_i = (alpha * z + c0 * v_out[i] + k0 * (x[i] - y)) / C
    out[i] = c1 * ydot_i + k1 * (x[i] - x0)
    for j in range(S.shape[0]):
        dp = dp_all[j]
        dC = dp[1] + dp[2]
        dyd = (dp[0] * z + alpha * S[j, 1] + dp[1] * v_out[i] + dp[3] * (x[i] - y)
               - k0 * S[j, 0] - ydot_i * dC) / C
        dout[i, j] = dp[2] * ydot_i + c1 * dyd


@njit(cache=True, nogil=True)
def _spencer_core(out, t, x, v_out, alpha, c0, c1, k0, k1, x0, A, beta, gamma, n, y0, z0,
                  tol, state_out, wrt, dout):
    m = x.shape[0]
    C = c0 + c1
    K = wrt.shape[0]
    dp_all = np.zeros((K, 8))
    for j in range(K):
        dp_all[j, wrt[j]] = 1.0
    S = np.zeros((K, 2))  # d(y, z)/d parameter wrt[j]; y0, z0 do not depend on them
    xs = 0.0
    for i in range(m):
        xs = max(xs, abs(x[i]))
    atol_y = tol * max(xs, 1e-12)
    atol_z = tol * (A / (beta + gamma)) ** (1.0 / n) if beta + gamma > 0.0 else tol
    y = y0
    z = z0
    steps = 0
    floor_steps = 0
    h = 0.0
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
                (yn, zn_, ey, ez, x2, y2, z2, x3, y3, z3, gx1, gx2, gx3, gx4, gy1, gz1, gy2, gz2, gy3,
                 gz3, gy4, gz4, w11, w12, w21, w22, det) = _trial(xx, y, z, v, h, alpha, c0, C, k0, A, beta,
                                                                  gamma, n)
                sy = atol_y + tol * max(abs(y), abs(yn))
                szc = atol_z + tol * max(abs(z), abs(zn_))
                err = max(abs(ey) / sy, abs(ez) / szc)
                steps += 1
                if err <= 1.0 or h <= 1e-14 * T:
                    if err > 1.0:
                        floor_steps += 1
                    if K:
                        _step_tangent(S, dp_all, xx, y, z, x2, y2, z2, x3, y3, z3, gx1, gx2,
                                      gx3, gx4, gy1, gz1, gy2, gz2, gy3, gz3, gy4, gz4, h,
                                      w11, w12, w21, w22, det, v, alpha, c0, C, k0, A, beta,
                                      gamma, n)
                    tau += h
                    y = yn
                    z = zn_
                    fac = 4.0 if err < 1e-8 else min(4.0, 0.9 * err**-0.25)
                    h *= fac
                else:
                    h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
                if not (math.isfinite(y) and math.isfinite(z)):
                    out[i:] = math.nan
                    dout[i:, :] = math.nan
                    state_out[0] = y
                    state_out[1] = z
                    if state_out.shape[0] > 2:
                        state_out[2] = floor_steps
                    return steps
        _output(i, out, dout, S, dp_all, x, v_out, y, z, alpha, c0, c1, C, k0, k1, x0)
    state_out[0] = y
    state_out[1] = z
    if state_out.shape[0] > 2:
        state_out[2] = floor_steps
    return steps


@njit(cache=True, inline="always")
def _solve2(b1, b2, w11, w12, w21, w22, det):
    return (b1 * w22 - w12 * b2) / det, (w11 * b2 - w21 * b1) / det


@njit(cache=True, nogil=True)
def _step_tangent(S, dp_all, xx, y, z, x2, y2, z2, x3, y3, z3, gx1, gx2, gx3, gx4,
                  gy1, gz1, gy2, gz2, gy3, gz3, gy4, gz4, h, w11, w12, w21, w22, det,
                  v, alpha, c0, C, k0, A, beta, gamma, n):
    """Advance every tangent S[j] over one accepted step: the derivative of every stage.

    With W = I/(gam h) - J and stage equations W g_i = b_i, the derivative is
    W dg_i = db_i + dJ_yz g_i, where db_i holds the derivatives of the stage function
    values (along the stage tangents), of the c_ij g_j / h terms and of J_x gx_i.
    """
    p1 = _point(xx, y, z, v, alpha, c0, C, k0, A, beta, gamma, n)
    p2 = _point(x2, y2, z2, v, alpha, c0, C, k0, A, beta, gamma, n)
    p3 = _point(x3, y3, z3, v, alpha, c0, C, k0, A, beta, gamma, n)
    for j in range(S.shape[0]):
        dp = dp_all[j]
        sy, sz = S[j, 0], S[j, 1]
        # tangents of f and J at the step start
        f1y, f1z, djyx, djyz, djzx, djzy, djzz = _tangent(p1, xx, y, z, sy, sz, dp, v, alpha,
                                                          c0, C, k0, A, beta, gamma, n)
        djyy = -djyx
        # stage 1
        b1 = f1y + djyx * gx1 + djyy * gy1 + djyz * gz1
        b2 = f1z + djzx * gx1 + djzy * gy1 + djzz * gz1
        dy1, dz1 = _solve2(b1, b2, w11, w12, w21, w22, det)
        # stage 2
        f2y, f2z, _, _, _, _, _ = _tangent(p2, x2, y2, z2, sy + _A21 * dy1, sz + _A21 * dz1,
                                           dp, v, alpha, c0, C, k0, A, beta, gamma, n)
        b1 = f2y + _C21 * dy1 / h + djyx * gx2 + djyy * gy2 + djyz * gz2
        b2 = f2z + _C21 * dz1 / h + djzx * gx2 + djzy * gy2 + djzz * gz2
        dy2, dz2 = _solve2(b1, b2, w11, w12, w21, w22, det)
        # stage 3
        f3y, f3z, _, _, _, _, _ = _tangent(p3, x3, y3, z3, sy + _A31 * dy1 + _A32 * dy2,
                                           sz + _A31 * dz1 + _A32 * dz2, dp, v, alpha, c0,
                                           C, k0, A, beta, gamma, n)
        b1 = f3y + (_C31 * dy1 + _C32 * dy2) / h + djyx * gx3 + djyy * gy3 + djyz * gz3
        b2 = f3z + (_C31 * dz1 + _C32 * dz2) / h + djzx * gx3 + djzy * gy3 + djzz * gz3
        dy3, dz3 = _solve2(b1, b2, w11, w12, w21, w22, det)
        # stage 4
        b1 = (f3y + (_C41 * dy1 + _C42 * dy2 + _C43 * dy3) / h + djyx * gx4 + djyy * gy4
              + djyz * gz4)
        b2 = (f3z + (_C41 * dz1 + _C42 * dz2 + _C43 * dz3) / h + djzx * gx4 + djzy * gy4
              + djzz * gz4)
        dy4, dz4 = _solve2(b1, b2, w11, w12, w21, w22, det)
        S[j, 0] = sy + _B1 * dy1 + _B2 * dy2 + _B3 * dy3 + _B4 * dy4
        S[j, 1] = sz + _B1 * dz1 + _B2 * dz2 + _B3 * dz3 + _B4 * dz4


@njit(cache=True)
def spencer_interval(y, z, h, xa, xb, T, alpha, c0, c1, k0, A, beta, gamma, n, tol, xs):
    """(y, z) after one sampling interval of length T [s] from displacement xa to xb (linear).

    The adaptive Rosenbrock steps of :func:`spencer_path_into` on one interval: ``h`` is
    the step size to try first (the last accepted one, carried between intervals as the
    path kernel does; 0 or more than T: T), ``xs`` the displacement scale of the
    absolute tolerance of y [m].  Returns (y, z, h, steps, steps at the floor).
    """
    C = c0 + c1
    v = (xb - xa) / T
    atol_y = tol * max(xs, 1e-12)
    atol_z = tol * (A / (beta + gamma)) ** (1.0 / n) if beta + gamma > 0.0 else tol
    tau = 0.0
    steps = 0
    floor_steps = 0
    if h <= 0.0 or h > T:
        h = T
    while tau < T:
        if tau + h >= T * (1.0 - 1e-12):
            h = T - tau
        (yn, zn_, ey, ez, x2, y2, z2, x3, y3, z3, gx1, gx2, gx3, gx4, gy1, gz1, gy2, gz2, gy3,
         gz3, gy4, gz4, w11, w12, w21, w22, det) = _trial(xa + v * tau, y, z, v, h, alpha, c0, C, k0, A,
                                                          beta, gamma, n)
        sy = atol_y + tol * max(abs(y), abs(yn))
        szc = atol_z + tol * max(abs(z), abs(zn_))
        err = max(abs(ey) / sy, abs(ez) / szc)
        steps += 1
        if err <= 1.0 or h <= 1e-14 * T:
            if err > 1.0:
                floor_steps += 1
            tau += h
            y = yn
            z = zn_
            h *= 4.0 if err < 1e-8 else min(4.0, 0.9 * err**-0.25)
        else:
            h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
        if not (math.isfinite(y) and math.isfinite(z)):
            return math.nan, math.nan, h, steps, floor_steps
    return y, z, h, steps, floor_steps


# Spencer.step_parameters = ("alpha", "c0", "c1", "k0", "k1", "x0", "A", "beta", "gamma", "n");
# state (y, z, h, tol): h is the integrator's last step size [s] (0: none yet), tol its tolerance
def _step(sp, qs, qo, x_prev, x, v, dt):
    s = carray(sp, 4)
    p = carray(qs, 10)
    q = carray(qo, 10)
    if dt > 0.0:
        y, z, h, _, _ = spencer_interval(s[0], s[1], s[2], x_prev, x, dt, p[0], p[1], p[2], p[3], p[6],
                                         p[7], p[8], p[9], s[3], max(abs(x), abs(x_prev), 1e-3))
        s[0] = y
        s[1] = z
        s[2] = h
    ydot = (q[0] * s[1] + q[1] * v + q[3] * (x - s[0])) / (q[1] + q[2])
    return q[2] * ydot + q[4] * (x - q[5])


spencer_step = step_cfunc(_step)
