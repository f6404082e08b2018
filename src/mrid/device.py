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

from . import _device_kernels as K
from .current_laws import OUT_OF_RANGE
from .envelope import warn_history
from .exceptions import ExtrapolationError, InputError
from .models import velocity_from_displacement

if TYPE_CHECKING:  # pragma: no cover
    from .tables import ParameterTable  # the device reads a table; tables imports the device

_KINDS = {"bouc-wen": K.BOUC_WEN, "dahl": K.DAHL, "spencer": K.SPENCER, "bingham": K.BINGHAM,
          "tanh": K.TANH}
#: internal states of each model, in ``MRDevice.state`` order
STATE_NAMES = {"bouc-wen": ("z",), "dahl": ("z",), "spencer": ("y", "z"), "bingham": (), "tanh": ()}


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
    the discretisation of the seed-arm validator (``coil_time_constant``).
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
            i0 = float(command[0]) if self.initial is None else float(self.initial)
            K.coil_lag_into(out, time, command, float(self.tau), i0)
        return out


class LawArrays(NamedTuple):
    """A table's current laws as piecewise cubics (see :mod:`mrid._device_kernels`)."""

    knots: np.ndarray
    coef: np.ndarray
    vary: np.ndarray
    params: np.ndarray


def law_arrays(table, method: str | None = None) -> LawArrays:
    """Piecewise-cubic coefficients of every parameter's current law on the table's currents."""
    method = method or table.method
    cur = table.currents
    names = table.parameter_names
    if cur.size == 1:
        knots = np.array([cur[0], cur[0] + 1.0])
    else:
        knots = cur.copy()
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
    params = np.array([table.values[n][0] for n in names], dtype=float)
    vary_arr = np.array(vary, dtype=np.int64)
    if vary:
        K.law_values_into(params, knots, coef, vary_arr, float(cur[0]))
    return LawArrays(knots, coef, vary_arr, params)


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


