"""The common interface of mrid's hysteresis models: parameters declared once, as data.

A model class declares

* ``parameters``: a tuple of :class:`ParameterSpec` (name, unit, default, bounds,
  typical scale, whether it usually varies with current, description);
* ``linear``: the names of the parameters the output is linear in, given the others;
* ``design(time, displacement, velocity, **nonlinear_params) -> (offset, basis)``
  with ``output = offset + basis @ [linear parameters in declared order]``, the
  contract the variable-projection fits of :mod:`mrid.fitting` rely on;
* ``_evaluate(time, displacement, velocity, state0, params)``: the output itself;

and, next to its equations, what a fit needs to know about it (read by
:mod:`mrid.fitting`, which never names a model):

* ``gauge``: parameters held fixed unless the user frees them (Bouc-Wen: A = 1, n = 2);
* ``search``: :class:`SearchTransform` objects re-parametrising some nonlinear
  parameters for the search (their coordinates, bounds and start grid);
* ``warm_start_model`` / ``warm_starts``: a simpler model whose quick fit gives starts;
* ``invariants_of``: gauge-invariant quantities, vectorised over currents;
* ``check_admissible``: the admissible region (a ModelError outside it);
* ``load_offset``: the parameter carrying an additive load offset (``f0``);
* ``default_constraints`` / ``default_laws``: ties and laws in current applied by a
  fit unless the user gives others (none in the bundled models);
* ``fit_diagnostics``: warnings about a fitted shape (degenerate hysteresis, a
  smoothing or yield scale outside the data's range), by the user's parameter names.

Instances validate their parameters on construction (unknown names and values
outside the bounds raise :class:`~mrid.exceptions.ModelError` naming the parameter)
and are immutable: :meth:`HysteresisModel.with_params` returns a new one.

An instance from :meth:`mrid.tables.ParameterTable.model` also carries the table's
operating envelope at its current (:attr:`HysteresisModel.envelope`, a
:class:`mrid.envelope.ModelEnvelope`): its ``torque``/``force`` then warns
(:class:`~mrid.envelope.EnvelopeWarning`) for an input beyond it.  The fits never
evaluate instances (they call the classmethods ``design`` and ``_evaluate``), so the
check costs them nothing.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ModelError, SimulationError


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one model parameter.

    Parameters
    ----------
    name : str
        Canonical name, the keyword of the model's constructor.
    unit : str
        SI unit of the value for a rotary device, e.g. ``"N*m*s/rad"``; ``"1"`` for
        dimensionless.  For a linear device read N for N*m and m for rad
        (:func:`mrid.tables.concrete_unit`).
    default : float
        Value used when the parameter is not given [``unit``].
    lower, upper : float
        Inclusive bounds; ``-inf``/``inf`` when unbounded [``unit``].
    scale : float
        Typical magnitude, for scaling the fit variables [same unit as the value].
    per_current : bool
        True when the parameter usually varies with the coil current (fitted per
        current), False when it is usually shared across currents.
    description : str
        One line saying what the parameter is.
    """

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    scale: float
    per_current: bool
    description: str

    def check(self, value: Any, model: str) -> float:
        """Return ``value`` as a float, or raise ModelError if it is not finite or out of bounds."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ModelError(
                f"{model}: parameter {self.name!r} must be a number, got {value!r}"
            ) from None
        if not math.isfinite(v):
            raise ModelError(f"{model}: parameter {self.name!r} must be finite, got {v!r}")
        if v < self.lower or v > self.upper:
            raise ModelError(
                f"{model}: parameter {self.name!r} = {v!r} is outside its bounds "
                f"[{self.lower:g}, {self.upper:g}] [{self.unit}]"
            )
        return v


def _strictly_increasing(t: np.ndarray) -> bool:
    # numpy, not a numba loop: a Bouc-Wen fit then imports no compiler (issue 12)
    return bool(np.all(t[1:] > t[:-1]))


def _as_series(name: str, values: Any, n: int | None = None) -> np.ndarray:
    arr = np.ascontiguousarray(values, dtype=float)
    if arr.ndim != 1:
        raise ModelError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ModelError(f"{name} has {arr.shape[0]} samples, displacement has {n}")
    if not np.isfinite(arr).all():
        i = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ModelError(f"{name} is not finite ({float(arr[i])}) at sample {i}")
    # issue 12: always a read-only view, so that the numba kernels see one array type
    # (a readonly and a writable input would compile every kernel twice on a first run)
    arr = arr.view()
    arr.flags.writeable = False
    return arr


def velocity_from_displacement(time: Any, displacement: Any) -> np.ndarray:
    """Velocity from sampled displacement by second-order finite differences.

    Parameters
    ----------
    time : array_like
        Sample times, strictly increasing, possibly non-uniform [s].
    displacement : array_like
        Displacement at the samples [rad] or [m].

    Returns
    -------
    numpy.ndarray
        Velocity at the samples [rad/s] or [m/s].

    Notes
    -----
    The same values as ``numpy.gradient(displacement, time, edge_order=2)``:
    central three-point differences weighted for the non-uniform spacing inside,
    one-sided second-order differences at both ends (first order when there are
    only two samples).  Computed by a compiled loop that allocates only the result,
    so it fits the memory budget of long records.
    """
    x = _as_series("displacement", displacement)
    t = _as_series("time", time, x.shape[0])
    if x.shape[0] < 2:
        raise ModelError(f"need at least 2 samples to differentiate, got {x.shape[0]}")
    if not _strictly_increasing(t):
        raise ModelError("time must be strictly increasing")
    from ._gradient_kernel import gradient_into  # numba, imported on first use

    out = np.empty_like(x)
    gradient_into(out, t, x)
    return out


def scale_warning(label: str, scale: Any, limit: Any, what: str, consequence: str) -> list[str]:
    """One warning when a fitted scale exceeds the data's ``limit`` at some current, else none.

    For :meth:`HysteresisModel.fit_diagnostics`: ``label`` names the scale in the
    user's parameters (``"v_smooth"``, ``"1/beta"``), ``what`` the data's limit
    (``"top velocity"``), ``consequence`` what the fit then does.
    """
    scale, limit = np.asarray(scale, dtype=float), np.asarray(limit, dtype=float)
    bad = scale > limit
    if not bad.any():
        return []
    k = int(np.flatnonzero(bad)[0])
    return [f"{label} = {scale[k]:.3g} is above the data's {what} {limit[k]:.3g}: {consequence}"]


class SearchTransform:
    """A joint re-parametrisation of some of a model's nonlinear parameters for the fit.

    The fit searches coordinates ``u`` instead of the parameters ``params`` when all of
    them are free and equally shared; subclasses implement the maps, the bounds and
    the start grid.  ``x_scale`` is the median displacement amplitude of the fitted
    records [rad] or [m], for coordinates that are scaled by the data.

    Attributes
    ----------
    params : tuple of str
        The model parameters replaced, in order.
    coordinates : tuple of str
        One identifier per coordinate (solver variable names).
    labels : tuple of str
        What each coordinate is, in the user's parameter names (for reports).
    scales : tuple of float
        Typical magnitude of each coordinate.
    """

    params: tuple[str, ...] = ()
    coordinates: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    scales: tuple[float, ...] = ()

    def bounds(self, specs: Mapping[str, ParameterSpec], x_scale: float) -> list[tuple[float, float]]:
        """Bounds of each coordinate, from the parameters' declared bounds."""
        raise NotImplementedError

    def to_values(self, u: Sequence[float], x_scale: float) -> tuple[float, ...]:
        """Parameter values from coordinates."""
        raise NotImplementedError

    def from_values(self, values: Sequence[float], x_scale: float) -> tuple[float, ...]:
        """Coordinates from parameter values (inverse of :meth:`to_values`)."""
        raise NotImplementedError

    def valid_start(self, values: Sequence[float]) -> tuple[float, ...]:
        """Values that :meth:`from_values` can map (default values may not be)."""
        return tuple(values)

    def grid(self, bounds: Sequence[tuple[float, float]]) -> list[tuple[float, ...]]:
        """Start grid over the coordinates (crossed with the other starts by the fit)."""
        return []

    def difference_reference(self, values: Sequence[float]) -> float:
        """Magnitude below which finite-difference steps of these parameters do not shrink."""
        return 0.0


