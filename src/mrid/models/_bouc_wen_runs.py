"""The exact n = 2 Bouc-Wen path with numpy: one closed form per monotone run.

Same equation and the same exact solution as :mod:`._bouc_wen_kernels` (read its
docstring first).  Along a run of the displacement in one direction, ``w = sign*z``
obeys ``dw/dxi = A - b(w)*w**2`` with ``xi`` the distance travelled since the run
began, and the solution from the run's first value ``w0`` is closed-form in ``xi``:

    w0 >= 0:  w = (w0 + A*f_L(xi)) / (1 + b_L*w0*f_L(xi))
    w0 < 0:   the same with b_U until xi* (where w reaches 0), then A*f_L(xi - xi*)

The numba kernel composes this map sample by sample; a composition of exact
solutions is the exact solution, so both evaluate the same function of the path and
agree to rounding (tests: 1e-12 of the saturation value).  Here only the value at
each reversal is computed in sequence (one scalar step per run); every sample of a
run then follows from its run's start in one vectorised expression.

Why a second implementation: a whole-path evaluation (a fit, ``BoucWen.torque``)
then needs no compiler.  numba's import and the first load of a cached kernel took
0.8 s of a 1.5 s ``mrid fit``; without them the first run on a new machine is as
fast as any later one (issue 12).  Kernels stepped sample by sample (the device, the
arm validator, the tangents of the exact Jacobian) stay in numba.

One case is left to the stepped kernel: a run that starts beyond the unstable fixed
point ``-sqrt(A/b_U)`` (possible only with gamma < 0) diverges, and what a stepped
kernel returns there depends on its steps; :func:`z_path` then returns None.
"""

from __future__ import annotations

import math

import numpy as np

#: relative tolerance of the general-n integrator (per piece, on transformed variables); here, below
#: both the model and its compiled step, which read it
GENERAL_N_TOL = 1e-12

# shared with the numba kernel, which compiles _gain and _distance_to_zero from here
_SERIES = 1e-4  # |k^2 h^2| below which the series of tanh(x)/x is used
_FIXED_POINT_SLACK = 1e-9  # relative band of b*w^2 - A treated as the unstable fixed point


def _gain(k2: float, h: float) -> float:
    """tanh(k h)/k for k2 = k^2 > 0, tan(|k| h)/|k| for k2 < 0, h for k2 = 0 (scalar)."""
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


def _gains(k2: float, h: np.ndarray) -> np.ndarray:
    """:func:`_gain` over an array of path lengths h >= 0."""
    if k2 == 0.0:
        return h.copy()
    if k2 > 0.0:
        k = math.sqrt(k2)
        e = np.expm1(-2.0 * k * h)
        f = -e / ((2.0 + e) * k)
    else:
        k = math.sqrt(-k2)
        f = np.tan(k * h) / k
    x2 = k2 * h * h
    small = np.abs(x2) < _SERIES
    if small.any():
        s, hs = x2[small], h[small]
        f[small] = hs * (1.0 - s / 3.0 + 2.0 * s * s / 15.0 - 17.0 * s * s * s / 315.0)
    return f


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


