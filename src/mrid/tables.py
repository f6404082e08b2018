"""Parameter tables: one row per current, current laws, import/export with metadata.

A :class:`ParameterTable` is what control studies load: ``table.model(0.35)``
returns a ready model at 0.35 A, whether the table came from a fit a second ago or
from a file written last year.

File formats (all round-trip exactly; see ``docs/formats.md``):

* JSON — ``{"format": "mrid-parameter-table", "format_version": 1, ..., "rows": [...]}``
  with one object per current holding ``current`` and every parameter in the
  model's own names (Bouc-Wen: ``alpha, c, A, beta, gamma``), their standard
  errors ``<name>_stderr`` and fit quality (``nrmse``).
* CSV — ``# key: <json>`` metadata lines, then a header whose columns carry their
  units in brackets (``alpha[N*m/rad]``); floats written with 17 significant digits.
* HDF5 — one dataset per column, metadata as JSON in the root attributes.

A fitted table also carries its operating envelope (:mod:`mrid.envelope`): per
current, the fitted data's displacement range, peak velocity and frequency range,
as the columns ``envelope_*`` with their units; tables without them still read.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from ._atomic import atomic_path, write_text_atomic
from .current_laws import METHODS, OUT_OF_RANGE, CurrentLaw, FittedLaw
from .envelope import ENVELOPE_COLUMNS, ModelEnvelope, envelope_at, envelope_excess
from .exceptions import ComputationError, InputError, ModelError, TableError
from .frozen import FrozenAttributes, thaw
from .limits import (
    MAX_TABLE_BYTES,
    MIN_CURRENT_STEP,
    attr_text,
    finite_number,
    hdf5_array,
    hdf5_declared_within,
    hdf5_members,
    json_loads,
    random_seed,
    regular_file,
    sample_count,
    samples_in_range,
)
from .units import COMMAND_UNITS, KIND_UNITS, command_name

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from .device import MRDevice
    from .models.base import HysteresisModel

FORMAT = "mrid-parameter-table"
FORMAT_VERSION = 1
QUALITY_COLUMNS = ("nrmse", "r2", "rmse", "n_records")


def _model_class(name: str) -> type[HysteresisModel]:
    from .models import get_model

    return get_model(name)


def concrete_name(name: str, kind: str) -> str:
    """A quantity's name for a device kind: ``yield_torque`` is ``yield_force`` for a linear device."""
    return name.replace("torque", "force") if kind == "linear" else name


def concrete_unit(unit: str, kind: str) -> str:
    """A parameter unit for a device kind: rotary units (N*m, rad) become N, m for linear."""
    if kind == "linear":
        return unit.replace("N*m", "N").replace("rad", "m")
    return unit


