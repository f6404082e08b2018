"""A parameter table's model driven by a current history: simulate, a stepping device, the inverse.

Control studies change the coil current every sample.  This module evaluates a fitted
:class:`~mrid.tables.ParameterTable` under a current *history*:

* :func:`simulate` -- the load along a whole record, the parameters following the
  table's current law sample by sample (optionally through a first-order coil,
  :class:`CoilLag`);
* :class:`MRDevice` -- the same model one step at a time, keeping its hysteretic state
  (``step``, ``reset``, ``state``, ``copy``), with :meth:`MRDevice.current_for`, the
  current whose next step gives a desired load;
* :func:`current_for` -- that inverse along a whole trajectory;
* :func:`to_iosys` -- the model as a python-control ``NonlinearIOSystem``.
* :func:`sample_tables` -- parameter sets drawn from the fit's covariance.

Step convention: the current applied over the step from sample i-1 to sample i is the
current of sample i (held over the step), and the load is returned at the end of the
step.  Sample 0 is a step of length 0 from the initial displacement.  Stepping a record
sample by sample therefore equals :func:`simulate` on it.

The internal states are advanced by the models' own exact steps (Bouc-Wen n = 2: the
Riccati step of :mod:`mrid.models._bouc_wen_kernels`; Dahl: its exponential step;
Spencer: the adaptive Rosenbrock integrator, restarted at each device step), so a
constant current reproduces ``table.model(I).torque``.  The current laws are evaluated
as piecewise cubics on the table's currents, coefficient for coefficient those of
:mod:`mrid.current_laws` (``pchip``, ``linear``, ``poly1``-``poly3``); ``exp-sat`` is
not supported here yet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .current_laws import OUT_OF_RANGE
from .envelope import warn_history
from .exceptions import ExtrapolationError, InputError, ModelError
from .models import velocity_from_displacement

if TYPE_CHECKING:  # pragma: no cover
    from .tables import ParameterTable  # the device reads a table; tables imports the device

#: points per interval of the table's currents at which a law is checked against the
#: model's admissible set (bounds and region) before a device evaluates it there
LAW_CHECK_POINTS = 32


def _kernels():
    from .models import _stepping  # numba, imported on first use

    return _stepping


@dataclass(frozen=True)
class CoilLag:
    """First-order lag between the commanded and the coil current.

    Parameters
    ----------
    tau : float
        Time constant of the coil (L/R, plus the MR fluid's response) [s]; > 0.
    initial : float, optional
        Coil current at the first sample [A]; the first commanded current when None.

    Notes
    -----
    ``dI/dt = (I_cmd - I)/tau`` with the command held over each sampling interval, solved
    exactly: ``I[i] = I[i-1] + (I_cmd[i-1] - I[i-1])*(1 - exp(-(t[i] - t[i-1])/tau))``,
    the discretisation of the seed-arm validator (``coil_time_constant``).  This is the
    lag *before* the table's step convention (it shifts the command by one sample); the
    model's own command filter (``command_filter``, Spencer's eta = 1/tau) is a state
    of the device, of its python-control system and of a fit (:mod:`mrid.models._stepping`).
    """

    tau: float
    initial: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.tau, (int, float)) and math.isfinite(self.tau) and self.tau > 0):
            raise InputError(f"CoilLag: tau must be a finite time constant > 0 [s], got {self.tau!r}")

    def apply(self, time: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Coil current [A] at the samples ``time`` [s] for the commanded current [A]."""
        out = np.empty_like(command)
        if out.size:
            u0 = float(command[0]) if self.initial is None else float(self.initial)
            # the command of sample i-1 held over the step to sample i (the validator's rule)
            held = np.concatenate(([u0], command[:-1])).astype(float)
            _kernels().filter_path_into(out, np.empty_like(out), np.ascontiguousarray(time, dtype=float), held,
                                        1.0 / float(self.tau), u0)
        return out


class LawArrays(NamedTuple):
    """A table's current laws as piecewise cubics in the model's step order (:mod:`mrid.models._stepping`)."""

    knots: np.ndarray
    coef: np.ndarray
    vary: np.ndarray
    params: np.ndarray