def monotone_runs(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first sample, direction) of each monotone run of the path x.

    Run r starts at sample ``start[r]`` and holds the samples after it up to
    ``start[r + 1]`` (the last one: up to the end).  A step of zero length joins the
    run before it; samples before the first move keep the initial state.
    """
    dx = x[1:] - x[:-1]
    moving = np.flatnonzero(dx)
    if moving.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    sign = np.sign(dx[moving])
    first = np.concatenate(([0], np.flatnonzero(sign[1:] != sign[:-1]) + 1))
    return moving[first], sign[first]


def z_path(x: np.ndarray, A: float, beta: float, gamma: float, z0: float) -> np.ndarray | None:
    """z [rad] at every sample of the path x [rad] (z[0] = z0); None where a run diverges.

    Conditions as :func:`._bouc_wen_kernels.z_path_into` (A > 0, beta + gamma >= 0,
    z0 inside the unstable fixed point); the caller checks them.
    """
    out = PathPlan([x]).z(A, beta, gamma, float(z0))
    return None if out is None else out[0]


class PathPlan:
    """What the paths alone decide: their runs, and each sample's run and distance into it.

    Built once for a fit's records (:meth:`BoucWen.design_records` keeps it in the
    fit's cache) and evaluated at every parameter set by :meth:`z`.
    """

    def __init__(self, paths: list[np.ndarray]):
        sizes = [p.shape[0] for p in paths]
        self.offsets = np.concatenate(([0], np.cumsum(sizes))).astype(np.intp)
        x = paths[0] if len(paths) == 1 else np.concatenate(paths)
        self.n = x.shape[0]
        runs = [monotone_runs(p) for p in paths]
        start = np.concatenate([st + o for (st, _), o in zip(runs, self.offsets, strict=False)])
        self.n_runs = start.size
        if start.size == 0:
            return
        sign = np.concatenate([sg for _, sg in runs])
        # each run ends where the next run of its record starts, the last at the record's end
        ends = np.concatenate([np.append(st[1:], n - 1)[:st.size] + o
                               for (st, _), n, o in zip(runs, sizes, self.offsets, strict=False)])
        first_run = np.cumsum([0] + [st.size for st, _ in runs[:-1]])
        restart = np.zeros(start.size, dtype=bool)
        restart[first_run[first_run < start.size]] = True  # a record's first run: z from z0 again
        counts = ends - start
        self.run_of = np.repeat(np.arange(start.size), counts)
        # the samples after each run's first: start + 1 ... end
        self.idx = np.arange(self.run_of.size) + np.repeat(start + 1 - (np.cumsum(counts) - counts), counts)
        self.sign_of = sign[self.run_of]
        self.xi = self.sign_of * (x[self.idx] - x[start][self.run_of])
        # the sequential part takes Python floats
        self.sign, self.length = sign.tolist(), (sign * (x[ends] - x[start])).tolist()
        self.restart = restart.tolist()

    def z(self, A: float, beta: float, gamma: float, z0: float) -> list[np.ndarray] | None:
        """z along every path, or None when a run would diverge."""
        out = np.full(self.n, z0)
        split = [out[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:], strict=True)]
        if self.n_runs == 0:
            return split
        b_load, b_unload = beta + gamma, beta - gamma
        # |z| <= max(|z0|, sqrt(A/b_load)) holds exactly for gamma >= 0; the kernel clamps to it
        bound = max(abs(z0), math.sqrt(A / b_load)) if (b_load > 0.0 and gamma >= 0.0) else math.inf
        found = _run_starts(self.sign, self.length, self.restart, z0, A, b_load, b_unload, bound)
        if found is None:
            return None
        w_start, load_from, fixed = found
        run_of, xi = self.run_of, self.xi
        w0 = w_start[run_of]
        h = xi - load_from[run_of]
        w = np.empty_like(xi)
        load = h >= 0.0  # on the loading branch: from w0 (>= 0), or from 0 after the crossing
        base = np.maximum(w0[load], 0.0)
        f = _gains(A * b_load, h[load])
        w[load] = (base + A * f) / (1.0 + b_load * base * f)
        unload = ~load
        if fixed.any():
            on_fixed = fixed[run_of]
            w[on_fixed] = -math.sqrt(A / b_unload)
            unload &= ~on_fixed
        if unload.any():
            wu = w0[unload]
            f = _gains(A * b_unload, xi[unload])
            w[unload] = (wu + A * f) / (1.0 + b_unload * wu * f)
        if math.isfinite(bound):
            np.clip(w, -bound, bound, out=w)
        out[self.idx] = self.sign_of * w
        return split


def _run_starts(sign: list, length: list, restart: list, z0: float, A: float, b_load: float,
                b_unload: float, bound: float):
    """The sequential part: w at each run's start, where its loading branch starts, fixed runs.

    ``restart[r]``: run r is its record's first (z starts again from z0).

    ``load_from[r]`` is the distance into run r at which w is (back) on the loading
    branch: 0 when the run starts there, the crossing xi* when it starts unloading,
    inf when it never gets there (it stays on the unloading side, or on the fixed point).
    """
    R = len(sign)
    w_start, load_from, fixed = np.empty(R), np.zeros(R), np.zeros(R, dtype=bool)
    k2_load, k2_unload = A * b_load, A * b_unload
    z = z0
    for r in range(R):
        s, L = sign[r], length[r]
        if restart[r]:
            z = z0  # a record's first run
        w = s * z
        w_start[r] = w
        if w >= 0.0:
            f = _gain(k2_load, L)
            w = (w + A * f) / (1.0 + b_load * w * f)
        elif b_unload > 0.0 and b_unload * w * w >= A * (1.0 - _FIXED_POINT_SLACK):
            if b_unload * w * w > A * (1.0 + _FIXED_POINT_SLACK):
                return None  # beyond the unstable fixed point: diverges
            # on it up to rounding: stays there (the numba kernel's convention)
            fixed[r], load_from[r] = True, math.inf
            w = -math.sqrt(A / b_unload)
        else:
            xs = _distance_to_zero(w, A, b_unload)
            load_from[r] = xs
            if xs >= L:
                f = _gain(k2_unload, L)
                w = (w + A * f) / (1.0 + b_unload * w * f)
            else:
                w = A * _gain(k2_load, L - xs)
        z = s * min(max(w, -bound), bound)
    return w_start, load_from, fixed


# -- many parameter sets at once (the fit's start grid) ------------------------------------
#: samples x parameter sets evaluated in one block of z_paths (bounds its temporaries)
BLOCK_ELEMENTS = 1 << 20


def z_paths(x: np.ndarray, A: np.ndarray, beta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """z [rad] along one path x [rad] for K parameter sets at once, from z0 = 0: shape (K, N).

    The same closed form as :func:`z_path`, vectorised over the sets as well (a fit's
    start grid evaluates about a hundred of them).  A set whose path has a run that
    would diverge (see the module docstring) gets a row of NaN.
    """
    A, beta, gamma = (np.asarray(a, dtype=float).ravel() for a in (A, beta, gamma))
    n = x.shape[0]
    out = np.zeros((A.size, n))
    plan = PathPlan([x])
    if plan.n_runs == 0 or A.size == 0:
        return out
    sign, length = np.array(plan.sign), np.array(plan.length)
    step = max(1, BLOCK_ELEMENTS // max(n, 1))
    for a in range(0, A.size, step):
        s = slice(a, a + step)
        out[s, plan.idx] = _block(plan.xi, plan.run_of, sign, length, A[s, None], beta[s, None], gamma[s, None])
    return out


def _block(xi, run_of, sign, length, A, beta, gamma):  # noqa: ANN001, ANN202
    """z after the first move for a block of sets (columns (K, 1) of parameters)."""
    b_load, b_unload = beta + gamma, beta - gamma
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bound = np.where((b_load > 0.0) & (gamma >= 0.0), np.sqrt(A / b_load), np.inf)
        w_start, load_from, fixed, bad = _run_starts_many(sign, length, A, b_load, b_unload, bound)
        w0, lf = w_start[:, run_of], load_from[:, run_of]
        h = xi - lf
        load = h >= 0.0
        base = np.maximum(w0, 0.0)
        f = _gains_many(A * b_load, np.where(load, h, 0.0))
        w_load = (base + A * f) / (1.0 + b_load * base * f)
        f = _gains_many(A * b_unload, np.where(load, 0.0, xi))
        w_unload = (w0 + A * f) / (1.0 + b_unload * w0 * f)
        w = np.where(load, w_load, w_unload)
        w = np.where(fixed[:, run_of], -np.sqrt(A / b_unload), w)
    w = np.clip(w, -bound, bound)
    z = sign[run_of] * w
    z[bad] = np.nan
    return z


def _gains_many(k2: np.ndarray, h: np.ndarray) -> np.ndarray:
    """:func:`_gain` elementwise; k2 has one value per row of h ((K,) with h (K,), or (K, 1)
    with h (K, N)), so each row takes one transcendental (expm1, or tan when k2 < 0)."""
    k2 = np.broadcast_to(k2, h.shape[:1] + (1,) * (h.ndim - 1))
    k = np.sqrt(np.abs(k2))
    f = np.empty_like(h)
    pos = k2.reshape(-1) > 0.0
    if pos.any():
        kp, hp = k[pos], h[pos]
        e = np.expm1(-2.0 * kp * hp)
        f[pos] = -e / ((2.0 + e) * kp)
    if not pos.all():
        neg = ~pos
        f[neg] = np.tan(k[neg] * h[neg]) / k[neg]
    x2 = k2 * h * h
    small = np.abs(x2) < _SERIES
    if small.any():
        x2s, hs = x2[small], np.broadcast_to(h, x2.shape)[small]
        f[small] = hs * (1.0 - x2s / 3.0 + 2.0 * x2s * x2s / 15.0 - 17.0 * x2s * x2s * x2s / 315.0)
    return f


def _distance_to_zero_many(w: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`_distance_to_zero` elementwise (w < 0)."""
    q = -w / A
    y2 = A * b * q * q
    y = np.sqrt(np.abs(y2))
    far = np.where(y2 > 0.0, q * np.arctanh(np.minimum(y, 1.0)) / y, q * np.arctan(y) / y)
    series = q * (1.0 + y2 / 3.0 + y2 * y2 / 5.0 + y2 * y2 * y2 / 7.0)
    d = np.where(np.abs(y2) < _SERIES, series, far)
    return np.where((y2 >= 1.0) | (A <= 0.0), np.inf, d)


