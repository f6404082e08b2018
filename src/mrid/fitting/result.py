"""Fit results: parameters with standard errors and correlations, per-record quality, reports."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import FitError, ModelError, TableError
from ..frozen import FrozenData
from ..jsonsafe import json_safe
from .diagnostics import data_scales, residual_warnings, value_warnings
from .jacobian import design_derivatives
from .problem import Layout, PreparedRecord, VarProProblem
from .statistics import FitStatistics

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

    from ..models.base import HysteresisModel
    from ..tables import ParameterTable

Slot = tuple[str, int | None]
#: a correlation above this warns when one of the pair is also poorly fixed ...
CORRELATION_WARNING = 0.99
#: ... i.e. has a relative standard error above this (a strong correlation between two
#: well-fixed values, such as the seed's beta and gamma at 0.2 % and 0.8 %, is no fault)
CORRELATED_RELATIVE_ERROR = 0.1


@dataclass(frozen=True)
class RecordFit(FrozenData):
    """Measured and modelled load of one record, and the quality of the match (immutable:
    read-only arrays).

    ``rmse`` [N*m or N], ``nrmse`` = RMSE / peak-to-peak of the measured load [-],
    ``r2`` [-] and ``rmse_over_max`` = RMSE / max|measured| [-], all over the samples
    after the burn-in (``mask``).
    """

    test: str
    current: float
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    mask: np.ndarray
    rmse: float
    nrmse: float
    r2: float
    rmse_over_max: float

    @classmethod
    def from_arrays(cls, r: PreparedRecord, predicted: np.ndarray) -> RecordFit:
        """Quality figures of ``predicted`` [N*m or N] against the record's load, past its burn-in."""
        m, p = r.load[r.used], predicted[r.used]
        err = m - p
        rmse = float(np.sqrt(np.mean(err * err)))
        ss_tot = float(np.sum((m - m.mean()) ** 2)) or 1.0
        return cls(r.test, r.current, r.time, r.displacement, r.velocity, r.load, predicted, r.mask,
                   rmse, rmse / (float(np.ptp(m)) or 1.0), 1.0 - float(err @ err) / ss_tot,
                   rmse / (float(np.max(np.abs(m))) or 1.0))

    def summary(self) -> dict[str, Any]:
        """Deprecated alias of :meth:`to_dict`."""
        return self.to_dict()

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe quality figures."""
        return {"test": self.test, "current": self.current, "n_samples": int(self.mask.sum()),
                "rmse": self.rmse, "nrmse": self.nrmse, "r2": self.r2, "rmse_over_max": self.rmse_over_max}


def _fmt(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else "nan"


def _slot_label(slot: Slot, currents: np.ndarray, command_unit: str = "A") -> str:
    name, g = slot
    return name if g is None else f"{name}@{currents[g]:g}{command_unit}"


@dataclass(frozen=True, kw_only=True)
class FitResult(FrozenData):
    """The outcome of :func:`mrid.fitting.fit_global` (immutable all the way down; built by keyword).

    Containers are read-only: mappings are :class:`types.MappingProxyType`, sequences
    tuples, arrays read-only (:func:`mrid.frozen.freeze`); a changed result is a new one.
    The fit statistics (:attr:`ndata`, :attr:`nvarys`, :attr:`nfree`, :attr:`chisqr`,
    :attr:`redchi`, :attr:`aic`, :attr:`bic`) follow lmfit's definitions
    (:class:`mrid.fitting.statistics.FitStatistics`).

    Attributes
    ----------
    model : str
        Model name (:func:`mrid.models.get_model`).
    kind : str
        ``"rotary"`` (N*m, rad) or ``"linear"`` (N, m).
    currents : ndarray
        Fitted currents, sorted [A].
    values : mapping of str to ndarray
        Every model parameter at every current [SI]; shared and fixed ones repeat.
    stderr : mapping of str to ndarray
        Standard errors (NaN for fixed parameters) [SI].
    slots : tuple of (str, int or None)
        The free values in covariance order: (parameter, current index), None when
        the parameter is shared across currents.
    labels : tuple of str
        ``slots`` as text: ``name`` (shared) or ``name@<current>A``.
    covariance : ndarray
        Covariance of the free values, in ``slots`` order [SI products].
    correlation : ndarray
        Correlation matrix of the free values, in ``slots`` order [1].
    records : tuple of RecordFit
        Per-record match.
    fixed : mapping of str to float
        Parameters held fixed (the model's gauge unless freed, and ``fixed=``) [SI].
    shared : tuple of str
        Parameters with one value for all currents.
    n_evaluations : int
        Residual evaluations, all starts included.
    elapsed : float
        Wall time of the fit [s].
    success : bool
        Whether the final local search converged.
    message : str
        The solver's final message.
    solver : mapping
        The solver options used.
    options : mapping
        The fit's options (velocity, burn-in, smoothing, starts, sharing, fixed).
    checksum : str
        SHA-256 of the input records' currents and arrays.
    attempts : tuple of mapping
        Every local search: start, cost, samples, success, message.
    at_bounds : tuple of str
        Search coordinates that ended at a bound, named in the user's parameters
        (e.g. ``"beta + gamma"``, ``"f_c@1A"``).
    units : mapping of str to str
        SI unit of every parameter for this ``kind``.
    invariant_values : mapping or None
        The model's gauge invariants per current, ``name -> {"value", "stderr"}``
        (delta method with the full covariance); None for a model without any.
    source : str or None
        Where the records came from.
    laws : mapping or None
        Laws in current fitted inside the fit: parameter -> ``{"form", "coefficients",
        "stderr"}`` (coefficients named ``<parameter>_<suffix>``, units in
        ``coefficient_units``; their correlations are in ``correlation``).
    constraints : mapping or None
        Tied parameters: name -> expression (lmfit's ``expr`` language).
    coefficient_units : mapping or None
        SI unit of every law coefficient (rotary spelling).
    warnings : tuple of str
        Diagnostics (correlations, bounds, poorly identified parameters, solver).
    command_unit : {"A", "V"}
        What ``currents`` hold: coil currents [A] or command voltages [V].
    zeros : dict of str to float
        The records' load zeros when fitted per record (``per_record="f0"``): test ->
        zero [N*m or N]; empty otherwise.
    """

    model: str
    kind: str
    currents: np.ndarray
    values: Mapping[str, np.ndarray]
    stderr: Mapping[str, np.ndarray]
    slots: Sequence[Slot]
    labels: Sequence[str]
    covariance: np.ndarray
    correlation: np.ndarray
    records: Sequence[RecordFit]
    fixed: Mapping[str, float]
    shared: Sequence[str]
    n_evaluations: int
    elapsed: float
    success: bool
    message: str
    solver: Mapping[str, Any]
    options: Mapping[str, Any]
    checksum: str
    attempts: Sequence[Mapping[str, Any]]
    at_bounds: Sequence[str]
    units: Mapping[str, str]
    invariant_values: Mapping[str, Mapping[str, np.ndarray]] | None = None
    source: str | None = None
    laws: Mapping[str, Mapping[str, Any]] | None = None
    constraints: Mapping[str, str] | None = None
    coefficient_units: Mapping[str, str] | None = None
    warnings: Sequence[str] = ()
    command_unit: str = "A"
    zeros: Mapping[str, float] = field(default_factory=dict)

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def build(cls, *, model: str, layout: Layout, problem: VarProProblem, currents: np.ndarray,
              theta: Mapping[Slot, float], lam: np.ndarray, records: list[RecordFit], kind: str,
              lmfit_result: Any, attempts: list[dict[str, Any]], elapsed: float,
              solver: dict[str, Any], options: dict[str, Any], checksum: str, coords: Any,
              source: str | None, command_unit: str = "A",
              notes: tuple[str, ...] | list[str] = ()) -> FitResult:
        """Assemble the result of :func:`mrid.fitting.fit_global` (values, covariance, warnings)."""
        from ..tables import concrete_unit

        slots = list(problem.theta_slots) + list(problem.lambda_slots)
        cov = _covariance(problem, coords, theta, lam)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None)) if cov.size else np.zeros(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sd, sd) if cov.size else cov
        values = layout.values_per_group(theta, lam)
        sd_slot = dict(zip(slots, sd, strict=True))
        values_at = _values_at(layout, problem, theta, lam)
        derived = _delta_method(values_at, slots, cov, lambda v: {n: v[n] for n in (*layout.ties, *layout.laws)})
        stderr = {n: np.full(currents.size, np.nan) if n in layout.fixed else derived[n]["stderr"]
                  if n in derived else
                  np.array([sd_slot[(n, None) if n in layout.shared else (n, g)] for g in range(currents.size)])
                  for n in values}
        slot_sd = dict(zip(slots, sd, strict=True))
        free_values = {**theta, **dict(zip(problem.lambda_slots, map(float, lam), strict=True))}
        laws = {n: {"form": layout.laws[n].form,
                    "coefficients": {c: float(free_values[(c, None)]) for c in layout.law_coefficients[n]},
                    "stderr": {c: float(slot_sd[(c, None)]) for c in layout.law_coefficients[n]}}
                for n in layout.laws}
        success = bool(lmfit_result.success) if lmfit_result is not None else True
        slot_values = np.array([theta[s] for s in problem.theta_slots] + [float(v) for v in lam])
        fields: dict[str, Any] = dict(
            model=model, kind=kind, currents=currents, values=values, stderr=stderr, slots=slots,
            labels=[_slot_label(s, currents, command_unit) for s in slots], covariance=cov, correlation=corr,
            records=records, fixed=dict(layout.fixed), shared=sorted(layout.shared),
            n_evaluations=problem.n_evaluations, elapsed=elapsed, success=success,
            message=str(lmfit_result.message) if lmfit_result is not None else "linear least squares",
            solver=solver, options=options, checksum=checksum, attempts=attempts,
            at_bounds=_at_bounds(coords, lmfit_result),
            units={p.name: concrete_unit(p.unit, kind) for p in layout.model_class.parameters},
            invariant_values=_invariants(layout.model_class, values_at, slots, cov, kind), source=source,
            laws=laws, constraints={n: t.expr for n, t in layout.ties.items()},
            coefficient_units={c: layout.specs[c].unit for cs in layout.law_coefficients.values() for c in cs})
        with np.errstate(over="ignore"):  # a value at 0 with a finite error: an infinite relative error
            relative = np.abs(sd) / np.maximum(np.abs(slot_values), 1e-300)
        warnings = _diagnose(**fields, relative_error=relative)
        warnings += value_warnings(values, stderr, layout.fixed, _linear_at_bounds(problem, lam, currents),
                                   layout.model_class.load_offset)
        warnings += layout.model_class.fit_diagnostics(values, currents, data_scales(records, currents))
        load_unit = concrete_unit("N*m", kind)
        warnings += residual_warnings(records, layout.model_class, layout.fixed, sorted(layout.shared), load_unit)
        zeros = {r.test: free_values[(n, None)] for r, n in zip(records, layout.record_zeros, strict=False)}
        return cls(**fields, warnings=(*notes, *warnings), command_unit=command_unit, zeros=zeros)

    # ---- derived quantities ----------------------------------------------------------------
    def covariance_table(self) -> dict[str, Any] | None:
        """The covariance as a table stores it: labels ``name`` (shared) or ``name[row]`` and the matrix [SI].

        None for a fit with ties or laws in current: its free values are law coefficients,
        not table entries, and drawing tables from them is not supported yet.
        """
        if self.laws or self.constraints:
            return None
        # the records' load zeros are not table entries: the marginal covariance of the rest
        keep = [k for k, (n, _) in enumerate(self.slots) if n in self.values]
        return {"parameters": [n if g is None else f"{n}[{g}]" for n, g in (self.slots[k] for k in keep)],
                "matrix": np.asarray(self.covariance, dtype=float)[np.ix_(keep, keep)]}

    def invariants(self) -> Mapping[str, Mapping[str, np.ndarray]] | None:
        """The model's gauge-invariant quantities per current, with standard errors.

        For Bouc-Wen-type models (:func:`mrid.models.bouc_wen.bouc_wen_invariants`):
        ``yield_torque`` (``yield_force`` for a linear device) = alpha*(A/(beta+gamma))**(1/n) [N*m or N],
        ``pre_yield_stiffness`` = alpha*A [N*m/rad or N/m], ``shape_ratio`` =
        gamma/beta [1] (Ma et al., J. Appl. Mech. 71 (2004) 342,
        doi:10.1115/1.1668082).  Standard errors by the delta method with the full
        covariance of the free values (correlations included, n free or fixed).
        None for a model that declares no invariants.
        """
        return self.invariant_values

    @property
    def nrmse(self) -> float:
        """Root mean square of the per-record NRMSE [-]."""
        return float(np.sqrt(np.mean([r.nrmse**2 for r in self.records])))

    # ---- fit statistics (lmfit's definitions; mrid.fitting.statistics) -------------------------
    @property
    def statistics(self) -> FitStatistics:
        """ndata, nvarys, nfree, chisqr, redchi, aic and bic of this fit, on the samples it fitted."""
        return FitStatistics.of(self.records, len(self.slots))

    @property
    def ndata(self) -> int:
        """Samples in the residual, all records [1]."""
        return self.statistics.ndata

    @property
    def nvarys(self) -> int:
        """Free values (search values and linear coefficients; ``len(slots)``) [1]."""
        return len(self.slots)

    @property
    def nfree(self) -> int:
        """Degrees of freedom, ``ndata - nvarys`` [1]."""
        return self.statistics.nfree

    @property
    def chisqr(self) -> float:
        """Sum of squared residuals, each over its record's load peak-to-peak [1]."""
        return self.statistics.chisqr

    @property
    def redchi(self) -> float:
        """Reduced chi-square, ``chisqr / max(1, nfree)`` [1]."""
        return self.statistics.redchi

    @property
    def aic(self) -> float:
        """Akaike information criterion, ``ndata ln(chisqr/ndata) + 2 nvarys`` [1]."""
        return self.statistics.aic

    @property
    def bic(self) -> float:
        """Bayesian information criterion, ``ndata ln(chisqr/ndata) + nvarys ln(ndata)`` [1]."""
        return self.statistics.bic

    def table(self, method: str = "pchip", out_of_range: str | None = None) -> ParameterTable:
        """The fitted :class:`mrid.tables.ParameterTable` (one row per current).

        ``out_of_range``: the table's policy outside its currents; None gives ``"refuse"``,
        or ``"clamp"`` for a fit of varying-command tests (its rows span the commands the
        fit saw, and another random test reaches a little beyond them: the command is then
        held at the fitted range, never extrapolated silently).

        Raises
        ------
        FitError
            When the fitted values make no admissible model at some current (a safety
            net: the linear parameters are solved within their bounds).
        """
        from ..current_laws import METHODS, OUT_OF_RANGE
        from ..envelope import envelope_from_records
        from ..tables import ParameterTable

        varying = self.options.get("command") == "varying"  # rows are commands of one law (mrid.fitting.varying)
        if out_of_range is None:
            out_of_range = "clamp" if varying else "refuse"
        if method not in METHODS or out_of_range not in OUT_OF_RANGE:
            raise TableError(f"method must be one of {', '.join(METHODS)} and out_of_range one of "
                             f"{', '.join(OUT_OF_RANGE)}, got {method!r} and {out_of_range!r}")
        quality: dict[str, list[float]] = {"nrmse": [], "r2": [], "rmse": [], "n_records": []}
        for cur in self.currents:
            rs = self.records if varying else [r for r in self.records
                                               if np.isclose(r.current, cur, rtol=0, atol=1e-9)]
            quality["nrmse"].append(float(np.sqrt(np.mean([r.nrmse**2 for r in rs]))))
            quality["r2"].append(float(np.mean([r.r2 for r in rs])))
            quality["rmse"].append(float(np.sqrt(np.mean([r.rmse**2 for r in rs]))))
            quality["n_records"].append(float(len(rs)))
        meta = {"gauge": ", ".join(f"{k} = {v:g}" for k, v in self.fixed.items()) or "none",
                "source": self.source, "source_checksum": self.checksum, "solver": json_safe(self.solver),
                "fit": json_safe(self.options), "fit_nrmse": self.nrmse, "shared": list(self.shared),
                "fit_success": self.success, "constraints": dict(self.constraints or {})}
        if varying:  # every command row saw the whole excitation
            xs = np.concatenate([r.displacement for r in self.records])
            vs = np.concatenate([np.abs(r.velocity) for r in self.records])
            pooled = {"envelope_displacement_min": xs.min(), "envelope_displacement_max": xs.max(),
                      "envelope_velocity_peak": vs.max(), "envelope_frequency_min": np.nan,
                      "envelope_frequency_max": np.nan}  # a random excitation has no one frequency
            envelope = {k: np.full(self.currents.size, float(v)) for k, v in pooled.items()}
            eta = self.options.get("eta")
            command_filter = None if eta is None else {"eta": eta, "eta_stderr": self.options.get("eta_stderr")}
        else:
            envelope = envelope_from_records(self.records, self.currents)  # what the fit saw, per current
            command_filter = None
        try:
            return ParameterTable(self.model, self.currents, self.values, stderr=self.stderr, quality=quality,
                                  kind=self.kind, method=method, out_of_range=out_of_range, metadata=meta,
                                  covariance=self.covariance_table(), envelope=envelope, laws=self.laws,
                                  command_unit=self.command_unit, command_filter=command_filter)
        except (ModelError, TableError) as exc:
            raise FitError(f"model {self.model!r}: the fit gives no admissible model ({exc}); "
                           "the model may not suit these loops") from None

    def model_at(self, current: float, **kwargs: Any) -> HysteresisModel:
        """A ready model at ``current`` [A], through the fitted table's current law."""
        return self.table().model(current, **kwargs)

    # ---- reporting ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: parameters, errors, quality, warnings, solver."""
        inv = self.invariants()
        return json_safe({
            "model": self.model, "kind": self.kind, "success": self.success, "message": self.message,
            "command_unit": self.command_unit, "currents": self.currents, "units": self.units,
            "fixed": self.fixed, "shared": self.shared,
            "parameters": {n: {"value": v, "stderr": self.stderr[n]} for n, v in self.values.items()},
            "invariants": inv, "nrmse": self.nrmse, **self.statistics.to_dict(),
            "records": [r.to_dict() for r in self.records],
            "n_evaluations": self.n_evaluations, "elapsed_s": self.elapsed, "warnings": list(self.warnings),
            "solver": self.solver, "options": self.options, "source_checksum": self.checksum,
            "attempts": self.attempts, "laws": self.laws or {}, "constraints": self.constraints or {},
            "coefficient_units": {c: _concrete(u, self.kind) for c, u in (self.coefficient_units or {}).items()},
            "record_zeros": self.zeros,
        })

    def summary(self) -> dict[str, Any]:
        """Deprecated alias of :meth:`to_dict` (kept for existing callers)."""
        return self.to_dict()

    def to_pandas(self) -> pd.DataFrame:
        """The parameters as a DataFrame: one row per current [A], a column per parameter
        and its ``_stderr`` (SI, units in :attr:`units`)."""
        import pandas as pd

        cols = {"current": self.currents}
        for n, v in self.values.items():
            cols[n] = v
            cols[f"{n}_stderr"] = self.stderr[n]
        return pd.DataFrame(cols).set_index("current")

    def plot(self, path: str | os.PathLike[str] | None = None, **kwargs: Any) -> Figure | None:
        """Measured and fitted loops (:func:`mrid.plotting.plot_fit`)."""
        from ..plotting import plot_fit

        return plot_fit(self, path, **kwargs)

    def report(self, min_correl: float = 0.3) -> str:
        """Text report in lmfit's manner: statistics, parameters, correlations, warnings."""
        cur = self.currents
        n_samples = sum(int(r.mask.sum()) for r in self.records)
        stats = self.statistics
        constraints, laws, coefficient_units = self.constraints or {}, self.laws or {}, self.coefficient_units or {}
        lines = ["[[Model]]", f"    {self.model} ({self.kind}); fixed: "
                 + (", ".join(f"{k} = {v:g}" for k, v in self.fixed.items()) or "none")]
        lines += ["[[Fit Statistics]]",
                  f"    # records          = {len(self.records)}",
                  f"    # {'commands' if self.command_unit == 'V' else 'currents'}         = {cur.size}"
                  + (" (command voltages [V])" if self.command_unit == "V" else ""),
                  f"    # samples used     = {n_samples}",
                  f"    # function evals   = {self.n_evaluations}",
                  f"    # data points      = {stats.ndata}",
                  f"    # variables        = {stats.nvarys}",
                  f"    chi-square         = {stats.chisqr:.6g}",
                  f"    reduced chi-square = {stats.redchi:.6g}",
                  f"    Akaike info crit   = {stats.aic:.6g}",
                  f"    Bayesian info crit = {stats.bic:.6g}",
                  f"    sum of NRMSE^2     = {sum(r.nrmse ** 2 for r in self.records):.6g}",
                  f"    NRMSE (rms)        = {self.nrmse:.4%}",
                  f"    elapsed            = {self.elapsed:.3f} s",
                  f"    converged          = {self.success} ({self.message})"]
        lines.append("[[Shared parameters]]")
        for n in self.values:
            if n in self.shared or n in self.fixed:
                v, se = float(self.values[n][0]), float(self.stderr[n][0])
                tag = " (fixed)" if n in self.fixed else _pm(v, se)
                if n in constraints:
                    tag += f" (tied: {n} = {constraints[n]})"
                lines.append(f"    {n:<8s} = {_fmt(v)}{tag} [{self.units[n]}]")
        per = [n for n in self.values if n not in self.shared and n not in self.fixed]
        if per:
            lines.append("[[Per-current parameters]]")
            for n in per:
                how = f" (law {laws[n]['form']})" if n in laws else (
                    f" (tied: {n} = {constraints[n]})" if n in constraints else "")
                lines.append(f"    {n} [{self.units[n]}]{how}:")
                for g, i in enumerate(cur):
                    v, se = self.values[n][g], self.stderr[n][g]
                    lines.append(f"      {i:8.4g} {self.command_unit}: {_fmt(v)}{_pm(v, se)}")
        for n, law in laws.items():
            lines.append(f"[[Current law]] {n} = {_law_text(law['form'], n)} [{self.units[n]}]")
            for c, v in law["coefficients"].items():
                unit = _concrete(coefficient_units[c], self.kind)
                lines.append(f"    {c:<10s} = {_fmt(v)}{_pm(v, law['stderr'][c])} [{unit}]")
        inv = self.invariants()
        if inv is not None:
            lines.append("[[Gauge invariants]]")
            for name, d in inv.items():
                vals = ", ".join(f"{_fmt(v)}" for v in np.atleast_1d(d["value"]))
                lines.append(f"    {name}: {vals}")
        lines.append("[[Records]]")
        command = "command[V]" if self.command_unit == "V" else "current[A]"
        zero_head = f" {'zero[' + _concrete('N*m', self.kind) + ']':>10s}" if self.zeros else ""
        lines.append(f"    {'test':<24s} {command:>10s} {'NRMSE':>9s} {'R^2':>9s} {'RMSE/max':>9s}{zero_head}")
        for r in self.records:
            zero = f" {self.zeros[r.test]:10.4g}" if r.test in self.zeros else ""
            lines.append(f"    {r.test:<24s} {r.current:10.4g} {r.nrmse:9.4%} {r.r2:9.6f} {r.rmse_over_max:9.4%}{zero}")
        if self.zeros:
            lines.append("    (zero: each record's load zero, fitted per record)")
        pairs = []
        k = len(self.labels)
        for i in range(k):
            for j in range(i + 1, k):
                c = self.correlation[i, j]
                if math.isfinite(c) and abs(c) >= min_correl:
                    pairs.append((abs(c), self.labels[i], self.labels[j], c))
        if pairs:
            lines.append(f"[[Correlations]] (unreported correlations are < {min_correl:.3f})")
            for _, a, b, c in sorted(pairs, reverse=True)[:20]:
                lines.append(f"    C({a}, {b}) = {c:+.4f}")
        if self.warnings:
            lines.append("[[Warnings]]")
            lines += [f"    {w}" for w in self.warnings]
        return "\n".join(lines)

    def fit_report(self, min_correl: float = 0.3) -> str:
        """Deprecated alias of :meth:`report` (lmfit's name; kept for existing callers)."""
        return self.report(min_correl)

    def __str__(self) -> str:
        return self.report()


def _law_text(form: str, n: str) -> str:
    """A law's formula in its coefficient names."""
    if form == "exp":
        return f"{n}_p0 + {n}_p1*(1 - exp(-I/{n}_Is))"
    degree = 1 if form == "linear" else int(form[4:])
    return " + ".join(f"{n}_I{k}" + ("" if k == 0 else "*I" if k == 1 else f"*I^{k}") for k in range(degree + 1))


def _concrete(unit: str, kind: str) -> str:
    from ..tables import concrete_unit

    return concrete_unit(unit, kind)


def _pm(v: float, se: float) -> str:
    if not math.isfinite(se):
        return " +/- nan"
    rel = f" ({se / abs(v):.2%})" if v != 0 else ""
    return f" +/- {se:.3g}{rel}"


def _diagnose(*, correlation: np.ndarray, labels: list[str], at_bounds: list[str], relative_error: np.ndarray,
              success: bool, message: str, **_: Any) -> list[str]:
    """The solver's warnings: correlated, poorly fixed pairs; search coordinates at bounds."""
    out = []
    k = len(labels)
    for i in range(k):
        for j in range(i + 1, k):
            c = correlation[i, j]
            worst = max(relative_error[i], relative_error[j])
            if math.isfinite(c) and abs(c) > CORRELATION_WARNING and not worst <= CORRELATED_RELATIVE_ERROR:
                out.append(f"{labels[i]} and {labels[j]} are correlated ({c:+.4f}): "
                           "the data fix a combination of them better than either (see their standard errors)")
    for name in at_bounds:
        out.append(f"{name} is at a bound of its search range")
    if not success:
        out.append(f"solver: {message}")
    return out


def _linear_at_bounds(problem: VarProProblem, lam: np.ndarray, currents: np.ndarray) -> list[str]:
    """Labels of the linear coefficients solved onto a finite bound (e.g. c = 0)."""
    out = []
    for slot, v, lo, hi in zip(problem.lambda_slots, lam, problem._lam_lower, problem._lam_upper, strict=True):
        if any(math.isfinite(b) and abs(v - b) <= 1e-9 * max(abs(b), 1.0) for b in (lo, hi)):
            out.append(_slot_label(slot, currents))
    return out


def _at_bounds(coords: Any, lmfit_result: Any) -> list[str]:
    """Labels (user parameter names) of the search coordinates that ended at a bound."""
    out: list[str] = []
    if lmfit_result is None:
        return out
    for name, label, (lo, hi), scale in zip(coords.names, coords.labels, coords.bounds, coords.scales,
                                            strict=True):
        v = lmfit_result.params[name].value
        for b in (lo, hi):
            if np.isfinite(b) and abs(v - b) <= 1e-6 * max(abs(b), abs(scale)):
                out.append(label)
    return out


def _values_at(layout: Layout, problem: VarProProblem, theta: Mapping[Slot, float], lam: np.ndarray) -> Any:
    """Every parameter per current as a function of a step ``h`` along free slot ``j``."""
    p_theta = len(problem.theta_slots)
    base = np.array([theta[s] for s in problem.theta_slots] + [float(v) for v in lam])

    def at(j: int | None = None, h: float = 0.0) -> dict[str, np.ndarray]:
        x = base.copy()
        if j is not None:
            x[j] += h
        th = dict(zip(problem.theta_slots, x[:p_theta], strict=True))
        return layout.values_per_group(th, x[p_theta:])

    at.base = base  # type: ignore[attr-defined]
    return at


def _delta_method(values_at: Any, slots: list[Slot], cov: np.ndarray, fn: Any) -> dict[str, dict[str, np.ndarray]]:
    """``fn(values)`` (name -> array over currents) with standard errors by the delta method.

    The gradient with respect to every free value is taken by central differences
    with a relative step of 1e-6; the full covariance carries the correlations.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        base = fn(values_at())
        if not base:
            return {}
        n_cur = next(iter(values_at().values())).size
        grads = {k: np.zeros((n_cur, len(slots))) for k in base}
        for j in range(len(slots)):
            h = 1e-6 * max(abs(float(values_at.base[j])), 1e-12)
            try:
                up, down = fn(values_at(j, h)), fn(values_at(j, -h))
            except ModelError:
                up = down = {k: np.full(n_cur, np.nan) for k in base}
            for k in base:
                grads[k][:, j] = (np.asarray(up[k]) - np.asarray(down[k])) / (2.0 * h)
        out = {}
        for k, v in base.items():
            gk = np.nan_to_num(grads[k], nan=np.nan, posinf=np.nan, neginf=np.nan)
            var = np.einsum("gi,ij,gj->g", gk, cov, gk) if cov.size else np.zeros(n_cur)
            out[k] = {"value": np.broadcast_to(v, (n_cur,)).astype(float),
                      "stderr": np.sqrt(np.clip(var, 0.0, None))}
    return out


def _invariants(model_class: type[HysteresisModel], values_at: Any, slots: list[Slot],
                cov: np.ndarray, kind: str = "rotary") -> dict[str, dict[str, np.ndarray]] | None:
    """The model's invariants per current, named by the device's kind (``yield_force`` for a
    linear device); standard errors by the delta method, full covariance."""
    from ..tables import concrete_name

    found = _delta_method(values_at, slots, cov, model_class.invariants_of)
    return {concrete_name(n, kind): v for n, v in found.items()} or None


def _covariance(problem: VarProProblem, coords: Any, theta: Mapping[Slot, float], lam: np.ndarray) -> np.ndarray:
    """Covariance of (theta, lambda) from the full Jacobian at the optimum: s^2 (J^T J)^-1.

    The nonlinear columns are the model's exact sensitivities with the linear
    coefficients held fixed (:func:`~mrid.fitting.jacobian.design_derivatives`), or
    forward differences for a model without them; the linear columns are exact
    (-weight * basis).  The Jacobian is reduced one record at a time (QR of each block,
    the small R factors stacked); the stack is then inverted by SVD with column scaling.
    Samples are treated as independent, so filtered or autocorrelated data give
    optimistic errors.
    """
    _, designs = problem.solve(theta)
    p_theta, p_lam = len(problem.theta_slots), len(problem.lambda_slots)
    exact = design_derivatives(problem, coords, theta, lam)
    shifted = _shifted_designs(problem, coords, theta) if exact is None else []

    def record_residual(k: int, design: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        r = problem.records[k]
        offset, basis = design
        f = r.used
        pred = offset[f] + basis[f] @ lam[problem.columns[k]] if lam.size else offset[f]
        return r.weight * (r.load[f] - pred)

    factors, ssr, n = [], 0.0, 0
    for k, r in enumerate(problem.records):
        r0 = record_residual(k, designs[k])
        ssr += float(r0 @ r0)
        n += r0.size
        block = np.zeros((r0.size, p_theta + p_lam))
        if exact is not None:
            block[:, :p_theta] = exact[k]
        for j, (d_shift, h) in enumerate(shifted):
            block[:, j] = (record_residual(k, d_shift[k]) - r0) / h
        block[:, p_theta + problem.columns[k]] = -r.weight * designs[k][1][r.used]
        factors.append(np.linalg.qr(block, mode="r"))
    stack = np.vstack(factors)
    dof = max(n - (p_theta + p_lam), 1)
    s2 = ssr / dof
    scale = np.sqrt(np.einsum("ij,ij->j", stack, stack))
    scale[scale == 0] = 1.0
    _, sv, vt = np.linalg.svd(stack / scale, full_matrices=False)
    keep = sv > 1e-10 * sv[0] if sv.size else sv.astype(bool)
    v = vt[keep].T / sv[keep]
    return s2 * (v @ v.T) / np.outer(scale, scale)


def _shifted_designs(problem: VarProProblem, coords: Any, theta: Mapping[Slot, float]) -> list:
    """(designs at theta + h e_j, h) for every nonlinear slot j: forward differences."""
    out = []
    for slot in problem.theta_slots:
        v = theta[slot]
        ref = max(abs(v), coords.step_reference(slot, theta))
        h = 1e-6 * max(ref, 1e-12)
        shifted = dict(theta)
        shifted[slot] = v + h
        _, d_shift = problem.solve(shifted)
        if d_shift is None:
            shifted[slot] = v - h
            _, d_shift = problem.solve(shifted)
            h = -h
        out.append((d_shift, h))
    return out