def law_arrays(table, method: str | None = None) -> LawArrays:
    """Piecewise-cubic coefficients of every parameter's current law on the table's currents.

    Rows follow the model's ``step_order()``.  The laws are checked against the model's
    admissible set (bounds and region) at :data:`LAW_CHECK_POINTS` points per interval,
    so no device evaluates parameters that ``table.model`` would refuse (issue 20).
    """
    method = method or table.method
    cur = table.currents
    names = table.model_class.step_order()
    knots = np.array([cur[0], cur[0] + 1.0]) if cur.size == 1 else cur.copy()
    m = knots.size - 1
    coef = np.zeros((len(names), 4, m))
    vary = []
    for j, name in enumerate(names):
        v = table.values[name]
        if np.all(v == v[0]):
            coef[j, 3, :] = v[0]
            continue
        vary.append(j)
        coef[j] = _piecewise_cubic(cur, v, method, name)
    vary_arr = np.array(vary, dtype=np.int64)
    params = _values_at(knots, coef, np.array([cur[0]]))[0]
    if vary and cur.size > 1:
        check_laws(table, LawArrays(knots, coef, vary_arr, params), method,
                   np.linspace(0.0, 1.0, LAW_CHECK_POINTS + 1)[:-1][None, :] * np.diff(knots)[:, None]
                   + knots[:-1, None])
    return LawArrays(knots, coef, vary_arr, params)


def _values_at(knots: np.ndarray, coef: np.ndarray, currents: np.ndarray) -> np.ndarray:
    """(len(currents), P) parameter values of the piecewise cubics (ends continued)."""
    k = np.clip(np.searchsorted(knots, currents, side="right") - 1, 0, coef.shape[2] - 1)
    d = currents - knots[k]
    c = coef[:, :, k]  # (P, 4, len)
    return (((c[:, 0] * d + c[:, 1]) * d + c[:, 2]) * d + c[:, 3]).T


def check_laws(table, laws: LawArrays, method: str, currents: np.ndarray) -> None:
    """Check that every parameter set the laws give at ``currents`` [A] is admissible for the
    model: ModelError naming the parameter and the current otherwise."""
    currents = np.unique(np.ravel(currents))
    names = table.model_class.step_order()
    values = _values_at(laws.knots, laws.coef, currents)
    for i, c in zip(range(values.shape[0]), currents, strict=True):
        table.model_class.check_all(dict(zip(names, values[i].tolist(), strict=True)),
                                    f"at {c:.6g} A (current law {method!r} between the table's currents)")


def _piecewise_cubic(cur: np.ndarray, v: np.ndarray, method: str, name: str) -> np.ndarray:
    """(4, M) local coefficients of one law, highest power first (scipy's PPoly layout)."""
    m = cur.size - 1
    out = np.zeros((4, m))
    if method == "linear" or (method == "pchip" and cur.size == 2):
        out[2] = np.diff(v) / np.diff(cur)
        out[3] = v[:-1]
    elif method == "pchip":
        from scipy.interpolate import PchipInterpolator

        out[:] = PchipInterpolator(cur, v, extrapolate=True).c
    elif method in ("poly1", "poly2", "poly3"):
        deg = int(method[-1])
        if cur.size < deg + 1:
            raise InputError(f"current law {method!r} needs at least {deg + 1} currents, the table has {cur.size}")
        p = np.polynomial.Polynomial.fit(cur, v, deg)
        for power in range(4):  # Taylor coefficients at each knot: exact for a cubic
            out[3 - power] = p.deriv(power)(cur[:-1]) / math.factorial(power) if power else p(cur[:-1])
    else:
        raise InputError(f"parameter {name!r}: current law {method!r} is not supported by mrid.device "
                         "(use pchip, linear or poly1-poly3)")
    return out


def _policy(table, out_of_range: str | None, clamp: bool) -> str:
    policy = "clamp" if clamp else (out_of_range or table.out_of_range)
    if policy not in OUT_OF_RANGE:
        raise InputError(f"out_of_range must be one of {', '.join(OUT_OF_RANGE)}, got {policy!r}")
    return policy