def _run_starts_many(sign, length, A, b_load, b_unload, bound):  # noqa: ANN001, ANN202
    """:func:`_run_starts` for a block of sets: arrays (K, runs), and the sets that diverge."""
    K, R = A.shape[0], sign.shape[0]
    w_start, load_from = np.empty((K, R)), np.zeros((K, R))
    fixed = np.zeros((K, R), dtype=bool)
    bad = np.zeros(K, dtype=bool)
    A1, bl, bu, bd = A[:, 0], b_load[:, 0], b_unload[:, 0], bound[:, 0]
    sqrt_fixed = np.sqrt(A1 / bu)
    z = np.zeros(K)
    for r in range(R):
        s, L = sign[r], length[r]
        w = s * z
        w_start[:, r] = w
        loading = w >= 0.0
        q = bu * w * w
        on_fixed = ~loading & (bu > 0.0) & (np.abs(q - A1) <= A1 * _FIXED_POINT_SLACK)
        bad |= ~loading & (bu > 0.0) & (q > A1 * (1.0 + _FIXED_POINT_SLACK))
        xs = np.where(loading, 0.0, _distance_to_zero_many(w, A1, bu))
        xs = np.where(on_fixed, np.inf, xs)
        crosses = ~loading & ~on_fixed & (xs < L)
        f = _gains_many(A1 * bl, np.where(loading, L, np.where(crosses, L - xs, 0.0)).astype(float))
        w_new = np.where(loading, (w + A1 * f) / (1.0 + bl * w * f), A1 * f)
        stays = ~loading & ~on_fixed & ~crosses
        f = _gains_many(A1 * bu, np.where(stays, L, 0.0).astype(float))
        w_new = np.where(stays, (w + A1 * f) / (1.0 + bu * w * f), w_new)
        w_new = np.where(on_fixed, -sqrt_fixed, w_new)
        load_from[:, r] = xs
        fixed[:, r] = on_fixed
        z = s * np.clip(w_new, -bd, bd)
    return w_start, load_from, fixed, bad
