"""Fit results: parameters with standard errors and correlations, per-record quality, reports."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import FitError, ModelError, TableError
from .problem import Layout, PreparedRecord, VarProProblem

Slot = tuple[str, int | None]
CORRELATION_WARNING = 0.99


@dataclass
class RecordFit:
    """Measured and modelled load of one record, and the quality of the match.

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
        m, p = r.load[r.first:], predicted[r.first:]
        err = m - p
        rmse = float(np.sqrt(np.mean(err * err)))
        ss_tot = float(np.sum((m - m.mean()) ** 2)) or 1.0
        return cls(r.test, r.current, r.time, r.displacement, r.velocity, r.load, predicted, r.mask,
                   rmse, rmse / (float(np.ptp(m)) or 1.0), 1.0 - float(err @ err) / ss_tot,
                   rmse / (float(np.max(np.abs(m))) or 1.0))

    def summary(self) -> dict[str, Any]:
        """JSON-safe quality figures."""
        return {"test": self.test, "current": self.current, "n_samples": int(self.mask.sum()),
                "rmse": self.rmse, "nrmse": self.nrmse, "r2": self.r2, "rmse_over_max": self.rmse_over_max}


def _fmt(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else "nan"


def _slot_label(slot: Slot, currents: np.ndarray) -> str:
    name, g = slot
    return name if g is None else f"{name}@{currents[g]:g}A"


@dataclass
class FitResult:
    """The outcome of :func:`mrid.fitting.fit_global`.

    Attributes
    ----------
    model : str
        Model name.
    kind : str
        ``"rotary"`` or ``"linear"``.
    currents : ndarray
        Fitted currents [A].
    values : dict of str to ndarray
        Every model parameter at every current [SI]; shared and fixed ones repeat.
    stderr : dict of str to ndarray
        Standard errors (NaN for fixed parameters) [SI].
    correlation : ndarray
        Correlation matrix of the free parameters, labelled by ``labels``.
    records : list of RecordFit
        Per-record match.
    """

    model: str
    kind: str
    currents: np.ndarray
    values: dict[str, np.ndarray]
    stderr: dict[str, np.ndarray]
    labels: list[str]
    correlation: np.ndarray
    records: list[RecordFit]
    fixed: dict[str, float]
    shared: list[str]
    n_evaluations: int
    elapsed: float
    success: bool
    message: str
    solver: dict[str, Any]
    options: dict[str, Any]
    checksum: str
    attempts: list[dict[str, Any]]
    at_bounds: list[str]
    units: dict[str, str]
    source: str | None = None
    warnings: list[str] = field(default_factory=list)

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def build(cls, *, model: str, layout: Layout, problem: VarProProblem, currents: np.ndarray,
              theta: Mapping[Slot, float], lam: np.ndarray, records: list[RecordFit], kind: str,
              lmfit_result: Any, attempts: list[dict[str, Any]], elapsed: float,
              solver: dict[str, Any], options: dict[str, Any], checksum: str, coords: Any,
              source: str | None) -> FitResult:
        """Assemble the result of :func:`mrid.fitting.fit_global` (values, covariance, warnings)."""
        from ..tables import concrete_unit

        n_groups = currents.size
        slots = list(problem.theta_slots) + list(problem.lambda_slots)
        estimate = {**dict(theta), **{s: float(v) for s, v in zip(problem.lambda_slots, lam, strict=True)}}
        cov = _covariance(problem, layout, theta, lam)
        sd = np.sqrt(np.clip(np.diag(cov), 0, None)) if cov.size else np.zeros(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sd, sd) if cov.size else cov
        values: dict[str, np.ndarray] = {}
        stderr: dict[str, np.ndarray] = {}
        index = {s: k for k, s in enumerate(slots)}
        for p in layout.model_class.parameters:
            n = p.name
            if n in layout.fixed:
                values[n] = np.full(n_groups, layout.fixed[n])
                stderr[n] = np.full(n_groups, np.nan)
                continue
            keys = [(n, None)] * n_groups if n in layout.shared else [(n, g) for g in range(n_groups)]
            values[n] = np.array([estimate[k] for k in keys])
            stderr[n] = np.array([sd[index[k]] for k in keys])
        labels = [_slot_label(s, currents) for s in slots]
        at_bounds = []
        if lmfit_result is not None:
            for name, (lo, hi), scale in zip(coords.names, coords.bounds, coords.scales, strict=True):
                v = lmfit_result.params[name].value
                for b in (lo, hi):
                    if np.isfinite(b) and abs(v - b) <= 1e-6 * max(abs(b), abs(scale)):
                        at_bounds.append(name)
        success = bool(lmfit_result.success) if lmfit_result is not None else True
        message = str(lmfit_result.message) if lmfit_result is not None else "linear least squares"
        units = {p.name: concrete_unit(p.unit, kind) for p in layout.model_class.parameters}
        result = cls(model, kind, currents, values, stderr, labels, corr, records, dict(layout.fixed),
                     sorted(layout.shared), problem.n_evaluations, elapsed, success, message, solver,
                     options, checksum, attempts, at_bounds, units, source)
        result.warnings = result._diagnose()
        return result

    def _diagnose(self) -> list[str]:
        out = []
        k = len(self.labels)
        for i in range(k):
            for j in range(i + 1, k):
                c = self.correlation[i, j]
                if math.isfinite(c) and abs(c) > CORRELATION_WARNING:
                    out.append(f"{self.labels[i]} and {self.labels[j]} are correlated ({c:+.4f}): "
                               "the data fix a combination of them better than either (see their standard errors)")
        for name in self.at_bounds:
            out.append(f"search coordinate {name} is at a bound")
        for n, v in self.values.items():
            if n in self.fixed:
                continue
            se = self.stderr[n]
            bad = np.isfinite(se) & (se > np.abs(v))
            if bad.any():
                out.append(f"{n}: standard error exceeds the value at {int(bad.sum())} current(s): "
                           "poorly identified")
        if not self.success:
            out.append(f"solver: {self.message}")
        return out

    # ---- derived quantities ----------------------------------------------------------------
    def invariants(self) -> dict[str, dict[str, np.ndarray]] | None:
        """Gauge-invariant Bouc-Wen quantities per current, with standard errors.

        ``yield_torque`` = alpha*sqrt(A/(beta+gamma)) [N*m or N], ``preyield_stiffness``
        = alpha*A [N*m/rad or N/m], ``shape_ratio`` = gamma/beta [-]
        (Ma et al., J. Appl. Mech. 71 (2004) 342, doi:10.1115/1.1668082).
        """
        v = self.values
        if not all(k in v for k in ("alpha", "A", "beta", "gamma")):
            return None
        a, A, b, g = v["alpha"], v["A"], v["beta"], v["gamma"]
        s = self.stderr
        bsum = b + g
        se_b = np.nan_to_num(s["beta"]) if "beta" not in self.fixed else 0 * a
        se_g = np.nan_to_num(s["gamma"]) if "gamma" not in self.fixed else 0 * a
        se_a = np.nan_to_num(s["alpha"])
        # alpha = 0 or beta + gamma = 0 (no saturation) give inf/NaN here, not a warning
        with np.errstate(divide="ignore", invalid="ignore"):
            ty = a * np.sqrt(A / bsum)
            # delta method, beta/gamma correlation neglected in this summary
            se_ty = np.sqrt((ty / a * se_a) ** 2 + (ty / (2 * bsum)) ** 2 * (se_b**2 + se_g**2))
            shape = g / b
            se_shape = np.sqrt((se_g / b) ** 2 + (g * se_b / b**2) ** 2)
        return {"yield_torque": {"value": ty, "stderr": se_ty},
                "preyield_stiffness": {"value": a * A, "stderr": se_a * A},
                "shape_ratio": {"value": shape, "stderr": se_shape}}

    @property
    def nrmse(self) -> float:
        """Root mean square of the per-record NRMSE [-]."""
        return float(np.sqrt(np.mean([r.nrmse**2 for r in self.records])))

    def table(self, method: str = "pchip", out_of_range: str = "refuse"):
        """The fitted :class:`mrid.tables.ParameterTable` (one row per current).

        Raises
        ------
        FitError
            When the fitted values make no admissible model at some current (a safety
            net: the linear parameters are solved within their bounds).
        """
        from ..current_laws import METHODS, OUT_OF_RANGE
        from ..envelope import envelope_from_records
        from ..tables import ParameterTable

        if method not in METHODS or out_of_range not in OUT_OF_RANGE:
            raise TableError(f"method must be one of {', '.join(METHODS)} and out_of_range one of "
                             f"{', '.join(OUT_OF_RANGE)}, got {method!r} and {out_of_range!r}")
        quality = {"nrmse": [], "r2": [], "rmse": [], "n_records": []}
        for cur in self.currents:
            rs = [r for r in self.records if np.isclose(r.current, cur, rtol=0, atol=1e-9)]
            quality["nrmse"].append(float(np.sqrt(np.mean([r.nrmse**2 for r in rs]))))
            quality["r2"].append(float(np.mean([r.r2 for r in rs])))
            quality["rmse"].append(float(np.sqrt(np.mean([r.rmse**2 for r in rs]))))
            quality["n_records"].append(float(len(rs)))
        meta = {"gauge": ", ".join(f"{k} = {v:g}" for k, v in self.fixed.items()) or "none",
                "source": self.source, "source_checksum": self.checksum, "solver": _json_safe(self.solver),
                "fit": _json_safe(self.options), "fit_nrmse": self.nrmse, "shared": self.shared,
                "fit_success": self.success}
        envelope = envelope_from_records(self.records, self.currents)  # what the fit saw, per current
        try:
            return ParameterTable(self.model, self.currents, self.values, stderr=self.stderr, quality=quality,
                                  kind=self.kind, method=method, out_of_range=out_of_range, metadata=meta,
                                  envelope=envelope)
        except (ModelError, TableError) as exc:
            raise FitError(f"model {self.model!r}: the fit gives no admissible model ({exc}); "
                           "the model may not suit these loops") from None

    def model_at(self, current: float, **kwargs: Any):
        """A ready model at ``current`` [A], through the fitted table's current law."""
        return self.table().model(current, **kwargs)

    # ---- reporting ----------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """JSON-safe summary: parameters, errors, quality, warnings, solver."""
        inv = self.invariants()
        return _json_safe({
            "model": self.model, "kind": self.kind, "success": self.success, "message": self.message,
            "currents": self.currents, "units": self.units, "fixed": self.fixed, "shared": self.shared,
            "parameters": {n: {"value": v, "stderr": self.stderr[n]} for n, v in self.values.items()},
            "invariants": inv, "nrmse": self.nrmse, "records": [r.summary() for r in self.records],
            "n_evaluations": self.n_evaluations, "elapsed_s": self.elapsed, "warnings": self.warnings,
            "solver": self.solver, "options": self.options, "source_checksum": self.checksum,
            "attempts": self.attempts,
        })

    def fit_report(self, min_correl: float = 0.3) -> str:
        """Text report in lmfit's manner: statistics, parameters, correlations, warnings."""
        cur = self.currents
        n_samples = sum(int(r.mask.sum()) for r in self.records)
        lines = ["[[Model]]", f"    {self.model} ({self.kind}); fixed: "
                 + (", ".join(f"{k} = {v:g}" for k, v in self.fixed.items()) or "none")]
        lines += ["[[Fit Statistics]]",
                  f"    # records          = {len(self.records)}",
                  f"    # currents         = {cur.size}",
                  f"    # samples used     = {n_samples}",
                  f"    # function evals   = {self.n_evaluations}",
                  f"    sum of NRMSE^2     = {sum(r.nrmse ** 2 for r in self.records):.6g}",
                  f"    NRMSE (rms)        = {self.nrmse:.4%}",
                  f"    elapsed            = {self.elapsed:.3f} s",
                  f"    converged          = {self.success} ({self.message})"]
        lines.append("[[Shared parameters]]")
        for n in self.values:
            if n in self.shared or n in self.fixed:
                v, se = float(self.values[n][0]), float(self.stderr[n][0])
                tag = " (fixed)" if n in self.fixed else _pm(v, se)
                lines.append(f"    {n:<8s} = {_fmt(v)}{tag} [{self.units[n]}]")
        per = [n for n in self.values if n not in self.shared and n not in self.fixed]
        if per:
            lines.append("[[Per-current parameters]]")
            for n in per:
                lines.append(f"    {n} [{self.units[n]}]:")
                for g, i in enumerate(cur):
                    v, se = self.values[n][g], self.stderr[n][g]
                    lines.append(f"      {i:8.4g} A: {_fmt(v)}{_pm(v, se)}")
        inv = self.invariants()
        if inv is not None:
            lines.append("[[Gauge invariants]]")
            for name, d in inv.items():
                vals = ", ".join(f"{_fmt(v)}" for v in np.atleast_1d(d["value"]))
                lines.append(f"    {name}: {vals}")
        lines.append("[[Records]]")
        lines.append(f"    {'test':<24s} {'current[A]':>10s} {'NRMSE':>9s} {'R^2':>9s} {'RMSE/max':>9s}")
        for r in self.records:
            lines.append(f"    {r.test:<24s} {r.current:10.4g} {r.nrmse:9.4%} {r.r2:9.6f} {r.rmse_over_max:9.4%}")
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

    def __str__(self) -> str:
        return self.fit_report()


def _pm(v: float, se: float) -> str:
    if not math.isfinite(se):
        return " +/- nan"
    rel = f" ({se / abs(v):.2%})" if v != 0 else ""
    return f" +/- {se:.3g}{rel}"


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def _covariance(problem: VarProProblem, layout: Layout, theta: Mapping[Slot, float], lam: np.ndarray) -> np.ndarray:
    """Covariance of (theta, lambda) from the full Jacobian at the optimum: s^2 (J^T J)^-1.

    The nonlinear columns are forward differences with the linear coefficients held
    fixed; the linear columns are exact (-weight * basis).  The Jacobian is reduced one
    record at a time (QR of each block, the small R factors stacked), so memory stays
    at one record's block; the stack is then inverted by SVD with column scaling.
    Samples are treated as independent, so filtered or autocorrelated data give
    optimistic errors.
    """
    _, designs = problem.solve(theta)
    p_theta, p_lam = len(problem.theta_slots), len(problem.lambda_slots)
    shifted_designs, steps = [], []
    for slot in problem.theta_slots:
        v = theta[slot]
        name, g = slot
        ref = abs(v)
        if name in ("beta", "gamma") and ("beta", g) in theta and ("gamma", g) in theta:
            ref = max(ref, 1e-3 * abs(theta[("beta", g)] + theta[("gamma", g)]))
        h = 1e-6 * max(ref, 1e-12)
        shifted = dict(theta)
        shifted[slot] = v + h
        _, d_shift = problem.solve(shifted)
        if d_shift is None:
            shifted[slot] = v - h
            _, d_shift = problem.solve(shifted)
            h = -h
        shifted_designs.append(d_shift)
        steps.append(h)

    def record_residual(k: int, design) -> np.ndarray:
        r = problem.records[k]
        offset, basis = design
        f = r.first
        pred = offset[f:] + basis[f:] @ lam[problem._cols[k]] if lam.size else offset[f:]
        return r.weight * (r.load[f:] - pred)

    factors, ssr, n = [], 0.0, 0
    for k, r in enumerate(problem.records):
        r0 = record_residual(k, designs[k])
        ssr += float(r0 @ r0)
        n += r0.size
        block = np.zeros((r0.size, p_theta + p_lam))
        for j, (d_shift, h) in enumerate(zip(shifted_designs, steps, strict=True)):
            block[:, j] = (record_residual(k, d_shift[k]) - r0) / h
        block[:, p_theta + problem._cols[k]] = -r.weight * designs[k][1][r.first:]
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
