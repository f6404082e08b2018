"""The one compiled step every model declares, and the loops that drive any model through it.

A model's **step** (issue 20) is a numba ``cfunc`` of the signature :data:`STEP_SIGNATURE`::

    load = step(state, p_state, p_out, x_prev, x, v, dt)

* ``state`` (pointer to the model's ``state_size`` floats): its internal states
  (``state_names``) followed by any work slots the step keeps between calls (Spencer:
  the integrator's last step size); updated in place;
* ``p_state``: the parameters, in the model's :attr:`~mrid.models.HysteresisModel.step_parameters`
  order, that move the state over the step (for a filtered command, at the mean of the
  filtered command over the step);
* ``p_out``: the same parameters at the end of the step, for the output;
* ``x_prev``, ``x``: displacement at the start and the end of the step, linear between
  them [rad or m]; ``v``: the velocity at the end [rad/s or m/s]; ``dt``: the step's
  length [s] (0 for the first sample);
* returns the load at the end of the step [N*m or N].

Because the step is a C function with one signature, a loop compiled once calls any
model's step through a pointer: the loops below are compiled (and cached) once, and a
model added with :func:`mrid.models.register_model` runs in them without new compiled
code outside its own module.

The **command** ``c`` of a sample is held over the step that ends at the sample (mrid's
step convention).  It may pass through a first-order filter ``du/dt = eta*(c - u)``
(Spencer et al. 1997's eta [1/s]; a coil's lag with tau = 1/eta), solved exactly for the
held command: ``u1 = c + (u0 - c)*exp(-eta*dt)``; its mean over the step,
``c + (u0 - c)*(1 - exp(-eta*dt))/(eta*dt)``, sets ``p_state``, ``u1`` sets ``p_out``.
``eta = inf`` is no filter (``u`` is the command).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import carray, cfunc, njit, typeof, types  # noqa: F401  (carray/cfunc re-exported for the models)
from numba.extending import intrinsic, overload

#: the C signature of every model's step (see the module docstring)
STEP_SIGNATURE = types.float64(types.CPointer(types.float64), types.CPointer(types.float64),
                               types.CPointer(types.float64), types.float64, types.float64,
                               types.float64, types.float64)


def step_cfunc(fn):
    """Compile ``fn`` as a model step (a cached ``cfunc`` of :data:`STEP_SIGNATURE`)."""
    return cfunc(STEP_SIGNATURE, cache=True)(fn)


class TypedStep:
    """A model's step with its numba type worked out once, for calls from Python.

    numba types a ``cfunc`` argument afresh at every call of a compiled function from
    Python (about 20 us, most of the cost of one ``MRDevice.step``); this object carries
    the type (``_numba_type_``) and hands numba the step's address (numba's wrapper-address
    protocol), so such a call costs what its arrays cost.  Inside compiled code it is the
    step itself.
    """

    def __init__(self, step) -> None:
        self.cfunc = step
        self._numba_type_ = typeof(step)

    def __wrapper_address__(self, *_signature) -> int:
        return self.cfunc.address


@njit(cache=True, inline="always")
def filter_over_step(u0: float, command: float, eta: float, dt: float) -> tuple[float, float]:
    """(filtered command at the end of the step, its mean over the step), exact for a held command."""
    a = eta * dt
    if not a > 0.0:  # dt = 0: nothing moves
        return u0, u0
    if a == math.inf:  # no filter
        return command, command
    e = -math.expm1(-a)  # 1 - exp(-a)
    return command + (u0 - command) * (1.0 - e), command + (u0 - command) * e / a


@njit(cache=True, inline="always")
def law_values_into(params, knots, coef, vary, command, hint=0):
    """Evaluate the varying parameters' piecewise-cubic laws at ``command`` into ``params``.

    ``knots`` (M + 1,) and ``coef`` (P, 4, M): ``p(c) = ((c0*d + c1)*d + c2)*d + c3`` with
    ``d = c - knots[k]`` on interval k (the end intervals continue outside); ``vary``: the
    rows whose law is not constant.  ``hint`` is where the interval search starts; the
    interval found is returned.
    """
    m = coef.shape[2]
    k = min(max(hint, 0), m - 1)
    while k > 0 and command < knots[k]:
        k -= 1
    while k < m - 1 and command >= knots[k + 1]:
        k += 1
    d = command - knots[k]
    for j in vary:
        params[j] = ((coef[j, 0, k] * d + coef[j, 1, k]) * d + coef[j, 2, k]) * d + coef[j, 3, k]
    return k


@intrinsic
def _call_at(typingctx, address, sp, qs, qo, x_prev, x, v, dt):
    """Call the step whose C address is the integer ``address`` (a cfunc's ``.address``)."""
    sig = types.float64(types.intp, types.voidptr, types.voidptr, types.voidptr, types.float64, types.float64,
                        types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fnty = ir.FunctionType(d, [d.as_pointer()] * 3 + [d] * 4)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [builder.bitcast(a, d.as_pointer()) for a in args[1:4]] + list(args[4:]))

    return sig, codegen


def call_step(step, sp, qs, qo, x_prev, x, v, dt):  # pragma: no cover - compiled only (overload below)
    """``step(sp, qs, qo, x_prev, x, v, dt)``, the step given as a function or as its address."""
    raise NotImplementedError("call_step runs in compiled code only")


@overload(call_step, inline="always")
def _call_step(step, sp, qs, qo, x_prev, x, v, dt):
    # an integer address is matched at once by a call from Python; a function-typed argument is
    # matched slowly (about 5 us a call), which was most of MRDevice.step's cost
    if isinstance(step, types.Integer):
        return lambda step, sp, qs, qo, x_prev, x, v, dt: _call_at(step, sp, qs, qo, x_prev, x, v, dt)
    return lambda step, sp, qs, qo, x_prev, x, v, dt: step(sp, qs, qo, x_prev, x, v, dt)


@njit(cache=True, inline="always")
def _advance(step, state, p_state, p_out, knots, coef, vary, x_prev, u, cs, co, hint, x, v, command, eta, dt):
    """One step of a device on scalars: filter, laws, the model's step.

    ``u``: the filtered command before the step (NaN: none yet, the filter starts at rest at
    this command); ``cs``, ``co``: the commands ``p_state`` and ``p_out`` hold the laws at;
    ``hint``: the law interval to search from.  Returns (load, u, cs, co, hint) after the step.
    """
    if u != u:
        u = command
    u1, um = filter_over_step(u, command, eta, dt)
    if um != cs:
        hint = law_values_into(p_state, knots, coef, vary, um, hint)
        cs = um
    if u1 != co:
        hint = law_values_into(p_out, knots, coef, vary, u1, hint)
        co = u1
    out = call_step(step, state.ctypes, p_state.ctypes, p_out.ctypes, x_prev, x, v, dt)
    return out, u1, cs, co, hint


@njit(cache=True, inline="always")
def _device_step(step, head, state, p_state, p_out, knots, coef, vary, x, v, command, eta, dt):
    """One step of a device (:func:`_advance`) on its ``head`` = [last displacement, filtered
    command u, command of p_state, command of p_out, law interval hint]."""
    out, u1, cs, co, hint = _advance(step, state, p_state, p_out, knots, coef, vary, head[0], head[1], head[2],
                                     head[3], int(head[4]), x, v, command, eta, dt)
    head[0] = x
    head[1] = u1
    head[2] = cs
    head[3] = co
    head[4] = hint
    return out


@njit(cache=True)
def device_step(step, head, state, p_state, p_out, knots, coef, vary, x, v, command, eta, dt):
    """One device step (see :func:`_device_step`); the load at its end [N*m or N].

    ``step``: the model's step (a cfunc or :class:`TypedStep`, from compiled code) or its
    address as an integer (from Python: :class:`mrid.device.MRDevice` passes that).
    """
    return _device_step(step, head, state, p_state, p_out, knots, coef, vary, x, v, command, eta, dt)


@njit(cache=True)
def device_run_into(out, step, head, state, p_state, p_out, knots, coef, vary, t, x, v, command, eta):
    """``out[i]`` = the load after stepping to sample i (sample 0: a step of length 0).

    The arithmetic of :func:`_advance`, sample by sample, written out: the head is kept in
    registers over the loop, and the loop body is spelled here because a helper that takes
    the model's step as an argument measured 1.4x slower (numba 0.68).
    """
    xp, u, cs, co, hint = head[0], head[1], head[2], head[3], int(head[4])
    if u != u and x.shape[0] > 0:
        u = command[0]
    for i in range(x.shape[0]):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        u1, um = filter_over_step(u, command[i], eta, dt)
        if um != cs:
            hint = law_values_into(p_state, knots, coef, vary, um, hint)
            cs = um
        if u1 != co:
            hint = law_values_into(p_out, knots, coef, vary, u1, hint)
            co = u1
        out[i] = step(state.ctypes, p_state.ctypes, p_out.ctypes, xp, x[i], v[i], dt)
        xp = x[i]
        u = u1
    head[0] = xp
    head[1] = u
    head[2] = cs
    head[3] = co
    head[4] = hint


@njit(cache=True)
def trial_loads_into(out, commands, step, head, state, p_state, p_out, knots, coef, vary, x, v, eta, dt):
    """The load the next step would give at each trial command; the device is left as it was."""
    for j in range(commands.shape[0]):
        out[j] = _device_step(step, head.copy(), state.copy(), p_state.copy(), p_out.copy(), knots, coef,
                              vary, x, v, commands[j], eta, dt)


@njit(cache=True)
def run_rows_into(out, step, state, p_state, p_out, t, x, v, x_start):
    """A model along a record with its parameters given per sample (rows of ``p_state``/``p_out``).

    For fits of a time-varying command: row i holds the parameters over the step that ends
    at sample i (``p_state``) and at sample i (``p_out``), in step order.  A one-row array
    is used for every sample.
    """
    xp = x_start
    one_s = p_state.shape[0] == 1
    one_o = p_out.shape[0] == 1
    for i in range(x.shape[0]):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        ps = p_state[0] if one_s else p_state[i]
        po = p_out[0] if one_o else p_out[i]
        out[i] = step(state.ctypes, ps.ctypes, po.ctypes, xp, x[i], v[i], dt)
        xp = x[i]


@njit(cache=True)
def run_one_step(step, state, p_state, p_out, x_prev, x, v, dt):
    """One call of a model's step (``state`` updated in place); the load at its end."""
    return step(state.ctypes, p_state.ctypes, p_out.ctypes, x_prev, x, v, dt)


@njit(cache=True)
def filter_path_into(u_end, u_mean, t, command, eta, u0):
    """The filtered command at every sample and its mean over the step ending there."""
    u = u0
    for i in range(command.shape[0]):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        u1, um = filter_over_step(u, command[i], eta, dt)
        u_end[i] = u1
        u_mean[i] = um
        u = u1


@njit(cache=True)
def first_bad_sample(t, x, v):
    """Index of the first sample with a non-finite value or a time not after the last; -1 if none."""
    for i in range(x.shape[0]):
        if not (math.isfinite(t[i]) and math.isfinite(x[i]) and math.isfinite(v[i])):
            return i
        if i > 0 and not t[i] > t[i - 1]:
            return i
    return -1


def as_state(values) -> np.ndarray:
    """A contiguous float64 state array (what the steps receive a pointer to)."""
    return np.ascontiguousarray(values, dtype=np.float64)


@njit(cache=True, inline="always")
def _cubic(c0, c1, c2, c3, d):
    return ((c0 * d + c1) * d + c2) * d + c3


@njit(cache=True)
def linear_in_laws_current_for(knots, coef, rows, weights, load, lo, hi, last):
    """The current in [lo, hi] where ``sum_j weights[j]*p_rows[j](I) = load``, exactly.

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
        c0 = 0.0
        for r in range(rows.shape[0]):
            c0 += weights[r] * coef[rows[r], 0, k]
        c1 = 0.0
        for r in range(rows.shape[0]):
            c1 += weights[r] * coef[rows[r], 1, k]
        c2 = 0.0
        for r in range(rows.shape[0]):
            c2 += weights[r] * coef[rows[r], 2, k]
        c3 = -load
        for r in range(rows.shape[0]):
            c3 += weights[r] * coef[rows[r], 3, k]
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