def _checked_currents(table, laws: LawArrays, current: np.ndarray, policy: str, method: str) -> np.ndarray:
    """Apply the out-of-range policy to currents [A], as ``table.parameters_at`` does.

    Also for a table whose parameters do not vary with current (its range is still the
    range it was measured over).  Extrapolated parameters must stay admissible
    (:func:`check_laws` at the currents asked for, or a fine grid over their span).
    """
    if not np.all(np.isfinite(current)):
        bad = float(current[~np.isfinite(current)][0])
        raise InputError(f"current must be finite, got {bad} A")
    lo, hi = table.current_range
    if table.currents.size == 1:
        if policy == "refuse" and not np.allclose(current, lo, rtol=0, atol=1e-12):
            raise InputError(f"a one-current table ({lo:g} A) has no current law; fit at least two currents")
        return current
    outside = (current < lo - 1e-12) | (current > hi + 1e-12)
    if outside.any():
        if policy == "refuse":
            raise ExtrapolationError(f"current {float(current[outside][0]):.10g} A is outside the table's range "
                                     f"[{lo:.10g}, {hi:.10g}] A (ask for clamping or extrapolation explicitly)")
        if policy == "clamp":
            return np.clip(current, lo, hi)
        table.parameters_at(_probe_currents(current[outside], lo, hi), method=method, out_of_range="extrapolate")
        check_laws(table, laws, method, _probe_currents(current[outside], lo, hi))
    return current


def _probe_currents(outside: np.ndarray, lo: float, hi: float, points: int = 129) -> np.ndarray:
    """Currents [A] at which to check extrapolated parameters: all of them, or a fine grid over their span."""
    unique = np.unique(outside)
    if unique.size <= 2 * points:
        return unique
    below, above = unique[unique < lo], unique[unique > hi]
    grids = [np.linspace(below[0], lo, points)] if below.size else []
    grids += [np.linspace(hi, above[-1], points)] if above.size else []
    return np.concatenate(grids)


def _eta(table, command_filter: float | None) -> float:
    """The command filter's rate [1/s] (inf: none): the argument, else the table's."""
    eta = table.command_filter if command_filter is None else command_filter
    if eta is None:
        return math.inf
    eta = float(eta)
    if not eta > 0.0:
        raise InputError(f"command_filter must be a rate eta > 0 [1/s] (or None for none), got {eta!r}")
    return eta


def simulate(table, time: Any, displacement: Any, current: Any, *, velocity: Any = None,
             coil: CoilLag | None = None, command_filter: float | None = None, method: str | None = None,
             out_of_range: str | None = None, clamp: bool = False, envelope: bool = True) -> np.ndarray:
    """The load of a table's model along a displacement history under a command history.

    Parameters
    ----------
    table : ParameterTable
        The fitted (or published) device.
    time : array_like
        Sample times, strictly increasing [s].
    displacement : array_like
        Displacement at the samples [rad] (rotary) or [m] (linear); linear between samples.
    current : float or array_like
        Command: coil current [A] (or command voltage [V] for a table fitted against
        one), one value or one per sample (held over the step that ends at the sample).
    velocity : array_like, optional
        Velocity at the samples [rad/s] or [m/s]; finite differences of the
        displacement when None (as ``model.torque``).
    coil : CoilLag, optional
        First-order coil between command and current, applied before the model (a
        one-sample-delayed command, the validator's convention); none when None.
    command_filter : float, optional
        Rate eta [1/s] of the model's first-order command filter ``du/dt = eta (c - u)``
        (Spencer et al. 1997), a state of the device; the table's (``table.command_filter``,
        None for a constant-current fit: no filter) when None; ``math.inf``: no filter.
    method : str, optional
        Current law; the table's default when omitted.
    out_of_range : {"refuse", "clamp", "extrapolate"}, optional
        Policy for commands outside the table (the table's default when omitted).
    clamp : bool
        Shorthand for ``out_of_range="clamp"``.
    envelope : bool
        Check the input against the table's operating envelope (below); False: no check.

    Returns
    -------
    numpy.ndarray
        Load at every sample [N*m] (rotary) or [N] (linear).

    Warns
    -----
    EnvelopeWarning
        For a table with an operating envelope only, one line per current setpoint
        whose samples leave it by more than 10 % (displacement range or, rotary, angle
        span; peak |velocity|; no frequency check on an arbitrary history).  A
        piecewise-constant current (at most 32 distinct values) is checked at each
        distinct commanded value with all the samples held at it; a continuously
        varying one, once against the envelope over the current range it spans (the
        union of those rows: a line means the input leaves the envelope of every
        current it passes).  Commanded values are the setpoints: a coil's lag is not
        judged.  See :func:`mrid.envelope.warn_history`.

    Raises
    ------
    ExtrapolationError
        A current outside the table under the ``"refuse"`` policy.
    ModelError
        Parameters between or beyond the table's currents outside the model's admissible
        set (the same rule as ``table.model``; e.g. a poly2 law with gamma < 0 at 0.7 A);
        time not strictly increasing, non-finite or mismatched arrays.

    Notes
    -----
    The model's own compiled step (:mod:`mrid.models._stepping`) advances its state
    sample by sample, so stepping a :class:`MRDevice` through a record equals this.
    Where the shape parameters of Bouc-Wen (A, beta, gamma, n) vary with current, z
    carries over a current change as it is (the hysteretic state is physical, the
    parameters are not); a fast jump to parameters whose unloading fixed point
    ``(A/(beta - gamma))**(1/n)`` lies below the present |z| would make z diverge on the
    next reversal, as the ODE does.  Fits with shared shape parameters (mrid's default)
    cannot do this.
    """
    t, x, v = _inputs(time, displacement, velocity)
    i = np.asarray(current, dtype=float)
    if i.ndim == 0:
        i = np.full(x.shape, float(i))
    elif i.shape != x.shape:
        raise InputError(f"current has shape {i.shape}; give one value or one per sample {x.shape}")
    i = command = np.ascontiguousarray(i)
    if coil is not None:
        i = coil.apply(t, i)
    method = method or table.method
    laws = law_arrays(table, method)
    i = np.ascontiguousarray(_checked_currents(table, laws, i, _policy(table, out_of_range, clamp), method))
    if envelope:  # after the checks that raise: a refused history is not also warned about
        warn_history(table, command, x, v)
    out = np.empty_like(x)
    if x.size == 0:
        return out
    dev = MRDevice(table, method=method, out_of_range="extrapolate", displacement=float(x[0]),
                   command_filter=command_filter, _laws=laws)
    _kernels().device_run_into(out, dev._step_fn, dev._head, dev._state, dev._p_state, dev._p_out, laws.knots,
                               laws.coef, laws.vary, t, x, v, i, dev._eta)
    return out


