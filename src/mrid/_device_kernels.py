"""Numba kernels of :mod:`mrid.device`: one step of a table's model at a current, and loops of them.

A device is described by plain arrays so that the step is callable from compiled code:

* ``kind``: which model (:data:`BOUC_WEN`, :data:`DAHL`, :data:`SPENCER`, :data:`BINGHAM`,
  :data:`TANH`);
* ``knots`` (M + 1,) [A] and ``coef`` (P, 4, M): every parameter's current law as a
  piecewise cubic, ``p(I) = ((c0*d + c1)*d + c2)*d + c3`` with ``d = I - knots[k]`` on
  interval k (the end intervals continue outside, which is what ``extrapolate`` means);
* ``vary`` (int array): the parameters whose law is not constant (only those are
  re-evaluated when the current changes);
* ``params`` (P,): the parameters at the last current, model declaration order;
* ``state`` (4,): last displacement [rad or m], last current [A] (NaN: none yet) and up
  to two internal states (Bouc-Wen and Dahl: z; Spencer: y, z);
* ``scratch`` (10,): work space (no allocation per step).

The internal states are advanced by the models' own exact steps
(:mod:`mrid.models.kernels`), so a device at a constant current reproduces
``table.model(I).torque`` (Spencer: its adaptive integrator restarts at every step, so
stepping agrees with one long call to the integrator's tolerance).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .models.kernels import (
    GENERAL_N_TOL,
    SPENCER_TOL,
    bouc_wen_step_z,
    bouc_wen_step_z_general,
    dahl_z_path_into,
    spencer_path_into,
)

BOUC_WEN, DAHL, SPENCER, BINGHAM, TANH = 0, 1, 2, 3, 4


@njit(cache=True)
def law_values_into(params, knots, coef, vary, current, hint=0):
    """Evaluate the varying parameters' piecewise-cubic laws at ``current`` [A] into ``params``.

    ``hint`` is where the interval search starts (the last interval, for a current that
    moves smoothly); the interval found is returned.
    """
    m = coef.shape[2]
    k = min(max(hint, 0), m - 1)
    while k > 0 and current < knots[k]:
        k -= 1
    while k < m - 1 and current >= knots[k + 1]:
        k += 1
    d = current - knots[k]
    for j in vary:
        params[j] = ((coef[j, 0, k] * d + coef[j, 1, k]) * d + coef[j, 2, k]) * d + coef[j, 3, k]
    return k


@njit(cache=True, inline="always")
def _saturation(A, beta, gamma, n):
    """(A/(beta+gamma))**(1/n): the bound on |z| from zero (inf without saturation)."""
    if not beta + gamma > 0.0:
        return math.inf
    return math.sqrt(A / (beta + gamma)) if n == 2.0 else (A / (beta + gamma)) ** (1.0 / n)


@njit(cache=True, inline="always")
def _bouc_wen_z(z, dx, A, beta, gamma, n, sat):
    if n == 2.0:
        zn = bouc_wen_step_z(z, dx, A, beta, gamma)
    else:
        zn = bouc_wen_step_z_general(z, dx, A, beta, gamma, n, GENERAL_N_TOL)
    if gamma >= 0.0:
        bound = max(abs(z), sat)
        zn = min(max(zn, -bound), bound)
    return zn


@njit(cache=True)
def bouc_wen_advance(z, dx, A, beta, gamma, n):
    """Seed Eq. 3 z after a displacement increment dx, as ``BoucWen.torque`` steps it.

    The clamp to ``max(|z|, (A/(beta+gamma))**(1/n))`` is the models' guard against
    rounding near the unstable fixed point (exact for gamma >= 0).
    """
    return _bouc_wen_z(z, dx, A, beta, gamma, n, _saturation(A, beta, gamma, n))


@njit(cache=True)
def bouc_wen_simulate_into(out, state, knots, coef, vary, p, x, v, current):
    """Bouc-Wen along a record, the same steps as :func:`device_step` with the state in registers."""
    xp = state[0]
    last = state[1]
    z = state[2]
    k = 0
    shape_varies = False
    for j in vary:
        shape_varies = shape_varies or j >= 2
    sat = _saturation(p[2], p[3], p[4], p[5])
    for i in range(x.shape[0]):
        cur = current[i]
        if cur != last:
            k = law_values_into(p, knots, coef, vary, cur, k)
            if shape_varies:
                sat = _saturation(p[2], p[3], p[4], p[5])
            last = cur
        z = _bouc_wen_z(z, x[i] - xp, p[2], p[3], p[4], p[5], sat)
        xp = x[i]
        out[i] = p[1] * v[i] + p[0] * z + p[6]  # c v + alpha z + f0
    state[0] = xp
    state[1] = last
    state[2] = z


@njit(cache=True)
def _spencer_step(state, scratch, p, x, v, dt):
    if dt > 0.0:
        scratch[0] = 0.0
        scratch[1] = dt
        scratch[2] = state[0]
        scratch[3] = x
        scratch[4] = v
        scratch[5] = v
        spencer_path_into(scratch[6:8], scratch[0:2], scratch[2:4], scratch[4:6], p[0], p[1], p[2],
                          p[3], p[4], p[5], p[6], p[7], p[8], p[9], state[2], state[3],
                          SPENCER_TOL, scratch[8:10])
        state[2] = scratch[8]
        state[3] = scratch[9]
    ydot = (p[0] * state[3] + p[1] * v + p[3] * (x - state[2])) / (p[1] + p[2])
    return p[2] * ydot + p[4] * (x - p[5])


@njit(cache=True)
def device_step(kind, state, scratch, knots, coef, vary, params, x, v, current, dt):
    """Move from ``state[0]`` to displacement ``x`` over ``dt`` [s] at ``current`` [A].

    Returns the load at the end of the step [N*m or N] (``v`` is the velocity there
    [rad/s or m/s]) and updates ``state`` in place.  No checks: the current must be
    inside the law's range (or clamped by the caller) and ``dt >= 0``.
    """
    return _step(kind, state, scratch, knots, coef, vary, params, x, v, current, dt)


@njit(cache=True, inline="always")
def _step(kind, state, scratch, knots, coef, vary, params, x, v, current, dt):
    # inlined into the loops below: a call with array arguments costs reference counting
    if current != state[1]:
        law_values_into(params, knots, coef, vary, current)
        state[1] = current
    p = params
    if kind == BOUC_WEN:
        z = bouc_wen_advance(state[2], x - state[0], p[2], p[3], p[4], p[5])
        state[2] = z
        out = p[1] * v + p[0] * z + p[6]  # c v + alpha z + f0
    elif kind == DAHL:
        scratch[0] = state[0]
        scratch[1] = x
        dahl_z_path_into(scratch[2:4], scratch[0:2], p[4], state[2])
        state[2] = scratch[3]
        out = p[2] * state[2] + (p[0] * x + p[1] * v + p[3])
    elif kind == SPENCER:
        out = _spencer_step(state, scratch, p, x, v, dt)
    elif kind == BINGHAM:
        if p[3] > 0.0:
            s = math.tanh(v / p[3])
        else:
            s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        out = p[0] * s + p[1] * v + p[2]
    else:
        sx = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
        out = p[0] * v + p[1] * x + p[2] * math.tanh(p[3] * v + p[4] * sx) + p[5]
    state[0] = x
    return out


@njit(cache=True)
def simulate_into(out, kind, state, scratch, knots, coef, vary, params, t, x, v, current):
    """``out[i]`` = the load after stepping sample i (sample 0 with dt = 0)."""
    for i in range(x.shape[0]):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        out[i] = _step(kind, state, scratch, knots, coef, vary, params, x[i], v[i], current[i], dt)


@njit(cache=True)
def spencer_simulate_into(out, state, knots, coef, vary, p, t, x, v, current):
    """Spencer's force along a record, one integrator call per run of equal current.

    At a constant current this is one call, the same as ``Spencer.torque``.
    """
    n = x.shape[0]
    i = 0
    while i < n:
        k = i
        while k + 1 < n and current[k + 1] == current[i]:
            k += 1
        law_values_into(p, knots, coef, vary, current[i])
        s = i - 1 if i > 0 else 0
        keep = out[s]
        spencer_path_into(out[s:k + 1], t[s:k + 1], x[s:k + 1], v[s:k + 1], p[0], p[1], p[2],
                          p[3], p[4], p[5], p[6], p[7], p[8], p[9], state[2], state[3],
                          SPENCER_TOL, state[2:4])
        if i > 0:
            out[s] = keep
        i = k + 1
    state[0] = x[n - 1]
    state[1] = current[n - 1]


@njit(cache=True)
def trial_loads_into(out, currents, kind, state, scratch, knots, coef, vary, params, x, v, dt):
    """The load the next step would give at each trial current, without changing the state."""
    for j in range(currents.shape[0]):
        st = state.copy()
        out[j] = device_step(kind, st, scratch.copy(), knots, coef, vary, params.copy(), x, v,
                             currents[j], dt)


@njit(cache=True)
def coil_lag_into(out, t, command, tau, initial):
    """First-order coil: the command held over each interval, exact (as the validator's)."""
    cur = initial
    out[0] = cur
    for i in range(1, t.shape[0]):
        cur += (command[i - 1] - cur) * (-math.expm1(-(t[i] - t[i - 1]) / tau))
        out[i] = cur


@njit(cache=True)
def first_bad_sample(t, x, v):
    """Index of the first sample with a non-finite value or a time not after the last; -1 if none."""
    for i in range(x.shape[0]):
        if not (math.isfinite(t[i]) and math.isfinite(x[i]) and math.isfinite(v[i])):
            return i
        if i > 0 and not t[i] > t[i - 1]:
            return i
    return -1


@njit(cache=True, inline="always")
def _cubic(c0, c1, c2, c3, d):
    return ((c0 * d + c1) * d + c2) * d + c3


@njit(cache=True)
def linear_in_laws_current_for(knots, coef, ja, jb, jc, wa, wb, wc, load, lo, hi, last):
    """The current in [lo, hi] where ``wa*p_ja(I) + wb*p_jb(I) + wc*p_jc(I) = load``, exactly.

    On each interval of the laws the left side is a cubic in I; it is split at its
    stationary points into monotone pieces and every sign change is bisected to
    rounding.  Of several roots the one nearest ``last`` [A] is returned; with none,
    the candidate (piece end) whose value is nearest ``load``.
    """
    m = coef.shape[2]
    pts = np.empty(4)
    root, root_dist = math.nan, math.inf
    near, near_err = lo, math.inf
    for k in range(m):
        a = max(knots[k] if k > 0 else -math.inf, lo)
        b = min(knots[k + 1] if k < m - 1 else math.inf, hi)
        if a > b:
            continue
        x0 = knots[k]
        c0 = wa * coef[ja, 0, k] + wb * coef[jb, 0, k] + wc * coef[jc, 0, k]
        c1 = wa * coef[ja, 1, k] + wb * coef[jb, 1, k] + wc * coef[jc, 1, k]
        c2 = wa * coef[ja, 2, k] + wb * coef[jb, 2, k] + wc * coef[jc, 2, k]
        c3 = wa * coef[ja, 3, k] + wb * coef[jb, 3, k] + wc * coef[jc, 3, k] - load
        # stationary points of the cubic: 3 c0 d^2 + 2 c1 d + c2 = 0
        npts = 0
        pts[npts] = a
        npts += 1
        qa, qb, qc = 3.0 * c0, 2.0 * c1, c2
        if qa != 0.0:
            disc = qb * qb - 4.0 * qa * qc
            if disc > 0.0:
                s = math.sqrt(disc)
                r1 = x0 + (-qb - s) / (2.0 * qa)
                r2 = x0 + (-qb + s) / (2.0 * qa)
                for r in (min(r1, r2), max(r1, r2)):
                    if a < r < b:
                        pts[npts] = r
                        npts += 1
        elif qb != 0.0:
            r = x0 - qc / qb
            if a < r < b:
                pts[npts] = r
                npts += 1
        pts[npts] = b
        npts += 1
        for j in range(npts - 1):
            p, q = pts[j], pts[j + 1]
            gp = _cubic(c0, c1, c2, c3, p - x0)
            gq = _cubic(c0, c1, c2, c3, q - x0)
            for cand, g in ((p, gp), (q, gq)):
                if abs(g) < near_err:
                    near, near_err = cand, abs(g)
            r = math.nan
            if gp == 0.0:
                r = p
            elif gq == 0.0:
                r = q
            elif gp * gq < 0.0:
                lo_, hi_, glo = p, q, gp
                for _ in range(200):
                    mid = 0.5 * (lo_ + hi_)
                    if mid <= lo_ or mid >= hi_:
                        break
                    gm = _cubic(c0, c1, c2, c3, mid - x0)
                    if (gm < 0.0) == (glo < 0.0):
                        lo_, glo = mid, gm
                    else:
                        hi_ = mid
                r = 0.5 * (lo_ + hi_)
            if r == r and abs(r - last) < root_dist:
                root, root_dist = r, abs(r - last)
    return root if root == root else near