class HysteresisModel:
    """Base class of mrid's hysteresis models (see the module docstring).

    Parameters
    ----------
    **params : float
        Parameter values by name; missing ones take their declared default.

    Raises
    ------
    ModelError
        For an unknown parameter name, a non-finite value or one outside its bounds,
        or a combination the model does not admit.
    """

    #: registry name, e.g. ``"bouc-wen"``
    name: ClassVar[str] = ""
    #: the parameters, declared once
    parameters: ClassVar[tuple[ParameterSpec, ...]] = ()
    #: the parameters the output is linear in (given the others), in basis order
    linear: ClassVar[tuple[str, ...]] = ()
    #: names of the internal state variables, in ``state0`` order
    state_names: ClassVar[tuple[str, ...]] = ()
    #: the model's equations in plain text, with their source (stamped into parameter tables)
    equations: ClassVar[str] = ""

    # -- fitting hooks (read by mrid.fitting) --------------------------------------
    #: parameters held at these values by a fit unless freed (the gauge) [SI]
    gauge: ClassVar[Mapping[str, float]] = {}
    #: re-parametrisations of the nonlinear parameters for the search
    search: ClassVar[tuple[SearchTransform, ...]] = ()
    #: the parameter that carries an additive load offset (``"f0"``), None for a model
    #: without one; a model whose equations already hold an offset names that parameter
    #: (Spencer: ``"x0"`` of ``k1*(x - x0)``) so that none is added twice.  Diagnostics
    #: read it: an offset consistent with 0 is an answer, not a poorly identified value.
    load_offset: ClassVar[str | None] = None
    #: what a displacement zero (a sensor zero that differs from record to record) does to
    #: the output: ``"none"``, nothing (the displacement enters only through its changes:
    #: Bouc-Wen, Bingham); ``"load"``, it adds a constant load (it enters only through a
    #: stiffness, ``k*(x - x0)``: Dahl, Spencer), which a load zero per record absorbs;
    #: ``"shape"``, it changes the loop (the displacement enters nonlinearly: tanh's
    #: ``sgn(x)``).  Read by per-record zeros (docs/fitting.md, "Zeros per record").
    displacement_zero: ClassVar[str] = "shape"
    #: ties a fit applies unless the user gives others (name -> lmfit ``expr``); none by
    #: default, so a plain fit is the model as published (docs/fitting.md, "Defaults")
    default_constraints: ClassVar[Mapping[str, str]] = {}
    #: laws in current a fit applies unless the user gives others (name -> law form)
    default_laws: ClassVar[Mapping[str, str]] = {}
    #: SI units (rotary) of the quantities :meth:`invariants_of` returns
    invariant_units: ClassVar[Mapping[str, str]] = {}
    #: samples per excitation cycle the model's fastest feature needs in the decimated
    #: sketch a fit's start grid and multi-start searches run on (the polish then runs on
    #: every sample) [1/cycle]
    sketch_samples_per_cycle: ClassVar[int] = 50
    #: extra keywords of :meth:`design` (and ``design_sensitivities``) for the sketch's
    #: searches, e.g. a looser integrator tolerance; the polish uses the defaults
    search_options: ClassVar[Mapping[str, Any]] = {}
    #: exact derivatives of the design for the outer search: a classmethod with the
    #: contract of :mod:`mrid.models._sensitivities`, or None (central differences)
    design_sensitivities: ClassVar[Any] = None
    # -- the one compiled step (issue 20; contract in mrid.models._stepping) ----------
    #: parameter names in the order the model's compiled step reads them; empty: the
    #: declared order
    step_parameters: ClassVar[tuple[str, ...]] = ()
    #: slots the step keeps after the states between calls (Spencer: the integrator's
    #: last step size and its tolerance), not part of the physical state
    step_work: ClassVar[int] = 0
    #: parameters that take a law in the command in a fit of varying-command tests unless
    #: the user says otherwise (mrid.fitting.varying); None: those declared per_current
    command_laws: ClassVar[tuple[str, ...] | None] = None

    #: the operating envelope at this instance's current (:class:`mrid.envelope.ModelEnvelope`),
    #: set by :meth:`mrid.tables.ParameterTable.model`; None (a model built directly): no check
    envelope: Any = None

    @classmethod
    def warm_start_model(cls, free: set[str]) -> str | None:
        """Registry name of a simpler model whose quick fit gives starts, or None.

        Parameters
        ----------
        free : set of str
            The parameters the fit searches (not fixed, not linear).
        """
        return None

    @classmethod
    def warm_starts(cls, seed: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
        """Start sets from the warm-start model's fitted values (name -> one per current) [SI]."""
        return []

    @classmethod
    def invariants_of(cls, params: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Gauge-invariant quantities from parameter values (arrays over currents) [SI].

        Models without a gauge return an empty dict.
        """
        return {}

    @classmethod
    def fit_diagnostics(cls, values: Mapping[str, np.ndarray], currents: np.ndarray,
                        scales: Mapping[str, np.ndarray]) -> list[str]:
        """Warnings about a fitted shape, in the user's parameter names (none by default).

        Parameters
        ----------
        values : mapping of str to ndarray
            Every parameter at every fitted current [SI].
        currents : ndarray
            The fitted currents [A].
        scales : mapping of str to ndarray
            Per current, from the fitted data: ``amplitude`` (half peak-to-peak
            displacement) [rad or m], ``top_velocity`` [rad/s or m/s], ``step`` (median
            displacement change between samples) [rad or m].
        """
        return []

    # -- the compiled step (read by mrid.device, the fits of a varying command, python-control)
    @classmethod
    def step_kernel(cls) -> Any:
        """The model's compiled step, a numba ``cfunc`` (:mod:`mrid.models._stepping`).

        Imported on first use (a fit at constant current needs no compiler).  A model
        without one cannot be simulated under a current history, stepped or inverted.
        """
        raise ModelError(f"model {cls.name!r} declares no compiled step (HysteresisModel.step_kernel)")

    @classmethod
    def step_order(cls) -> tuple[str, ...]:
        """:attr:`step_parameters`, or the declared order when the model gives none."""
        return cls.step_parameters or cls.parameter_names()

    @classmethod
    def initial_state(cls, displacement: float, state0: Any = None) -> np.ndarray:
        """The step's state array at rest at ``displacement`` [rad or m]: the internal states
        (``state0``, zeros when None) followed by :attr:`step_work` work slots (zeros)."""
        out = np.zeros(len(cls.state_names) + cls.step_work)
        out[:len(cls.state_names)] = cls._state0(state0)
        return out

    @classmethod
    def state_rates(cls, params: Mapping[str, float], state: np.ndarray, displacement: float,
                    velocity: float) -> np.ndarray:
        """Time derivatives of the internal states for continuous-time simulation (python-control).

        Parameters
        ----------
        params : mapping
            Parameter values by name [SI].
        state : ndarray
            The internal states, :attr:`state_names` order.
        displacement, velocity : float
            [rad or m], [rad/s or m/s].

        Returns
        -------
        ndarray
            d(state)/dt, same units per second.  A model without states returns an empty array.
        """
        if cls.state_names:
            raise ModelError(f"model {cls.name!r} declares no continuous-time state equations (state_rates)")
        return np.zeros(0)

    @classmethod
    def check_all(cls, params: Mapping[str, Any], where: str = "") -> dict[str, float]:
        """Validate a complete parameter set (bounds and admissible region); ModelError naming
        ``where`` (e.g. the current) otherwise."""
        try:
            return cls._validated(params)
        except ModelError as exc:
            raise ModelError(f"{exc}{' ' + where if where else ''}") from None

    def __init__(self, **params: float) -> None:
        self._params = self._validated(params)

    # -- declaration helpers -------------------------------------------------------
    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the parameters in declared order."""
        return tuple(p.name for p in cls.parameters)

    @classmethod
    def spec(cls, name: str) -> ParameterSpec:
        """The :class:`ParameterSpec` of parameter ``name``."""
        for p in cls.parameters:
            if p.name == name:
                return p
        raise ModelError(
            f"{cls.__name__}: unknown parameter {name!r} "
            f"(expected one of {', '.join(cls.parameter_names())})"
        )

    @classmethod
    def nonlinear(cls) -> tuple[str, ...]:
        """Names of the parameters that are not in :attr:`linear`, in declared order."""
        return tuple(n for n in cls.parameter_names() if n not in cls.linear)

    @classmethod
    def _validated(cls, params: Mapping[str, Any], *, only: tuple[str, ...] | None = None) -> dict:
        allowed = cls.parameter_names() if only is None else only
        for key in params:
            if key not in allowed:
                cls.spec(key)  # raises for an unknown name
                raise ModelError(
                    f"{cls.__name__}: parameter {key!r} is linear and not an argument here"
                )
        out: dict[str, float] = {}
        for p in cls.parameters:
            if p.name in allowed:
                out[p.name] = p.check(params.get(p.name, p.default), cls.__name__)
        cls.check_admissible(out)
        return out

    @classmethod
    def check_admissible(cls, params: dict[str, float]) -> None:
        """Raise ModelError for a combination of values the model does not admit.

        The model's admissible region beyond the per-parameter bounds (Bouc-Wen:
        beta + gamma >= 0); ``params`` may hold only some parameters (a model's
        ``design`` validates its nonlinear ones alone).  A fit treats the region's
        edge as a wall.
        """

    # -- instance API --------------------------------------------------------------
    @property
    def params(self) -> dict[str, float]:
        """The parameter values by name (a copy)."""
        return dict(self._params)

    def with_params(self, **changes: float) -> HysteresisModel:
        """A new model of the same class with some parameters changed (the envelope kept).

        The envelope describes the data the table was fitted on at this current, which
        a change of parameters (or of gauge, :meth:`BoucWen.to_gauge`) does not change.
        """
        return type(self)(**{**self._params, **changes}).with_envelope(self.envelope)

    def with_envelope(self, envelope: Any) -> HysteresisModel:
        """A copy that warns beyond ``envelope`` (a :class:`mrid.envelope.ModelEnvelope`; None: never)."""
        new = copy.copy(self)
        new.envelope = envelope
        return new

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description: ``{"model": name, "params": {...}, "units": {...}}``.

        ``units`` (the SI unit of each parameter) is informative; :meth:`from_dict`
        ignores it.
        """
        return {
            "model": self.name,
            "params": dict(self._params),
            "units": {p.name: p.unit for p in self.parameters},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HysteresisModel:
        """Inverse of :meth:`to_dict`; on the base class the ``"model"`` key picks the class."""
        try:
            name = data["model"]
            params = data["params"]
        except (KeyError, TypeError):
            raise ModelError("model description needs the keys 'model' and 'params'") from None
        model_cls = get_model(name)
        if cls is not HysteresisModel and not issubclass(model_cls, cls):
            raise ModelError(f"description is of model {name!r}, not {cls.name!r}")
        return model_cls(**params)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self._params.items())
        return f"{type(self).__name__}({args})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other._params == self._params  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), tuple(self._params.items())))

    def torque(
        self, time: Any, displacement: Any, velocity: Any = None, state0: Any = None
    ) -> np.ndarray:
        """Torque [N*m] (or force [N]) along a displacement history.

        Parameters
        ----------
        time : array_like
            Sample times, strictly increasing [s].
        displacement : array_like
            Displacement at the samples [rad] or [m]; linear between samples.
        velocity : array_like, optional
            Velocity at the samples [rad/s] or [m/s]; when None it is computed by
            :func:`velocity_from_displacement`.
        state0 : sequence of float, optional
            Initial internal state, in :attr:`state_names` order; zeros when None.

        Returns
        -------
        numpy.ndarray
            The output at every sample [N*m] or [N].

        Warns
        -----
        EnvelopeWarning
            Only for a model from a table with an envelope (:attr:`envelope`): the
            displacement range or peak |velocity| leaves the fitted envelope at the
            model's current by more than 10 % (one line per call).
        """
        t, x, v = self._inputs(time, displacement, velocity)
        self._check_envelope(x, v)
        s0 = self._state0(state0)
        out = self._evaluate(t, x, v, s0, self._params)
        if not np.all(np.isfinite(out)):  # e.g. time steps of 1e300 s overflow the velocity
            k = int(np.argmax(~np.isfinite(out)))
            raise SimulationError(f"{type(self).__name__}: output is not finite at sample {k} "
                                  f"(t = {float(t[k]):g} s); check the time and displacement ranges")
        return out

    def force(
        self, time: Any, displacement: Any, velocity: Any = None, state0: Any = None
    ) -> np.ndarray:
        """Alias of :meth:`torque` for linear devices: force [N]."""
        return self.torque(time, displacement, velocity, state0)

    # -- helpers for subclasses ----------------------------------------------------
    def _check_envelope(self, x: np.ndarray, v: np.ndarray) -> None:
        """Warn for an input beyond the carried envelope (a subclass's own ``torque`` calls this too)."""
        if self.envelope is not None:
            self.envelope.warn(x, v)

    @classmethod
    def _inputs(cls, time: Any, displacement: Any, velocity: Any) -> tuple[np.ndarray, ...]:
        x = _as_series("displacement", displacement)
        t = _as_series("time", time, x.shape[0])
        if not _strictly_increasing(t):
            raise ModelError("time must be strictly increasing")
        if velocity is None:
            v = velocity_from_displacement(t, x) if x.shape[0] >= 2 else np.zeros_like(x)
        else:
            v = _as_series("velocity", velocity, x.shape[0])
        return t, x, v

    @classmethod
    def _state0(cls, state0: Any) -> np.ndarray:
        k = len(cls.state_names)
        if state0 is None:
            return np.zeros(k)
        s = np.atleast_1d(np.asarray(state0, dtype=float))
        if s.shape != (k,) or not np.isfinite(s).all():
            raise ModelError(
                f"{cls.__name__}: state0 must be {k} finite value(s) "
                f"({', '.join(cls.state_names) or 'none'}), got {state0!r}"
            )
        return s

    @classmethod
    def _design_params(cls, nonlinear_params: Mapping[str, Any]) -> dict[str, float]:
        """Validate the keyword arguments of ``design``: nonlinear parameters only."""
        return cls._validated(nonlinear_params, only=cls.nonlinear())

    @classmethod
    def _evaluate(
        cls, t: np.ndarray, x: np.ndarray, v: np.ndarray, state0: np.ndarray, p: dict
    ) -> np.ndarray:
        raise NotImplementedError

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, **nonlinear_params: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset [N*m] and basis of the output's linear parameters, given the others.

        ``output = offset + basis @ [params[name] for name in cls.linear]``.
        Missing nonlinear parameters take their defaults; passing a linear one raises.
        """
        raise NotImplementedError

    @classmethod
    def design_rows(cls, time: Any, displacement: Any, velocity: Any, rows_state: Mapping[str, Any],
                    rows_out: Mapping[str, Any], **options: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`design` with the nonlinear parameters given sample by sample (a varying command).

        Parameters
        ----------
        time, displacement, velocity : array_like
            [s], [rad or m], [rad/s or m/s] as in :meth:`torque`.
        rows_state, rows_out : mapping of str to float or ndarray
            Every nonlinear parameter: one value, or one per sample; ``rows_state`` over
            the step that ends at each sample (moves the state), ``rows_out`` at the
            sample (the output) [SI].
        **options
            ``state0`` and the model's keyword options of :meth:`initial_state` (Spencer: ``tol``).

        Notes
        -----
        By default from the model's compiled step (:meth:`step_kernel`): one run with the
        linear parameters at 0 gives the offset, one more per linear parameter (at 1) its
        column.  A model may override it with a cheaper form.
        """
        from ._stepping import run_rows_into

        t, x, v = cls._inputs(time, displacement, velocity)
        order = cls.step_order()
        n = max(x.shape[0], 1)
        state0 = options.pop("state0", None)

        def matrix(rows: Mapping[str, Any]) -> np.ndarray:
            out = np.zeros((n, len(order)))
            for j, name in enumerate(order):
                if name not in cls.linear:
                    out[:, j] = rows[name]
            return out

        ps, po = matrix(rows_state), matrix(rows_out)
        step = cls.step_kernel()

        def run(p_out: np.ndarray) -> np.ndarray:
            out = np.empty_like(x)
            state = np.ascontiguousarray(cls.initial_state(float(x[0]), state0, **options), dtype=float)
            run_rows_into(out, step, state, ps, p_out, t, x, v, float(x[0]))
            return out

        offset = run(po)
        columns = []
        for name in cls.linear:
            one = po.copy()
            one[:, order.index(name)] = 1.0
            columns.append(run(one) - offset)
        return offset, np.column_stack(columns) if columns else np.zeros((x.shape[0], 0))

    @classmethod
    def designs_records_together(cls, params: Mapping[str, float]) -> bool:
        """True when :meth:`design_records` evaluates records with these nonlinear
        parameters in one pass; the fit then calls it rather than :meth:`design` record
        by record on a thread pool."""
        return False

    @classmethod
    def design_records(
        cls, records: Sequence[tuple[Any, Any, Any]], params: Sequence[Mapping[str, float]],
        cache: dict | None = None, **options: Any,
    ) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`design` for several records ``(time, displacement, velocity)``, each with
        its nonlinear parameters; None for a record whose parameters are inadmissible.

        ``cache``: a dict the caller keeps while the records stay the same (a fit's
        problem); a model may keep there what the records alone decide.
        """
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for (t, x, v), p in zip(records, params, strict=True):
            try:
                out.append(cls.design(t, x, v, **p, **options))
            except (ModelError, ZeroDivisionError, FloatingPointError):
                out.append(None)
        return out

    @classmethod
    def design_many(
        cls, time: Any, displacement: Any, velocity: Any, points: Sequence[Mapping[str, float]],
        **options: Any,
    ) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`design` at many sets of nonlinear parameters (a fit's start grid).

        Returns one ``(offset, basis)`` per set, None for a set outside the admissible
        parameters.  A model may override it to share work between the sets
        (Bouc-Wen evaluates all its paths in one vectorised pass).
        """
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for p in points:
            try:
                out.append(cls.design(time, displacement, velocity, **p, **options))
            except (ModelError, ZeroDivisionError, FloatingPointError):
                out.append(None)
        return out


#: model name -> class; filled by :mod:`mrid.models.registry` (which imports the models, so
#: the base class reads the registry here without importing it)
MODELS: dict[str, type[HysteresisModel]] = {}


def get_model(name: str) -> type[HysteresisModel]:
    """The model class registered under ``name``.

    Raises
    ------
    ModelError
        For an unknown name; the message lists the valid ones.
    """
    try:
        return MODELS[name]
    except (KeyError, TypeError):
        raise ModelError(
            f"unknown model {name!r} (expected one of {', '.join(sorted(MODELS))})"
        ) from None