def _inputs(time: Any, displacement: Any, velocity: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contiguous float arrays, checked in one compiled pass (finite; time strictly increasing)."""
    x = np.ascontiguousarray(displacement, dtype=float)
    t = np.ascontiguousarray(time, dtype=float)
    if x.ndim != 1 or t.shape != x.shape:
        raise ModelError(f"time {t.shape} and displacement {x.shape} must be one-dimensional and alike")
    if velocity is None:
        v = velocity_from_displacement(t, x) if x.size >= 2 else np.zeros_like(x)
    else:
        v = np.ascontiguousarray(velocity, dtype=float)
        if v.shape != x.shape:
            raise ModelError(f"velocity has shape {v.shape}, displacement {x.shape}")
    bad = _kernels().first_bad_sample(t, x, v)
    if bad >= 0:
        if bad > 0 and math.isfinite(t[bad]) and not t[bad] > t[bad - 1]:
            raise ModelError(f"time must be strictly increasing (sample {bad})")
        raise ModelError(f"time, displacement or velocity is not finite at sample {bad}")
    return t, x, v


class CompiledDevice(NamedTuple):
    """A device's compiled step and arrays, for users' numba loops.

    Call ``step(model_step, head, state, p_state, p_out, knots, coef, vary, x, v, current,
    eta, dt)`` inside an ``@numba.njit`` function (:func:`mrid.models._stepping.device_step`);
    the arrays are the device's and are updated in place.
    """

    step: Any
    model_step: Any
    head: np.ndarray
    state: np.ndarray
    p_state: np.ndarray
    p_out: np.ndarray
    knots: np.ndarray
    coef: np.ndarray
    vary: np.ndarray
    eta: float


class MRDevice:
    """A table's model as a device stepped in time, keeping its hysteretic state.

    Parameters
    ----------
    table : ParameterTable
        The device's parameters against current.
    method : str, optional
        Current law (the table's default when omitted).
    out_of_range : {"refuse", "clamp", "extrapolate"}, optional
        Policy for currents outside the table (the table's default when omitted).
    clamp : bool
        Shorthand for ``out_of_range="clamp"``.
    displacement : float
        Initial displacement [rad or m].
    command_filter : float, optional
        Rate eta [1/s] of the first-order command filter (a state of the device); the
        table's when None (none for a constant-current fit); ``math.inf``: no filter.

    Notes
    -----
    ``step`` is a thin Python wrapper around the model's own compiled step
    (:mod:`mrid.models._stepping`), called with scalars and preallocated arrays (no
    allocation per step).  For a loop that is itself compiled, take :attr:`compiled`
    and call its ``step`` from ``numba.njit`` code.
    """

    def __init__(self, table: ParameterTable, *, method: str | None = None, out_of_range: str | None = None,
                 clamp: bool = False, displacement: float = 0.0, command_filter: float | None = None,
                 _laws: LawArrays | None = None):
        self.table = table
        self.model_name = table.model_name
        self._model = table.model_class
        self._method = method or table.method
        self._step_fn = _kernels().TypedStep(self._model.step_kernel())  # typed once: a fast step from Python
        self._step_address = int(self._step_fn.cfunc.address)  # what a call from Python passes (matched at once)
        self._laws = law_arrays(table, self._method) if _laws is None else _laws
        self._policy = _policy(table, out_of_range, clamp)
        self._lo, self._hi = table.current_range
        self._check = table.currents.size > 1  # constant laws too: the table's range is where it was measured
        self._one = table.currents.size == 1
        self._eta = _eta(table, command_filter)
        self._p_state = self._laws.params.copy()
        self._p_out = self._laws.params.copy()
        self.reset(displacement)

    # ---- state ------------------------------------------------------------------------
    def reset(self, displacement: float = 0.0) -> None:
        """Back to the initial state at ``displacement`` [rad or m] (the model's rest; no command yet)."""
        lo = float(self.table.currents[0])
        # [last displacement, filtered command (NaN: set by the first command), command of
        #  p_state, of p_out, law interval]: the parameter arrays hold the values at lo
        self._head = np.array([float(displacement), math.nan, lo, lo, 0.0])
        self._state = np.ascontiguousarray(self._model.initial_state(float(displacement)), dtype=float)

    @property
    def state(self) -> dict[str, float]:
        """Last displacement [rad or m], last filtered command [A or V] (NaN before the first
        step), the model's internal states by name."""
        out = {"displacement": float(self._head[0]), "current": float(self._head[1])}
        out.update({n: float(self._state[k]) for k, n in enumerate(self._model.state_names)})
        return out

    def copy(self) -> MRDevice:
        """An independent device in the same state."""
        new = object.__new__(MRDevice)
        new.__dict__.update(self.__dict__)
        for name in ("_head", "_state", "_p_state", "_p_out"):
            setattr(new, name, getattr(self, name).copy())
        return new

    @property
    def compiled(self) -> CompiledDevice:
        """The compiled step and this device's arrays (shared: stepping them moves this device)."""
        law = self._laws
        return CompiledDevice(_kernels().device_step, self._step_fn, self._head, self._state, self._p_state,
                              self._p_out, law.knots, law.coef, law.vary, self._eta)

    # ---- stepping ---------------------------------------------------------------------
    def _current(self, current: float) -> float:
        if not math.isfinite(current):
            raise InputError(f"current must be finite, got {current} A")
        if self._one:
            if self._policy == "refuse" and abs(current - self._lo) > 1e-12:
                raise InputError(f"a one-current table ({self._lo:g} A) has no current law; "
                                 "fit at least two currents")
            return current
        if self._check and not (self._lo - 1e-12 <= current <= self._hi + 1e-12):
            if self._policy == "refuse":
                raise ExtrapolationError(f"current {current:.10g} A is outside the table's range "
                                         f"[{self._lo:.10g}, {self._hi:.10g}] A "
                                         "(ask for clamping or extrapolation explicitly)")
            if self._policy == "clamp":
                return min(max(current, self._lo), self._hi)
            check_laws(self.table, self._laws, self._method, np.array([current]))
        return current

    def step(self, displacement: float, velocity: float, current: float, dt: float) -> float:
        """Move to ``displacement`` [rad or m] over ``dt`` [s] at ``current`` [A]; the load then.

        Parameters
        ----------
        displacement : float
            Displacement at the end of the step [rad] or [m] (linear over the step).
        velocity : float
            Velocity at the end of the step [rad/s] or [m/s] (enters the viscous terms).
        current : float
            Command held over the step [A] (or [V]); through the command filter when the
            device has one.
        dt : float
            Length of the step [s], >= 0 (0: no time passes, e.g. the first sample).

        Returns
        -------
        float
            Load at the end of the step [N*m] or [N].

        Notes
        -----
        A step does not check the table's operating envelope, as :func:`simulate` does:
        in a control loop a check per step would repeat one warning every sample and
        cost more than the step.  Check a recorded run afterwards
        (:meth:`mrid.tables.ParameterTable.envelope_excess`, or :func:`simulate` on it).
        """
        if not dt >= 0.0:
            raise InputError(f"dt must be >= 0 [s], got {dt!r}")
        current = self._current(float(current))
        law = self._laws
        return _kernels().device_step(self._step_address, self._head, self._state, self._p_state, self._p_out,
                                      law.knots, law.coef, law.vary, float(displacement), float(velocity),
                                      current, self._eta, float(dt))

    def loads_at(self, currents: Sequence[float] | np.ndarray, displacement: float, velocity: float,
                 dt: float) -> np.ndarray:
        """The load the next step would give at each of ``currents`` [A]; the state is unchanged."""
        cur = np.array([self._current(float(c)) for c in np.atleast_1d(currents)])
        out = np.empty(cur.size)
        law = self._laws
        _kernels().trial_loads_into(out, cur, self._step_fn, self._head, self._state, self._p_state, self._p_out,
                                    law.knots, law.coef, law.vary, float(displacement), float(velocity),
                                    self._eta, float(dt))
        return out

    def current_for(self, load: float, displacement: float, velocity: float, dt: float, *,
                    bounds: tuple[float, float] | None = None) -> float:
        """The current whose next step comes closest to ``load``; the state does not advance.

        Parameters
        ----------
        load : float
            Desired load at the end of the next step [N*m] or [N].
        displacement, velocity, dt : float
            The next step, as in :meth:`step` [rad or m], [rad/s or m/s], [s].
        bounds : (float, float), optional
            Admissible currents [A]; the table's range when None.

        Returns
        -------
        float
            Current [A].  Where several currents give the load, the one nearest the last
            applied current; where none does, the current in ``bounds`` whose load is
            nearest (a bound when the load grows monotonically with current).

        Notes
        -----
        When only parameters the load is linear in vary with current (Bouc-Wen with a
        shared shape: alpha, c, f0) and the command is not filtered, the state after the
        step does not depend on the current and the load is a cubic in I on each interval
        of the table: it is found from the model's step (one trial per varying
        parameter), split into monotone pieces and solved to rounding (compiled).
        Otherwise the load is tabulated on 16 points per interval and each sign change
        refined by Brent's method (to 1e-12 A).
        """
        lo, hi = self._bounds(bounds)
        if lo == hi:
            return lo
        if self._policy == "refuse" and self.table.currents.size > 1:
            self._current(lo), self._current(hi)  # bounds outside the table: refused as a step would be
        elif self._policy == "clamp":
            lo, hi = max(lo, self._lo), min(hi, self._hi)
        last = self._head[1] if math.isfinite(self._head[1]) else lo
        law = self._laws
        linear = set(self._model.linear)
        order = self._model.step_order()
        if math.isinf(self._eta) and law.vary.size and {order[j] for j in law.vary} <= linear:
            weights, rest = self._linear_weights(float(displacement), float(velocity), float(dt))
            return float(_linear_current_for(law.knots, law.coef, law.vary, weights, float(load) - rest, lo, hi,
                                             last))
        roots, cands = self._bracketed_roots(load, displacement, velocity, dt, lo, hi)
        if roots:
            return float(min(roots, key=lambda r: (abs(r - last), r)))
        loads = self.loads_at(cands, displacement, velocity, dt)
        return float(cands[int(np.argmin(np.abs(loads - load)))])

    def _linear_weights(self, x: float, v: float, dt: float) -> tuple[np.ndarray, float]:
        """d load / d p_j of the varying (linear) parameters after the next step, and the rest."""
        law = self._laws
        run_one = _kernels().run_one_step
        rows = np.repeat(self._p_out[None, :], law.vary.size + 1, axis=0)
        rows[:, law.vary] = 0.0
        rows[np.arange(1, law.vary.size + 1), law.vary] = 1.0
        loads = np.array([run_one(self._step_fn, self._state.copy(), self._p_state, row, self._head[0], x, v, dt)
                          for row in rows])
        return loads[1:] - loads[0], float(loads[0])

    def _bounds(self, bounds: tuple[float, float] | None) -> tuple[float, float]:
        lo, hi = self.table.current_range if bounds is None else (float(bounds[0]), float(bounds[1]))
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InputError(f"bounds must be finite currents (low, high) with low <= high [A], got {bounds!r}")
        return lo, hi

    def _bracketed_roots(self, load, x, v, dt, lo, hi):
        from scipy.optimize import brentq

        knots = self._laws.knots
        inner = knots[(knots > lo) & (knots < hi)]
        edges = np.concatenate([[lo], inner, [hi]])
        grid = np.unique(np.concatenate([np.linspace(a, b, 17) for a, b in zip(edges[:-1], edges[1:], strict=True)]))
        f = self.loads_at(grid, x, v, dt) - load
        roots = [float(c) for c, fc in zip(grid, f, strict=True) if fc == 0.0]
        for j in np.flatnonzero(f[:-1] * f[1:] < 0):
            roots.append(brentq(lambda c: float(self.loads_at([c], x, v, dt)[0]) - load, grid[j], grid[j + 1],
                                xtol=1e-12))
        return roots, grid


def _linear_current_for(knots, coef, vary, weights, load, lo, hi, last):
    return _kernels().linear_in_laws_current_for(knots, coef, vary, weights, load, lo, hi, last)


def current_for(table, time: Any, displacement: Any, load: Any, *, velocity: Any = None,
                bounds: tuple[float, float] | None = None, **options: Any) -> np.ndarray:
    """Currents [A] that make the device follow a desired load along a trajectory.

    At each sample the current is chosen by :meth:`MRDevice.current_for` and the device
    then steps with it, so the hysteretic state follows the currents actually applied.

    Parameters
    ----------
    table : ParameterTable
    time, displacement : array_like
        The trajectory [s], [rad or m].
    load : float or array_like
        Desired load at every sample [N*m or N].
    velocity : array_like, optional
        [rad/s or m/s]; finite differences of the displacement when None.
    bounds : (float, float), optional
        Admissible currents [A]; the table's range when None.
    **options
        ``method``, ``out_of_range``, ``clamp``, ``command_filter`` as in :class:`MRDevice`.

    Returns
    -------
    numpy.ndarray
        Current at every sample [A].
    """
    t, x, v = _inputs(time, displacement, velocity)
    f = np.broadcast_to(np.asarray(load, dtype=float), x.shape)
    dev = MRDevice(table, displacement=float(x[0]) if x.size else 0.0, **options)
    out = np.empty_like(x)
    for k in range(x.size):
        dt = t[k] - t[k - 1] if k else 0.0
        out[k] = dev.current_for(float(f[k]), x[k], v[k], dt, bounds=bounds)
        dev.step(x[k], v[k], out[k], dt)
    return out


def to_iosys(table, name: str | None = None, *, dt: float | None = None, **options: Any):
    """The table's model as a python-control ``NonlinearIOSystem``, continuous or discrete.

    Parameters
    ----------
    table : ParameterTable
    name : str, optional
        System name (python-control's default when None).
    dt : float, optional
        Sampling period [s] of a discrete-time system driven by the model's exact step
        (the numbers of :func:`simulate`, no integrator tolerance); None: a
        continuous-time system of the model's state equations.
    **options
        ``method``, ``out_of_range``, ``clamp``, ``command_filter`` as in :class:`MRDevice`.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``displacement`` [rad or m], ``velocity`` [rad/s or m/s], ``current`` [A]
        (the command; [V] for a table fitted against a voltage); output ``load`` [N*m or N].

    Notes
    -----
    **Continuous** (``dt=None``): states the model's internal variables (its
    ``state_names``: Bouc-Wen and Dahl ``z``, Spencer ``y, z``; none for the memoryless
    Bingham and tanh models) and, with a command filter, ``command_filtered`` (u [A],
    ``du/dt = eta (current - u)``); the parameters follow u, so the load does not depend on
    the current input and a force-feedback loop closes without an algebraic loop.  Without
    a filter the current acts directly (python-control then reports an algebraic loop for
    force feedback).  Integrated by python-control's ``solve_ivp``, which interpolates the
    inputs linearly between samples (mrid holds the command over each step): agreement
    with :func:`simulate` within 1 % RMS of the load (tested for Bouc-Wen, Dahl, Bingham,
    tanh and Spencer) needs ``solve_ivp_method="LSODA"`` (Spencer's model and Bouc-Wen
    with a large beta are stiff) and ``solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10,
    "max_step": dt_samples}``.  X0 = 0: at rest at displacement 0 (Spencer's y = 0), the
    filter at 0.

    **Discrete** (``dt`` given), the sampled-data convention of a digital controller: the
    current input of sample k is held over the step from sample k to k + 1, so the load of
    sample k is the step to ``displacement[k]`` under the command of sample k - 1 (kept in
    the state): no input feeds the load through, and force feedback never forms an
    algebraic loop, with or without a filter.  The response equals :func:`simulate` (to
    rounding) on the command delayed by one sample, with one step of length ``dt`` before
    sample 0 from the initial state.  States: ``displacement_last`` [rad or m],
    ``command_held`` [A], with a filter ``command_filtered`` [A], the model's states, then
    its step's work slots (``work_k``, stored relative to their initial values).  X0 = 0:
    at rest at displacement 0 with the command (and filter) at 0 A; a command state outside
    the table is refused (or clamped) as a step's command is.

    Requires the optional dependency ``mrid[control]``.
    """
    try:
        import control
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("to_iosys needs python-control: pip install 'mrid[control]'") from None
    dev = MRDevice(table, **{k: v for k, v in options.items() if k != "displacement"})
    if dt is not None:
        return _discrete_iosys(control, dev, name, dt)
    return _continuous_iosys(control, dev, name)


def _filtered_command(dev: MRDevice, u: float) -> float:
    """The filter's state as a command: an integrator's excursion past the table is clipped
    (the exact filter stays between the commands it was given)."""
    if dev._policy != "extrapolate" and not dev._one:
        u = min(max(u, dev._lo), dev._hi)
    return dev._current(u)


def _continuous_iosys(control, dev: MRDevice, name):
    model, law = dev._model, dev._laws
    order = model.step_order()
    n_states = len(model.state_names)
    filtered = math.isfinite(dev._eta)
    step_fn, run_one = dev._step_fn, _kernels().run_one_step

    def params_at(s, u) -> np.ndarray:
        command = _filtered_command(dev, float(s[n_states])) if filtered else dev._current(float(u[2]))
        return _values_at(law.knots, law.coef, np.array([command]))[0]

    def updfcn(t, s, u, _params):
        s = np.atleast_1d(s)
        p = dict(zip(order, params_at(s, u).tolist(), strict=True))
        rates = list(model.state_rates(p, s[:n_states], float(u[0]), float(u[1])))
        if filtered:
            rates.append(dev._eta * (dev._current(float(u[2])) - s[n_states]))
        return np.array(rates)

    def outfcn(t, s, u, _params):
        s = np.atleast_1d(s)
        p = params_at(s, u)
        state = model.initial_state(float(u[0]))
        state[:n_states] = s[:n_states]
        # a step of length 0 at the present displacement: the model's output at this state
        return run_one(step_fn, state, p, p, float(u[0]), float(u[0]), float(u[1]), 0.0)

    states = list(model.state_names) + (["command_filtered"] if filtered else [])
    return control.NonlinearIOSystem(updfcn if states else None, outfcn, name=name,
                                     inputs=["displacement", "velocity", "current"], outputs=["load"],
                                     states=states or None)


def _discrete_iosys(control, dev: MRDevice, name, dt):
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError(f"to_iosys: dt must be a sampling period > 0 [s], got {dt!r}")
    model = dev._model
    filtered = math.isfinite(dev._eta)
    n_phys = len(model.state_names)
    work0 = model.initial_state(0.0)[n_phys:]  # work slots are stored relative to these: X0 = 0 is at rest
    n_head = 3 if filtered else 2
    last: list = [None, None]  # python-control asks for the output and the update at the same (s, u)

    def stepped(s, u):
        s, u = np.asarray(s, dtype=float), np.asarray(u, dtype=float)
        key = (s.tobytes(), u.tobytes())
        if last[0] == key:
            return last[1]
        probe = dev.copy()
        held = probe._current(float(s[1]))
        u0 = probe._current(float(s[2])) if filtered else held
        # no parameter cached: the laws are evaluated afresh at the step's commands
        probe._head[:] = [s[0], u0, math.nan, math.nan, 0.0]
        probe._state[:n_phys] = s[n_head:n_head + n_phys]
        probe._state[n_phys:] = s[n_head + n_phys:] + work0
        load = probe.step(float(u[0]), float(u[1]), held, dt)
        new = np.concatenate([[probe._head[0], probe._current(float(u[2]))], [probe._head[1]] if filtered else [],
                              probe._state[:n_phys], probe._state[n_phys:] - work0])
        last[:] = [key, (load, new)]
        return load, new

    def updfcn(t, s, u, _params):
        return stepped(s, u)[1]

    def outfcn(t, s, u, _params):
        return stepped(s, u)[0]

    labels = ["displacement_last", "command_held"] + (["command_filtered"] if filtered else [])
    labels += list(model.state_names) + [f"work_{k}" for k in range(work0.size)]
    return control.NonlinearIOSystem(updfcn, outfcn, name=name, inputs=["displacement", "velocity", "current"],
                                     outputs=["load"], states=labels, dt=dt)