class ParameterTable(FrozenAttributes):
    """Model parameters tabulated against coil current (immutable).

    A table cannot be changed once built: its arrays are read-only, its mappings
    read-only views (:func:`mrid.frozen.freeze`), and assigning an attribute raises
    :class:`dataclasses.FrozenInstanceError`; so a current law it has cached never goes
    stale.  A changed table is a new table (:meth:`with_values`, :meth:`with_metadata`,
    :meth:`with_options`, :meth:`to_gauge`).

    Parameters
    ----------
    model : str
        Model name as known to :func:`mrid.models.get_model` (e.g. ``"bouc-wen"``).
    currents : array_like
        Coil currents, strictly increasing [A].
    values : mapping of str to array_like
        Every model parameter at every current, in SI (parameters shared across
        currents repeat their value).
    stderr : mapping, optional
        Standard errors of the values, same units; NaN where unknown.
    quality : mapping, optional
        Fit quality per current: ``nrmse`` [-], ``r2`` [-], ``rmse`` [N*m or N].
    kind : {"rotary", "linear"}
        Device kind; fixes the units of displacement (rad or m) and load (N*m or N).
    method : str
        Default current law, one of :data:`mrid.current_laws.METHODS`.
    out_of_range : {"refuse", "clamp", "extrapolate"}
        Default policy for currents outside the table.
    metadata : mapping, optional
        Provenance: gauge, source checksum, solver settings, ... (JSON-safe).
    envelope : mapping, optional
        Operating envelope per current (:data:`mrid.envelope.ENVELOPE_COLUMNS`):
        displacement min/max [rad or m], peak velocity [rad/s or m/s], frequency
        min/max [Hz]; None for a table not fitted on data (e.g. the seed's Table 1).
    laws : mapping, optional
        Laws in current fitted inside the fit (:func:`mrid.fitting.fit_global`,
        ``laws=``): parameter -> ``{"form": "poly2", "coefficients": {"I0": ..., ...}}``
        (coefficient suffixes of :class:`mrid.current_laws.LawForm`, SI).  Those
        parameters are evaluated by their law, exactly, whatever ``method``; the
        tabulated values must agree with the law at the tabulated currents.
    command_filter : mapping, optional
        The first-order filter between the command and the model, a state of the device
        (Spencer et al. 1997, ``du/dt = eta*(c - u)``): ``{"eta": rate [1/s],
        "eta_stderr": [1/s]}``; None: the command acts directly (a constant-current fit).

    Raises
    ------
    TableError
        A malformed table; also a default current law that leaves the model's admissible
        set between the tabulated currents (e.g. a poly2 law with gamma < 0 at 0.7 A),
        named by parameter and current.
    """

    def __init__(self, model: str, currents: Sequence[float] | np.ndarray,
                 values: Mapping[str, Sequence[float] | np.ndarray], *,
                 stderr: Mapping[str, Sequence[float] | np.ndarray] | None = None,
                 quality: Mapping[str, Sequence[float] | np.ndarray] | None = None,
                 kind: str = "rotary", method: str = "pchip", out_of_range: str = "refuse",
                 metadata: Mapping[str, Any] | None = None,
                 covariance: Mapping[str, Any] | None = None,
                 envelope: Mapping[str, Sequence[float] | np.ndarray] | None = None,
                 laws: Mapping[str, Any] | None = None, command_unit: str = "A",
                 command_filter: Mapping[str, Any] | None = None):
        cls = _model_class(model)
        self.model_name = model
        self.model_class = cls
        self.kind = kind
        if command_unit not in COMMAND_UNITS:
            raise TableError(f"parameter table: command unit must be 'A' (coil current) or 'V' (command "
                             f"voltage), got {command_unit!r}")
        self.command_unit = command_unit
        if kind not in ("rotary", "linear"):
            raise TableError(f"table kind must be 'rotary' or 'linear', got {kind!r}")
        if method not in METHODS:
            raise TableError(f"unknown interpolation {method!r} (expected one of {', '.join(METHODS)})")
        if out_of_range not in OUT_OF_RANGE:
            raise TableError(f"out_of_range must be one of {', '.join(OUT_OF_RANGE)}, got {out_of_range!r}")
        self.method = method
        self.out_of_range = out_of_range
        cur = np.asarray(currents, dtype=float).ravel()
        if cur.size == 0:
            raise TableError("parameter table has no rows")
        if not np.all(np.isfinite(cur)):
            raise TableError("parameter table: current is not finite")
        samples_in_range("current", cur, "parameter table", TableError, unit="A")
        if cur.size > 1 and np.any(np.diff(cur) <= 0):
            raise TableError("parameter table: currents must be strictly increasing and unique")
        if cur.size > 1 and float(np.diff(cur).min()) < MIN_CURRENT_STEP:
            k = int(np.argmin(np.diff(cur)))
            raise TableError(f"parameter table: currents {cur[k]:g} and {cur[k + 1]:g} A are closer than "
                             f"{MIN_CURRENT_STEP:g} A (mrid's smallest current step; wrong units?)")
        self.currents = cur
        names = [p.name for p in cls.parameters]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise TableError(f"parameter table: {', '.join(unknown)} is not a parameter of model "
                             f"{model!r} (its parameters: {', '.join(names)})")
        columns: dict[str, np.ndarray] = {}
        for name in names:
            if name not in values and name == cls.load_offset and cls.spec(name).default == 0.0:
                values = {**values, name: np.zeros(cur.shape)}  # no offset column: the seed's f0 = 0
            if name not in values:
                raise TableError(f"parameter table: column {name!r} of model {model!r} is missing")
            v = np.asarray(values[name], dtype=float).ravel()
            if v.shape != cur.shape:
                raise TableError(f"parameter table: column {name!r} has {v.size} values for {cur.size} currents")
            if not np.all(np.isfinite(v)):
                row = int(np.flatnonzero(~np.isfinite(v))[0])
                raise TableError(f"parameter table: {name} is not finite ({float(v[row])}) at current {cur[row]:g} A")
            columns[name] = v
        self.values: Mapping[str, np.ndarray] = columns
        self.stderr: dict[str, np.ndarray] = {n: np.full(cur.shape, np.nan) for n in names}
        for n, given in (stderr or {}).items():
            if n in self.stderr:
                self.stderr[n] = np.asarray(given, dtype=float).ravel()
        self.quality = {n: np.asarray(v, dtype=float).ravel() for n, v in (quality or {}).items()}
        self.metadata: Mapping[str, Any] = dict(metadata or {})
        self.envelope = _check_envelope(envelope, cur)
        # a table whose every row is admissible gives admissible models
        for k in range(cur.size):
            cls(**{n: float(self.values[n][k]) for n in names})
        self._laws: dict[tuple[str, str], CurrentLaw] = {}  # a cache: the values it reads are frozen
        if laws is not None and not isinstance(laws, Mapping):
            raise TableError(f"parameter table: laws must be an object (name -> law), got {type(laws).__name__}")
        self.fitted_laws = {n: self._fitted_law(n, d) for n, d in (laws or {}).items()}
        self.covariance = self._checked_covariance(covariance)
        self._command_filter = _checked_filter(command_filter)
        if cur.size > 1 and method in ("linear", "pchip", "poly1", "poly2", "poly3"):
            from .device import law_arrays  # the laws a device evaluates, checked between the currents

            try:
                law_arrays(self, method)
            except ModelError as exc:
                raise TableError(f"parameter table: {exc}") from None

        self._freeze("currents", "values", "stderr", "quality", "metadata", "envelope", "fitted_laws", "covariance")

    def _init_arguments(self) -> dict[str, Any]:
        """The constructor's arguments that rebuild this table, as plain (writeable) values."""
        return {"model": self.model_name, "currents": thaw(self.currents), "values": thaw(self.values),
                "stderr": thaw(self.stderr), "quality": thaw(self.quality), "kind": self.kind,
                "method": self.method, "out_of_range": self.out_of_range, "metadata": thaw(self.metadata),
                "covariance": thaw(self.covariance), "envelope": thaw(self.envelope),
                "laws": {n: law.to_dict() for n, law in self.fitted_laws.items()}, "command_unit": self.command_unit,
                "command_filter": None if self._command_filter is None else dict(self._command_filter)}

    def __reduce__(self) -> tuple[Any, ...]:  # pickling (Dask) rebuilds through the checks, frozen
        return _rebuild_table, (self._init_arguments(),)

    def with_values(self, values: Mapping[str, Sequence[float] | np.ndarray]) -> ParameterTable:
        """A new table with some parameter columns replaced (SI, one value per current).

        The standard errors and fitted laws of the replaced columns, the covariance (when it
        names one of them) and the fit quality are dropped: they described the fitted values.
        The operating envelope and the metadata are kept.
        """
        unknown = sorted(set(values) - set(self.values))
        if unknown:
            raise TableError(f"parameter table: {', '.join(unknown)} is not a parameter of model "
                             f"{self.model_name!r} (its parameters: {', '.join(self.values)})")
        args = self._init_arguments()
        args["values"].update({n: np.asarray(v, dtype=float) for n, v in values.items()})
        args["stderr"] = {n: v for n, v in args["stderr"].items() if n not in values}
        args["laws"] = {n: d for n, d in args["laws"].items() if n not in values}
        cov = args["covariance"]
        if cov is not None and any(_split_label(label)[0] in values for label in cov["parameters"]):
            args["covariance"] = None
        args["quality"] = {}
        return ParameterTable(**args)

    def with_metadata(self, **entries: Any) -> ParameterTable:
        """A new table whose metadata has ``entries`` added or replaced (JSON-safe values)."""
        args = self._init_arguments()
        args["metadata"].update(thaw(entries))
        return ParameterTable(**args)

    @property
    def command_filter(self) -> float | None:
        """Rate eta of the first-order command filter [1/s]; None when the command acts directly."""
        return None if self._command_filter is None else self._command_filter["eta"]

    @property
    def command_filter_stderr(self) -> float:
        """Standard error of :attr:`command_filter` [1/s] (NaN when unknown or no filter)."""
        return math.nan if self._command_filter is None else self._command_filter.get("eta_stderr", math.nan)

    def _fitted_law(self, name: str, d: Any) -> FittedLaw:
        """A stored law, checked against the tabulated values of its parameter."""
        if name not in self.values:
            raise TableError(f"parameter table: law for {name!r}, which is not a parameter of {self.model_name!r}")
        if not isinstance(d, Mapping) or not isinstance(d.get("coefficients"), Mapping):
            raise TableError(f"parameter table: the law of {name!r} must be an object with 'form' and "
                             "'coefficients' (an object)")
        try:
            form, coefs = d["form"], d["coefficients"]
            values = [coefs.get(k, coefs.get(f"{name}_{k}")) for k in _suffixes(form)]
            law = FittedLaw(name, form, [np.nan if v is None else v for v in values], self.current_range)
        except (TypeError, KeyError, AttributeError, ValueError, InputError) as exc:
            raise TableError(f"parameter table: the law of {name!r} is not readable ({exc})") from None
        expected = law(self.currents)
        if not np.allclose(expected, self.values[name], rtol=1e-9, atol=1e-12 * max(1.0, np.abs(expected).max())):
            raise TableError(f"parameter table: the values of {name!r} do not follow its stored {form} law")
        return law

    def _checked_covariance(self, covariance: Mapping[str, Any] | None) -> dict[str, Any] | None:
        """``{"parameters": [labels], "matrix": (K, K) array}``; a label is ``name`` (shared) or ``name[row]``."""
        if covariance is None:
            return None
        if not isinstance(covariance, Mapping):
            raise TableError("parameter table: covariance must be an object with 'parameters' and 'matrix'")
        labels = covariance.get("parameters") or []
        if not isinstance(labels, list | tuple) or not all(isinstance(n, str) for n in labels):
            raise TableError("parameter table: covariance 'parameters' must be a list of names")
        labels = list(labels)
        rows = covariance.get("matrix")
        rows = [] if rows is None else rows
        if isinstance(rows, np.ndarray):  # from a fit: NaN where a variance is unknown
            matrix = np.asarray(rows, dtype=float).reshape(len(rows), -1) if len(rows) else np.zeros((0, 0))
        else:  # from a file: every entry a finite number or null (no strings, booleans, 400-digit integers)
            if not isinstance(rows, list | tuple) or not all(isinstance(row, list | tuple) for row in rows):
                raise TableError("parameter table: covariance matrix is not a square array of numbers")
            what = "parameter table: covariance matrix"
            cells = [[np.nan if v is None else finite_number(v, what, TableError) for v in row] for row in rows]
            if len({len(row) for row in cells}) > 1:
                raise TableError("parameter table: covariance matrix is not a square array of numbers")
            matrix = np.asarray(cells, dtype=float).reshape(len(rows), -1) if rows else np.zeros((0, 0))
        if matrix.shape != (len(labels), len(labels)):
            raise TableError(f"parameter table: covariance is {matrix.shape[0]}x{matrix.shape[1]} "
                             f"for {len(labels)} parameters")
        for label in labels:
            name, row = _split_label(label)
            if name not in self.values or (row is not None and not 0 <= row < self.currents.size):
                raise TableError(f"parameter table: covariance label {label!r} names no parameter of this table")
        return {"parameters": labels, "matrix": matrix}

    # ---- device (delegates to mrid.device) ----------------------------------------------
    def simulate(self, time: Any, displacement: Any, current: Any, *, velocity: Any = None, coil: Any = None,
                 envelope: bool = True, **options: Any) -> np.ndarray:
        """Load [N*m or N] along a displacement history [rad or m] under a current history [A].

        See :func:`mrid.device.simulate` (options ``method``, ``out_of_range``, ``clamp``).
        For a table with an operating envelope it warns
        (:class:`~mrid.envelope.EnvelopeWarning`, one line per current setpoint) where the
        input leaves it by more than 10 %: a piecewise-constant current (at most 32
        distinct values) is checked at each distinct value with the samples held at it,
        a continuously varying one once against the envelope over the current range it
        spans.  ``envelope=False``: no check.
        """
        from .device import simulate

        return simulate(self, time, displacement, current, velocity=velocity, coil=coil, envelope=envelope,
                        **options)

    def device(self, **options: Any) -> MRDevice:
        """A stepping :class:`mrid.device.MRDevice` of this table's model (options as there)."""
        from .device import MRDevice

        return MRDevice(self, **options)

    def current_for(self, time: Any, displacement: Any, load: Any, **options: Any) -> np.ndarray:
        """Currents [A] that make the device follow ``load`` [N*m or N]; see :func:`mrid.device.current_for`."""
        from .device import current_for

        return current_for(self, time, displacement, load, **options)

    def to_iosys(self, name: str | None = None, **options: Any) -> Any:  # control.NonlinearIOSystem
        """The model as a python-control ``NonlinearIOSystem``; see :func:`mrid.device.to_iosys`."""
        from .device import to_iosys

        return to_iosys(self, name, **options)

    def sample(self, n: int, seed: int | None = None, *, max_tries: int = 100) -> list[ParameterTable]:
        """``n`` admissible tables drawn from the fit's parameter covariance (multivariate normal).

        Parameters
        ----------
        n : int
            Number of parameter sets.
        seed : int, optional
            Seed of the random generator (numpy ``default_rng``).
        max_tries : int
            Draws allowed per accepted set before giving up [1].

        Raises
        ------
        TableError
            The table has no covariance, its covariance is not symmetric positive
            semidefinite, or too few draws are admissible.
        InputError
            ``n`` is not a whole number in [0, :data:`mrid.limits.MAX_SAMPLES`], or
            ``seed`` is negative.
        """
        n = sample_count(n, "samples")
        seed = random_seed(seed, "seed")
        if self.covariance is None or not self.covariance["parameters"]:
            raise TableError("this parameter table has no covariance (it was not written by a fit)")
        labels, cov = self.covariance["parameters"], _positive_semidefinite(self.covariance["matrix"])
        mean = np.array([self.values[nm][0 if r is None else r] for nm, r in map(_split_label, labels)])
        rng = np.random.default_rng(seed)
        out: list[ParameterTable] = []
        for _ in range(max_tries * max(n, 1)):
            if len(out) == n:
                break
            draw = rng.multivariate_normal(mean, cov, method="eigh")
            values = {k: v.copy() for k, v in self.values.items()}
            for label, value in zip(labels, draw, strict=True):
                name, row = _split_label(label)
                values[name][slice(None) if row is None else row] = value
            try:
                out.append(ParameterTable(self.model_name, self.currents, values, kind=self.kind,
                                          method=self.method, out_of_range=self.out_of_range,
                                          metadata=self.metadata, command_unit=self.command_unit,
                                          command_filter=self._command_filter))
            except InputError:  # an inadmissible draw (outside bounds): rejected
                continue
        if len(out) < n:
            raise TableError(f"only {len(out)} of {n} parameter sets drawn from the covariance are admissible")
        return out

    # ---- access -------------------------------------------------------------------------
    @property
    def parameter_names(self) -> list[str]:
        """The model's parameter names, in declaration order."""
        return list(self.values)

    @property
    def shared(self) -> list[str]:
        """Parameters with one value at every current."""
        return [n for n, v in self.values.items() if np.all(v == v[0])]

    @property
    def current_range(self) -> tuple[float, float]:
        """(lowest, highest) tabulated current [A]."""
        return float(self.currents[0]), float(self.currents[-1])

    @property
    def units(self) -> dict[str, str]:
        """SI unit of every parameter for this table's kind."""
        return {p.name: concrete_unit(p.unit, self.kind) for p in self.model_class.parameters}

    def envelope_excess(self, current: float, displacement: np.ndarray, velocity: np.ndarray | None = None,
                        frequency: float | None = None) -> list[str]:
        """What an input at ``current`` [A] does outside the fitted operating envelope (empty: inside).

        ``displacement`` [rad or m], ``velocity`` [rad/s or m/s], ``frequency`` [Hz];
        see :func:`mrid.envelope.envelope_excess`.  Always empty for a table without
        an envelope.
        """
        if self.envelope is None:
            return []
        limits = envelope_at(self.envelope, self.currents, float(current))
        return envelope_excess(limits, displacement, velocity, frequency, kind=self.kind)

    def law(self, name: str, method: str | None = None) -> CurrentLaw:
        """The current law of parameter ``name`` (``method`` defaults to the table's)."""
        method = method or self.method
        key = (name, method)
        if key not in self._laws:
            if name not in self.values:
                raise InputError(f"{name!r} is not a parameter of this {self.model_name} table")
            self._laws[key] = CurrentLaw(name, self.currents, self.values[name], method)
        return self._laws[key]

    def parameters_at(self, currents: float | Sequence[float] | np.ndarray, *, method: str | None = None,
                      out_of_range: str | None = None, clamp: bool = False) -> dict[str, np.ndarray]:
        """Every parameter at the given current(s) [A], in SI.

        Parameters
        ----------
        currents : float or array_like
            Coil current(s) [A].
        method : str, optional
            Current law; the table's default when omitted.
        out_of_range : {"refuse", "clamp", "extrapolate"}, optional
            Policy outside the tabulated range; the table's default when omitted.
        clamp : bool
            Shorthand for ``out_of_range="clamp"``.

        Returns
        -------
        dict of str to ndarray
            One array per parameter, one value per requested current, in SI (the
            parameter's unit in :attr:`units`).

        Raises
        ------
        ExtrapolationError
            A current outside the range when the policy is ``"refuse"``.
        """
        policy = "clamp" if clamp else (out_of_range or self.out_of_range)
        i = np.atleast_1d(np.asarray(currents, dtype=float))
        if not np.all(np.isfinite(i)):
            bad = float(i[~np.isfinite(i)][0])
            raise InputError(f"current must be finite, got {bad} A")
        if self.currents.size == 1:
            if policy == "refuse" and not np.allclose(i, self.currents[0], rtol=0, atol=1e-12):
                raise InputError(f"a one-current table ({self.currents[0]:g} A) has no current law; "
                                 "fit at least two currents")
            return {n: np.full(i.shape, v[0]) for n, v in self.values.items()}
        out = {n: self.fitted_laws[n](i, policy) if n in self.fitted_laws else self.law(n, method)(i, policy)
               for n in self.values}
        self._check_values(i, out)
        return out

    def outside(self, currents: float | Sequence[float] | np.ndarray) -> np.ndarray:
        """True for each current [A] outside the tabulated range (clamped or extrapolated there)."""
        i = np.atleast_1d(np.asarray(currents, dtype=float))
        lo, hi = self.current_range
        return (i < lo - 1e-12) | (i > hi + 1e-12)

    def _check_values(self, currents: np.ndarray, values: Mapping[str, np.ndarray]) -> None:
        """A current law giving a non-finite value, or one outside the parameter's bounds, failed."""
        for spec in self.model_class.parameters:
            v = values[spec.name]
            bad = ~np.isfinite(v) | (v < spec.lower) | (v > spec.upper)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                where = "extrapolated to" if self.outside(currents[k])[0] else "at"
                raise ComputationError(
                    f"parameter {spec.name} {where} {currents[k]:.10g} A is {float(v[k]):.6g}, outside its "
                    f"bounds [{spec.lower:g}, {spec.upper:g}] [{concrete_unit(spec.unit, self.kind)}]: "
                    "the current law does not hold there")
        for k in range(currents.size):  # e.g. Bouc-Wen's beta + gamma >= 0
            try:
                self.model_class(**{n: float(v[k]) for n, v in values.items()})
            except InputError as exc:
                raise ComputationError(f"parameters at {currents[k]:.10g} A: {exc}") from None

    def at(self, current: float, **kwargs: Any) -> dict[str, float]:
        """Parameters at one current [A], as floats (keyword arguments as :meth:`parameters_at`)."""
        return {n: float(v[0]) for n, v in self.parameters_at(current, **kwargs).items()}

    def model(self, current: float, *, envelope: bool = True, **kwargs: Any) -> HysteresisModel:
        """A ready model instance at ``current`` [A] (other keyword arguments as :meth:`parameters_at`).

        For a table with an operating envelope the model carries the envelope at
        ``current`` (:class:`mrid.envelope.ModelEnvelope`, between tabulated currents the
        union of the neighbouring rows): its ``torque``/``force`` warns
        (:class:`~mrid.envelope.EnvelopeWarning`, one line) for an input whose
        displacement range or peak |velocity| leaves it by more than 10 %.
        ``envelope=False`` gives a model without the check (for a caller that checks
        itself, as :func:`mrid.fitting.predict` does with the record's frequency).
        """
        model = self.model_class(**self.at(current, **kwargs))
        if envelope and self.envelope is not None:
            limits = envelope_at(self.envelope, self.currents, float(current))
            model = model.with_envelope(ModelEnvelope(float(current), self.kind, limits, self.model_name))
        return model

    def with_options(self, *, method: str | None = None, out_of_range: str | None = None) -> ParameterTable:
        """A copy with another default current law and/or out-of-range policy."""
        d = self.to_dict()
        if method is not None:
            d["interpolation"] = method
        if out_of_range is not None:
            d["out_of_range"] = out_of_range
        return ParameterTable.from_dict(d)

    def to_gauge(self, A: float = 1.0) -> ParameterTable:
        """The same device in another Bouc-Wen gauge (torque unchanged; Ma et al. 2004).

        The gauge map multiplies each parameter by a factor fixed by the old and new A
        (``alpha/s``, ``beta*s**(1-n)``, ...), so the standard errors are scaled by the
        same factors; fit quality and metadata are kept.
        """
        if "A" not in self.values:
            raise InputError(f"model {self.model_name!r} has no Bouc-Wen gauge parameter A")
        gauged: Any = self.model_class  # a Bouc-Wen-type class: it has A and to_gauge
        values = {n: np.empty_like(v) for n, v in self.values.items()}
        stderr = {n: np.array(v, dtype=float) for n, v in self.stderr.items()}
        for k in range(self.currents.size):
            row = {n: float(v[k]) for n, v in self.values.items()}
            new = gauged(**row).to_gauge(A).params
            for n in values:
                values[n][k] = new[n]
                stderr[n][k] *= abs(self._gauge_factor(row, new, n, A))
        meta = dict(self.metadata, gauge=f"A = {A:g}")
        laws = {}
        for n, law in self.fitted_laws.items():  # the gauge factor is the same at every current (A shared)
            row = {m: float(v[0]) for m, v in self.values.items()}
            factor = self._gauge_factor(row, gauged(**row).to_gauge(A).params, n, A)
            scaled = {k: v * factor if law.form.linear[i] else v
                      for i, (k, v) in enumerate(law.to_dict()["coefficients"].items())}
            laws[n] = {"form": law.form.form, "coefficients": scaled}
        return ParameterTable(self.model_name, self.currents, values, stderr=stderr, quality=self.quality,
                              kind=self.kind, method=self.method, out_of_range=self.out_of_range, metadata=meta,
                              envelope=self.envelope, laws=laws, command_unit=self.command_unit,
                              command_filter=self._command_filter)

    def _gauge_factor(self, row: dict[str, float], new: dict[str, float], name: str, A: float) -> float:
        """d(new value)/d(old value) of one parameter under the gauge map (it is linear in each)."""
        if row[name] != 0.0:
            return new[name] / row[name]
        gauged: Any = self.model_class  # a Bouc-Wen-type class: it has A and to_gauge
        probe = gauged(**{**row, name: 1.0}) if name != "A" else None
        return probe.to_gauge(A).params[name] if probe is not None else A / row["A"]

    # ---- serialisation ------------------------------------------------------------------
    def _header(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "mrid_version": __version__,
            "model": self.model_name,
            "model_equations": self.model_class.equations,
            "kind": self.kind,
            "command_unit": self.command_unit,
            "units": self._column_units(),
            "shared": self.shared,
            "interpolation": self.method,
            "out_of_range": self.out_of_range,
            "metadata": thaw(self.metadata),
            **({"covariance": {"parameters": list(self.covariance["parameters"]),
                               "matrix": [[float(v) if math.isfinite(v) else None for v in row]
                                          for row in self.covariance["matrix"]]}}
               if self.covariance is not None else {}),
            "laws": {n: law.to_dict() for n, law in self.fitted_laws.items()},
            **({"command_filter": {k: (v if math.isfinite(v) else None) for k, v in self._command_filter.items()}}
               if self._command_filter is not None else {}),
        }

    def _column_units(self) -> dict[str, str]:
        """SI unit of every column: current, the parameters (their ``_stderr`` alike), fit quality."""
        load = KIND_UNITS[self.kind]["load"]
        envelope = {n: u[self.kind] for n, u in ENVELOPE_COLUMNS.items()}
        return {"current": self.command_unit, **self.units, "nrmse": "1", "r2": "1", "rmse": load,
                "n_records": "1", **envelope}

    def _column_name(self, name: str) -> str:
        """A column as files and reports name it: ``current``, or ``command`` for voltages [V]."""
        return command_name(self.command_unit) if name == "current" else name

    def _columns(self) -> list[tuple[str, np.ndarray]]:
        cols = [("current", self.currents)]
        cols += list(self.values.items())
        cols += [(f"{n}_stderr", v) for n, v in self.stderr.items() if np.any(np.isfinite(v))]
        cols += [(n, v) for n, v in self.quality.items()]
        cols += list((self.envelope or {}).items())
        return cols

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (NaN written as null); rows under ``"rows"``."""
        d = self._header()
        cols = self._columns()
        d["rows"] = [{n: (float(v[k]) if math.isfinite(v[k]) else None) for n, v in cols}
                     for k in range(self.currents.size)]
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "parameter table") -> ParameterTable:
        """Inverse of :meth:`to_dict`; checks format, version and model."""
        if not isinstance(d, Mapping):
            raise TableError(f"{source}: not an mrid parameter table (a JSON {type(d).__name__}, not an object)")
        if d.get("format") != FORMAT:
            raise TableError(f"{source}: not an mrid parameter table (format {d.get('format')!r})")
        version = d.get("format_version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise TableError(f"{source}: table format version {version!r} is not a positive integer")
        if version > FORMAT_VERSION:
            raise TableError(f"{source}: table format version {version!r} is newer than this mrid "
                             f"({__version__}) reads (up to {FORMAT_VERSION})")
        rows: Any = d.get("rows")  # what the file holds, checked here
        if not isinstance(rows, list) or not rows:
            raise TableError(f"{source}: no rows")
        _check_header_types(d, source)
        bad = next((k for k, row in enumerate(rows) if not isinstance(row, Mapping)), None)
        if bad is not None:
            raise TableError(f"{source}: row {bad} is a JSON {type(rows[bad]).__name__}, not an object")
        model: Any = d.get("model")  # a name, or whatever the file holds: get_model refuses the rest
        try:
            mcls = _model_class(model)
        except InputError as exc:
            raise TableError(f"{source}: {exc}") from None
        names = [p.name for p in mcls.parameters]

        def column(name: str) -> np.ndarray:
            out = []
            for k, row in enumerate(rows):
                if name not in row:
                    raise TableError(f"{source}: row {k} has no {name!r}")
                v = row[name]
                out.append(np.nan if v is None else finite_number(v, f"{source}: row {k}, column {name!r}",
                                                                  TableError))
            return np.asarray(out, dtype=float)

        # tables of release 1 have no load-offset column: their Eq. 2 had none (f0 = 0)
        offset = mcls.load_offset
        if offset in names and offset not in rows[0] and mcls.spec(offset).default == 0.0:
            rows = [{**row, offset: 0.0} for row in rows]
        missing = [n for n in ("current", *names) if n not in rows[0]]
        if missing:
            raise TableError(f"{source}: column(s) {', '.join(missing)} of model {model!r} are missing "
                             f"(the file has {', '.join(map(str, rows[0]))})")
        for k, row in enumerate(rows):
            for n in ("current", *names):
                if n in row and row[n] is None:
                    raise TableError(f"{source}: {n} is NaN or missing in row {k}")
        values = {n: column(n) for n in names}
        stderr = {n: column(f"{n}_stderr") for n in names if f"{n}_stderr" in rows[0]}
        quality = {n: column(n) for n in QUALITY_COLUMNS if n in rows[0]}
        envelope = {n: column(n) for n in ENVELOPE_COLUMNS if n in rows[0]} or None  # older files have none
        try:
            return cls(model, column("current"), values, stderr=stderr, quality=quality,
                       kind=d.get("kind", "rotary"), method=d.get("interpolation", "pchip"),
                       out_of_range=d.get("out_of_range", "refuse"), metadata=d.get("metadata") or {},
                       covariance=d.get("covariance"), envelope=envelope, laws=d.get("laws") or {},
                       command_unit=d.get("command_unit", "A"),  # files before the command unit: currents
                       command_filter=d.get("command_filter"))
        except InputError as exc:  # TableError, or ModelError for an inadmissible row
            raise TableError(f"{source}: {exc}") from None

    def to_pandas(self) -> pd.DataFrame:
        """The rows as a pandas DataFrame (columns: current and parameters, SI)."""
        import pandas as pd

        return pd.DataFrame({n: v for n, v in self._columns()})

    def write(self, path: str | Path) -> Path:
        """Write atomically as JSON, CSV or HDF5, chosen by the suffix."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            write_text_atomic(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        elif suffix == ".csv":  # a plain table and its header beside it, both or neither replaced
            with atomic_path(sidecar_path(path)) as side, atomic_path(path) as tmp:
                Path(side).write_text(json.dumps(self._header(), indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
                Path(tmp).write_text(self._to_csv(), encoding="utf-8")
        elif suffix in (".h5", ".hdf5"):
            self._to_hdf5(path)
        else:
            raise InputError(f"{path}: unknown table format {suffix!r} (use .json, .csv or .h5)")
        return path

    def _to_csv(self) -> str:
        """The rows as a plain CSV (``pandas.read_csv`` reads it): units in the header, no preamble."""
        buf = io.StringIO()
        units = self._column_units()
        cols = self._columns()
        head = []
        for n, _ in cols:
            head.append(f"{self._column_name(n)}[{units.get(n.removesuffix('_stderr'), '1')}]")
        buf.write(",".join(head) + "\n")
        for k in range(self.currents.size):
            buf.write(",".join(repr(float(v[k])) if math.isfinite(v[k]) else "nan" for _, v in cols) + "\n")
        return buf.getvalue()

    def _to_hdf5(self, path: Path) -> None:
        import h5py

        with atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["header"] = json.dumps(self._header())
                units = self._column_units()
                for n, v in self._columns():
                    ds = f.create_dataset(n, data=v)
                    ds.attrs["units"] = units.get(n.removesuffix("_stderr"), "1")

    # ---- reporting ------------------------------------------------------------------------
    def report(self) -> str:
        """Aligned text: one row per current, units in the header."""
        units = self._column_units()
        cols = [(n, v) for n, v in self._columns()
                if not n.endswith("_stderr") and not n.startswith("envelope_")]
        head = [f"{self._column_name(n)}[{units.get(n, '1')}]" for n, _ in cols]
        cells = [[f"{v[k]:.6g}" for _, v in cols] for k in range(self.currents.size)]
        widths = [max(len(h), *(len(r[j]) for r in cells)) for j, h in enumerate(head)]
        lines = [f"model: {self.model_name} ({self.kind}); interpolation: {self.method}; "
                 f"outside [{self.current_range[0]:g}, {self.current_range[1]:g}] {self.command_unit}: "
                 f"{self.out_of_range}" + ("; commands are voltages [V]" if self.command_unit == "V" else "")]
        for n, law in self.fitted_laws.items():
            coefs = ", ".join(f"{k} = {v:.6g}" for k, v in law.to_dict()["coefficients"].items())
            lines.append(f"law of {n} (evaluated exactly): {law.form.form}; {coefs}")
        if self.command_filter is not None:
            lines.append(f"command filter (a state of the device): eta = {self.command_filter:.6g} 1/s "
                         f"(+/- {self.command_filter_stderr:.3g})")
        lines.append("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
        lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"ParameterTable(model={self.model_name!r}, kind={self.kind!r}, "
                f"currents={self.currents.tolist()} {self.command_unit}, method={self.method!r})")


_HEADER_TYPES = {"model": str, "kind": str, "interpolation": str, "out_of_range": str, "metadata": Mapping,
                 "command_unit": str}


def _checked_filter(command_filter: Mapping[str, Any] | None) -> dict[str, float] | None:
    """``{"eta": rate > 0 [1/s], "eta_stderr": [1/s]}`` or None."""
    if command_filter is None:
        return None
    if not isinstance(command_filter, Mapping) or "eta" not in command_filter:
        raise TableError("parameter table: command_filter must be an object with 'eta' [1/s]")
    eta = finite_number(command_filter["eta"], "parameter table: command_filter eta", TableError)
    if not eta > 0.0:
        raise TableError(f"parameter table: command_filter eta must be > 0 [1/s], got {eta!r}")
    err = command_filter.get("eta_stderr")
    err = math.nan if err is None else finite_number(err, "parameter table: command_filter eta_stderr", TableError)
    return {"eta": eta, "eta_stderr": err}


def _check_header_types(d: Mapping[str, Any], source: str) -> None:
    """Every header field a table reader uses has the JSON type it must have."""
    for key, kind in _HEADER_TYPES.items():
        value = d.get(key)
        if value is not None and not isinstance(value, kind):
            want = "an object" if kind is Mapping else "a string"
            raise TableError(f"{source}: field {key!r} must be {want}, got a JSON {type(value).__name__}")


def _rebuild_table(arguments: dict[str, Any]) -> ParameterTable:
    return ParameterTable(**arguments)


def _positive_semidefinite(matrix: Any) -> np.ndarray:
    """A covariance (``null`` entries as 0) checked symmetric positive semidefinite.

    numpy's sampler only warns on such a matrix and then draws from a different one;
    a fit's covariance is semidefinite up to rounding (relative 1e-8 of its largest
    eigenvalue is allowed).
    """
    cov = np.nan_to_num(np.asarray(matrix, dtype=float))
    scale = float(np.max(np.abs(cov), initial=0.0))
    if not np.allclose(cov, cov.T, rtol=1e-8, atol=1e-12 * scale):
        raise TableError("covariance: the matrix is not symmetric")
    eig = np.linalg.eigvalsh(cov) if cov.size else np.zeros(0)
    if eig.size and eig[0] < -1e-8 * max(float(eig[-1]), 0.0):
        raise TableError(f"covariance: the matrix is not positive semidefinite (eigenvalue {eig[0]:.3g}); "
                         "it was not written by a fit")
    return cov


def _split_label(label: str) -> tuple[str, int | None]:
    """``"alpha[2]"`` -> ("alpha", 2); ``"beta"`` -> ("beta", None)."""
    name, _, rest = label.partition("[")
    if not rest:
        return name, None
    try:
        return name, int(rest.rstrip("]"))
    except ValueError:
        raise TableError(f"parameter table: covariance label {label!r} is not 'name' or 'name[row]'") from None


def _check_envelope(envelope: Mapping[str, Any] | None, currents: np.ndarray) -> dict[str, np.ndarray] | None:
    """The envelope columns as float arrays, one value per current; None when absent."""
    if not envelope:
        return None
    missing = [n for n in ENVELOPE_COLUMNS if n not in envelope]
    unknown = sorted(set(envelope) - set(ENVELOPE_COLUMNS))
    if missing or unknown:
        raise TableError(f"parameter table: envelope needs {', '.join(ENVELOPE_COLUMNS)}"
                         + (f" (missing {', '.join(missing)})" if missing else "")
                         + (f" (unknown {', '.join(unknown)})" if unknown else ""))
    out = {}
    for n in ENVELOPE_COLUMNS:
        v = np.asarray(envelope[n], dtype=float).ravel()
        if v.shape != currents.shape:
            raise TableError(f"parameter table: column {n!r} has {v.size} values for {currents.size} currents")
        out[n] = v
    return out


def _suffixes(form: str) -> tuple[str, ...]:
    from .current_laws import LawForm

    return LawForm(form).suffixes


def read_table(path: str | Path) -> ParameterTable:
    """Read a parameter table written by :meth:`ParameterTable.write` (JSON, CSV or HDF5)."""
    path = Path(regular_file(path, TableError, MAX_TABLE_BYTES))  # before opening: a FIFO never blocks
    suffix = path.suffix.lower()
    if suffix not in (".json", ".csv", ".h5", ".hdf5"):
        raise TableError(f"{path}: unknown table format {suffix!r} (use .json, .csv or .h5)")
    try:
        if suffix == ".json":
            d = json_loads(path.read_text(encoding="utf-8"), str(path), TableError)
            return ParameterTable.from_dict(d, source=str(path))
        if suffix == ".csv":
            return _read_csv(path)
        if suffix in (".h5", ".hdf5"):
            return _read_hdf5(path)
    except UnicodeDecodeError:
        raise TableError(f"{path}: not a text file") from None
    raise TableError(f"{path}: unknown table format {suffix!r} (use .json, .csv or .h5)")


def sidecar_path(path: str | Path) -> Path:
    """The header file beside a parameter-table CSV: ``p.csv`` -> ``p.csv.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _csv_header(path: Path, lines: list[str]) -> tuple[dict[str, Any], list[str]]:
    """The table's header and its CSV lines: from the sidecar ``<name>.csv.json`` (mrid 0.x
    writes it), or from ``# key: value`` lines above the header (files of earlier releases)."""
    header: dict[str, Any] = {}
    body = []
    for line in lines:
        if line.startswith("# "):
            key, _, value = line[2:].partition(": ")
            header[key] = json_loads(value, f"{path}: metadata line {key!r}", TableError)
        elif line.strip():
            body.append(line)
    side = sidecar_path(path)
    if not header and side.exists():
        regular_file(side, TableError, MAX_TABLE_BYTES)
        header = json_loads(side.read_text(encoding="utf-8"), str(side), TableError)
        if not isinstance(header, dict):
            raise TableError(f"{side}: not an mrid parameter-table header (a JSON {type(header).__name__})")
    if header.get("format") != FORMAT:  # before reading rows: a loop CSV fails here, not on a cell
        raise TableError(f"{path}: not an mrid parameter table (no header {side.name} beside it, "
                         f"and no '# format: \"{FORMAT}\"' line)")
    return header, body


def _read_csv(path: Path) -> ParameterTable:
    header, body = _csv_header(path, path.read_text(encoding="utf-8").splitlines())
    if not body:
        raise TableError(f"{path}: no column header")
    names = [h.split("[", 1)[0].strip() for h in body[0].split(",")]  # names are case-sensitive
    if header.get("command_unit") == "V":
        names = ["current" if n == "command" else n for n in names]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise TableError(f"{path}: column(s) {', '.join(map(repr, twice))} appear more than once in the header")
    rows = []
    for k, line in enumerate(body[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(names):
            raise TableError(f"{path}: data row {k - 1} has {len(cells)} cells, the header {len(names)}")
        row = {}
        for n, c in zip(names, cells, strict=True):
            try:
                v = float(c)
            except ValueError:
                raise TableError(f"{path}: column {n!r}, data row {k - 1}: {c!r} is not a number") from None
            row[n] = None if math.isnan(v) else v
        rows.append(row)
    header["rows"] = rows
    return ParameterTable.from_dict(header, source=str(path))


def _read_hdf5(path: Path) -> ParameterTable:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            hdf5_declared_within(f, str(path), TableError, max_bytes=MAX_TABLE_BYTES)
            if "header" not in f.attrs:
                raise TableError(f"{path}: not an mrid parameter table (no header attribute)")
            text = f.attrs["header"]
            if not isinstance(text, str):
                raise TableError(f"{path}: not an mrid parameter table (the header attribute is not text)")
            text = attr_text(text, f"{path}: header", TableError)
            header = json_loads(text, f"{path}: not an mrid parameter table: header attribute", TableError)
            if not isinstance(header, dict):
                raise TableError(f"{path}: not an mrid parameter table (the header is not a JSON object)")
            cols = {n: hdf5_array(d, f"{path}:/{n}", TableError, max_bytes=MAX_TABLE_BYTES)
                    for n, d in hdf5_members(f, str(path), TableError) if isinstance(d, h5py.Dataset)}
    except OSError as exc:
        raise TableError(f"{path}: unreadable HDF5 file ({exc})") from None
    except UnicodeDecodeError:
        raise TableError(f"{path}: a name or the header attribute is not UTF-8 text") from None
    n_rows = len(cols.get("current", []))
    short = sorted(n for n, v in cols.items() if v.size != n_rows)
    if short:
        raise TableError(f"{path}: column(s) {', '.join(short)} do not have one value per current "
                         f"({n_rows} currents)")
    header["rows"] = [{n: (None if math.isnan(v[k]) else float(v[k])) for n, v in cols.items()}
                      for k in range(n_rows)]
    return ParameterTable.from_dict(header, source=str(path))


def seed_table(reading: str = "text-order", gauge_A: float | None = None) -> ParameterTable:
    """The seed's Table 1 as a Bouc-Wen parameter table (rotary, rad, N*m).

    Parameters
    ----------
    reading : {"text-order", "swapped"}
        Which number of Table 1's unlabelled row is A, beta, gamma (see :mod:`mrid.seed`).
    gauge_A : float, optional
        Re-express in the gauge with this A (torque unchanged); as printed when omitted [1].
    """
    from . import seed

    A, beta, gamma = seed.table1_constants(reading)
    n = seed.TABLE1_CURRENT.size
    values = {"alpha": seed.TABLE1_ALPHA, "c": seed.TABLE1_C, "A": np.full(n, A),
              "beta": np.full(n, beta), "gamma": np.full(n, gamma)}
    names = [p.name for p in _model_class("bouc-wen").parameters]
    if "n" in names:
        values["n"] = np.full(n, 2.0)
    if "f0" in names:
        values["f0"] = np.zeros(n)  # the seed's Eq. 2 has no offset
    table = ParameterTable("bouc-wen", seed.TABLE1_CURRENT, values, kind="rotary", method="pchip",
                           metadata={"source": "seed paper, Table 1", "reading": reading,
                                     "gauge": f"A = {A:g} (as printed)",
                                     "displacement_unit_assumed": "rad"})
    return table if gauge_A is None else table.to_gauge(gauge_A)