def _checked_currents(table, current: np.ndarray, policy: str, method: str | None) -> np.ndarray:
    """Apply the out-of-range policy to currents [A], as ``table.parameters_at`` does.

    Also for a table whose parameters do not vary with current (its range is still the
    range it was measured over); extrapolated values must stay within the parameters'
    bounds (ComputationError otherwise, as ``parameters_at``).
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


def _kind(table) -> int:
    if table.model_name not in _KINDS:
        raise InputError(f"mrid.device does not know model {table.model_name!r}")
    return _KINDS[table.model_name]


def simulate(table, time: Any, displacement: Any, current: Any, *, velocity: Any = None,
             coil: CoilLag | None = None, method: str | None = None, out_of_range: str | None = None,
             clamp: bool = False, envelope: bool = True) -> np.ndarray:
    """The load of a table's model along a displacement history under a current history.

    Parameters
    ----------
    table : ParameterTable
        The fitted (or published) device.
    time : array_like
        Sample times, strictly increasing [s].
    displacement : array_like
        Displacement at the samples [rad] (rotary) or [m] (linear); linear between samples.
    current : float or array_like
        Commanded coil current [A], one value or one per sample (held over the step
        that ends at the sample).
    velocity : array_like, optional
        Velocity at the samples [rad/s] or [m/s]; finite differences of the
        displacement when None (as ``model.torque``).
    coil : CoilLag, optional
        First-order coil between command and current; none (the current is the command)
        when None.
    method : str, optional
        Current law; the table's default when omitted.
    out_of_range : {"refuse", "clamp", "extrapolate"}, optional
        Policy for currents outside the table (the table's default when omitted).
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
    ComputationError
        Extrapolated parameters outside their bounds (e.g. a negative alpha).
    ModelError
        Time not strictly increasing, non-finite or mismatched arrays.

    Notes
    -----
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
    laws = law_arrays(table, method)
    i = _checked_currents(table, i, _policy(table, out_of_range, clamp), method)
    if envelope:  # after the checks that raise: a refused history is not also warned about
        warn_history(table, command, x, v)
    kind = _kind(table)
    out = np.empty_like(x)
    state = _initial_state(kind, float(x[0]) if x.size else 0.0)
    if x.size == 0:
        return out
    if kind == K.BOUC_WEN:
        K.bouc_wen_simulate_into(out, state, laws.knots, laws.coef, laws.vary, laws.params.copy(), x, v, i)
    elif kind == K.SPENCER:
        K.spencer_simulate_into(out, state, laws.knots, laws.coef, laws.vary, laws.params.copy(), t, x, v, i)
    else:
        K.simulate_into(out, kind, state, np.zeros(10), laws.knots, laws.coef, laws.vary, laws.params.copy(),
                        t, x, v, i)
    return out


def _inputs(time: Any, displacement: Any, velocity: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contiguous float arrays, checked in one compiled pass (finite; time strictly increasing)."""
    from .exceptions import ModelError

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
    bad = K.first_bad_sample(t, x, v)
    if bad >= 0:
        if bad > 0 and math.isfinite(t[bad]) and not t[bad] > t[bad - 1]:
            raise ModelError(f"time must be strictly increasing (sample {bad})")
        raise ModelError(f"time, displacement or velocity is not finite at sample {bad}")
    return t, x, v


def _initial_state(kind: int, displacement: float) -> np.ndarray:
    """[last displacement, last current (none), y or z, z]: Spencer's y starts relaxed at x."""
    state = np.array([displacement, math.nan, 0.0, 0.0])
    if kind == K.SPENCER:
        state[2] = displacement
    return state


class CompiledDevice(NamedTuple):
    """A device's arrays for :func:`mrid._device_kernels.device_step` in users' numba loops.

    Call ``step(kind, state, scratch, knots, coef, vary, params, x, v, current, dt)``
    inside an ``@numba.njit`` function; ``state`` is updated in place.
    """

    step: Any
    kind: int
    state: np.ndarray
    scratch: np.ndarray
    knots: np.ndarray
    coef: np.ndarray
    vary: np.ndarray
    params: np.ndarray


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

    Notes
    -----
    ``step`` is a thin Python wrapper around a numba function called with scalars and
    preallocated arrays (no allocation per step).  For a loop that is itself compiled,
    take :attr:`compiled` and call its ``step`` from ``numba.njit`` code.
    """

    def __init__(self, table: ParameterTable, *, method: str | None = None, out_of_range: str | None = None,
                 clamp: bool = False, displacement: float = 0.0):
        self.table = table
        self.model_name = table.model_name
        self._kind = _kind(table)
        self._laws = law_arrays(table, method)
        self._policy = _policy(table, out_of_range, clamp)
        self._lo, self._hi = table.current_range
        self._check = table.currents.size > 1  # constant laws too: the table's range is where it was measured
        self._one = table.currents.size == 1
        self._params = self._laws.params.copy()
        self._scratch = np.zeros(10)
        self._state = _initial_state(self._kind, float(displacement))
        self._step = K.device_step

    # ---- state ------------------------------------------------------------------------
    def reset(self, displacement: float = 0.0) -> None:
        """Back to the initial state at ``displacement`` [rad or m] (z = 0, Spencer's y relaxed)."""
        self._state[:] = _initial_state(self._kind, float(displacement))

    @property
    def state(self) -> dict[str, float]:
        """Last displacement [rad or m], last current [A] (NaN before the first step), internal states."""
        names = STATE_NAMES[self.model_name]
        out = {"displacement": float(self._state[0]), "current": float(self._state[1])}
        out.update({n: float(self._state[2 + k]) for k, n in enumerate(names)})
        return out

    def copy(self) -> MRDevice:
        """An independent device in the same state."""
        new = object.__new__(MRDevice)
        new.__dict__.update(self.__dict__)
        new._params = self._params.copy()
        new._scratch = self._scratch.copy()
        new._state = self._state.copy()
        return new

    @property
    def compiled(self) -> CompiledDevice:
        """The numba step and this device's arrays (shared: stepping them moves this device)."""
        law = self._laws
        return CompiledDevice(self._step, self._kind, self._state, self._scratch, law.knots, law.coef,
                              law.vary, self._params)

    # ---- stepping ---------------------------------------------------------------------
    def _current(self, current: float) -> float:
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
        if not math.isfinite(current):
            raise InputError(f"current must be finite, got {current} A")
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
            Coil current held over the step [A].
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
        return self._step(self._kind, self._state, self._scratch, law.knots, law.coef, law.vary, self._params,
                          float(displacement), float(velocity), current, float(dt))

    def loads_at(self, currents: Sequence[float] | np.ndarray, displacement: float, velocity: float,
                 dt: float) -> np.ndarray:
        """The load the next step would give at each of ``currents`` [A]; the state is unchanged."""
        cur = np.array([self._current(float(c)) for c in np.atleast_1d(currents)])
        out = np.empty(cur.size)
        law = self._laws
        K.trial_loads_into(out, cur, self._kind, self._state, self._scratch, law.knots, law.coef, law.vary,
                           self._params, float(displacement), float(velocity), float(dt))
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
        Bouc-Wen with shared A, beta, gamma, n: z after the step does not depend on the
        current, and the load ``c(I)*v + alpha(I)*z + f0(I)`` is a cubic in I on each interval of
        the table, split into monotone pieces and solved to rounding (compiled).  Other
        models: the load is tabulated on 16 points per interval and each sign change
        refined by Brent's method (to 1e-12 A).
        """
        lo, hi = self._bounds(bounds)
        if lo == hi:
            return lo
        last = self._state[1] if math.isfinite(self._state[1]) else lo
        law = self._laws
        if self._kind == K.BOUC_WEN and set(law.vary.tolist()) <= {0, 1, 6}:  # alpha, c, f0 vary
            p = self._params
            z = K.bouc_wen_advance(self._state[2], displacement - self._state[0], p[2], p[3], p[4], p[5])
            if self._policy == "refuse" and self.table.currents.size > 1:
                self._current(lo), self._current(hi)  # bounds outside the table: refused as a step would be
            elif self._policy == "clamp":
                lo, hi = max(lo, self._lo), min(hi, self._hi)
            f0_varies = 6 in law.vary.tolist()
            target = float(load) - (0.0 if f0_varies else p[6])  # a shared offset f0 just shifts the load
            return float(K.linear_in_laws_current_for(law.knots, law.coef, 0, 1, 6, z, float(velocity),
                                                      1.0 if f0_varies else 0.0, target, lo, hi, last))
        roots, cands = self._bracketed_roots(load, displacement, velocity, dt, lo, hi)
        if roots:
            return float(min(roots, key=lambda r: (abs(r - last), r)))
        loads = self.loads_at(cands, displacement, velocity, dt)
        return float(cands[int(np.argmin(np.abs(loads - load)))])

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
        ``method``, ``out_of_range``, ``clamp`` as in :class:`MRDevice`.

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


def _rates(kind: int, p: np.ndarray, s: np.ndarray, x: float, v: float) -> list[float]:
    """Time derivatives of the internal states (seed Eq. 3, Spencer 1997, Dahl)."""
    if kind == K.BOUC_WEN:
        z = s[0]
        zn = abs(z) ** p[5]
        return [-p[4] * abs(v) * z * zn / abs(z) - p[3] * v * zn + p[2] * v if z != 0.0 else p[2] * v]
    if kind == K.DAHL:
        return [p[4] * (v - abs(v) * s[0])]
    if kind == K.SPENCER:
        y, z = s
        ydot = (p[0] * z + p[1] * v + p[3] * (x - y)) / (p[1] + p[2])
        r = v - ydot
        zn = abs(z) ** p[9]
        zdot = -p[8] * abs(r) * z * zn / abs(z) - p[7] * r * zn + p[6] * r if z != 0.0 else p[6] * r
        return [ydot, zdot]
    return []


def to_iosys(table, name: str | None = None, **options: Any):
    """The table's model as a python-control ``NonlinearIOSystem``.

    Parameters
    ----------
    table : ParameterTable
    name : str, optional
        System name (python-control's default when None).
    **options
        ``method``, ``out_of_range``, ``clamp`` as in :class:`MRDevice`.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``displacement`` [rad or m], ``velocity`` [rad/s or m/s], ``current`` [A];
        output ``load`` [N*m or N]; states the model's internal variables
        (:data:`STATE_NAMES`: Bouc-Wen and Dahl ``z``, Spencer ``y, z``; none for the
        memoryless Bingham and tanh models).  Give displacement and velocity
        consistently (velocity = d displacement/dt): the states follow the velocity,
        the output uses both.

    Notes
    -----
    The continuous-time equations of the model, integrated by python-control's
    ``solve_ivp``; Bouc-Wen with a large beta and Spencer's model are stiff (pass
    ``solve_ivp_method="LSODA"`` or ``"Radau"`` to ``input_output_response``).  Requires
    the optional dependency ``mrid[control]``.
    """
    try:
        import control
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("to_iosys needs python-control: pip install 'mrid[control]'") from None
    dev = MRDevice(table, **options)
    kind = dev._kind
    law = dev._laws
    params = law.params.copy()

    def at(current: float) -> np.ndarray:
        K.law_values_into(params, law.knots, law.coef, law.vary, dev._current(float(current)))
        return params

    def updfcn(t, s, u, _params):
        return np.array(_rates(kind, at(u[2]), np.atleast_1d(s), float(u[0]), float(u[1])))

    def outfcn(t, s, u, _params):
        probe = _initial_state(kind, float(u[0]))
        s = np.atleast_1d(s)
        probe[2:2 + s.size] = s
        return K.device_step(kind, probe, np.zeros(10), law.knots, law.coef, law.vary, at(u[2]).copy(),
                             float(u[0]), float(u[1]), dev._current(float(u[2])), 0.0)

    states = list(STATE_NAMES[table.model_name])
    return control.NonlinearIOSystem(updfcn if states else None, outfcn, name=name,
                                     inputs=["displacement", "velocity", "current"], outputs=["load"],
                                     states=states or None)
