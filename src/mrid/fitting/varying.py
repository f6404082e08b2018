"""Fits from tests whose command varies within a record (issue 20).

Control researchers identify MR dampers with a random displacement and a random,
switching command (Spencer et al. 1997: 0-2.25 V every few milliseconds at 3 kHz).  Such a
record has no setpoint: every parameter the model lets vary with the command is a *law*
in the command, evaluated sample by sample, and the command may reach the model through a
first-order filter ``du/dt = eta (c - u)`` (Spencer's eta [1/s]) whose rate is fitted too.

The problem (what this module solves, name for name):

* parameters the model shares across currents (``per_current=False`` in its declaration,
  or ``shared=``) stay constants; the others take a law in the command, ``poly1`` by
  default (Spencer's ``alpha = alpha_a + alpha_b u``, ``c0 = c0a + c0b u``,
  ``c1 = c1a + c1b u``), any law of :class:`~mrid.current_laws.LawForm` by ``laws=``;
* variable projection keeps linear parameters linear: a linear parameter with a law
  contributes one column per linear coefficient, its basis times the law's weight at the
  filtered command of each sample (Bouc-Wen: ``alpha_I0 z + alpha_I1 u z``);
* nonlinear parameters with a law go to the model per sample
  (:meth:`~mrid.models.HysteresisModel.design_rows`: the model's compiled step, the
  parameters over each step at the mean of the filtered command over it, the output at
  its end value);
* constant-current records in the same fit are commands that do not vary (the same laws);
* the outer search is scipy's trust-region least squares with a finite-difference
  Jacobian (the exact sensitivities of the constant-current fits do not cover parameters
  that vary within a record yet: stated in the result's solver options).

Starts: a fit of the model with every parameter shared (the existing constant fit, exact
Jacobians, on the records as they are) gives each law's intercept (slopes 0); then local
searches from a grid of filter rates on a window of the data pick the basin, and the
search on all samples polishes it.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..current_laws import LawForm
from ..exceptions import FitError, InputError, ModelError
from ..loops import LoopRecord, RecordSet
from ..models import get_model
from .problem import PreparedRecord, prepare_records
from .result import FitResult, RecordFit
from .velocity import velocity_bandwidth

if TYPE_CHECKING:  # pragma: no cover
    from ..models.base import HysteresisModel

#: the filter rate the start search begins at [1/s] (Spencer's damper: 190 1/s), and the
#: factors of the rate tried around the sketch's optimum before the polish
ETA_START = 100.0
ETA_PROBES = (0.3, 3.0)
#: bounds of the fitted filter rate [1/s]
ETA_BOUNDS = (1.0, 1e5)
#: samples of the window on which the start search runs (the polish uses every sample)
START_WINDOW = 12_000
#: commands [A or V] at which a fitted law is checked against the model's admissible set
LAW_CHECK_POINTS = 9
#: rows of the parameter table written from the laws (evenly over the fitted commands)
TABLE_ROWS = 5


@dataclass(frozen=True)
class CommandRecord:
    """A prepared record and its command per sample [A or V]."""

    prepared: PreparedRecord
    command: np.ndarray


@dataclass
class CommandLayout:
    """Which model parameters are fixed, constant or a law in the command; the free vector."""

    model_class: type[HysteresisModel]
    fixed: dict[str, float]
    constant: list[str]
    laws: dict[str, LawForm]
    fit_filter: bool
    eta: float  # the fixed rate when not fitted (inf: no filter)
    command_range: tuple[float, float]

    @property
    def theta_names(self) -> list[str]:
        """The nonlinear free values, in order: constants, law coefficients, then eta."""
        lin = set(self.model_class.linear)
        names = [n for n in self.constant if n not in lin]
        for n, law in self.laws.items():
            if n not in lin:
                names += [f"{n}_{s}" for s in law.suffixes]
        return names + (["eta"] if self.fit_filter else [])

    @property
    def lambda_names(self) -> list[str]:
        """The linear free values (solved exactly inside the residual)."""
        names = []
        for n in self.model_class.linear:
            if n in self.fixed:
                continue
            if n in self.laws:
                names += [f"{n}_{s}" for s, is_lin in zip(self.laws[n].suffixes, self.laws[n].linear, strict=True)
                          if is_lin]
            else:
                names.append(n)
        return names


def has_varying_command(records: Sequence[LoopRecord]) -> bool:
    """True when any record's command varies within the record."""
    return any(getattr(r, "varying_command", False) for r in records)


def _layout(model_class: type[HysteresisModel], records: Sequence[LoopRecord], *, shared: Sequence[str] | None,
            per_current: Sequence[str] | None, fixed: Mapping[str, float | None] | None,
            laws: Mapping[str, str] | None, command_filter: Any) -> CommandLayout:
    names = list(model_class.parameter_names())
    for label, given in (("shared", shared), ("per_current", per_current), ("fixed", fixed),
                         ("law", laws)):
        unknown = sorted(set(given or ()) - set(names))
        if unknown:
            raise InputError(f"{label}: {', '.join(map(repr, unknown))} is not a parameter of model "
                             f"{model_class.name!r} (its parameters: {', '.join(names)})")
    fixed_d = {k: float(v) for k, v in model_class.gauge.items()}
    for k, v in (fixed or {}).items():
        if v is None:
            fixed_d.pop(k, None)
        else:
            fixed_d[k] = model_class.spec(k).check(v, model_class.__name__)
    if shared is None:
        lawed = model_class.command_laws
        held = ({p.name for p in model_class.parameters if not p.per_current} if lawed is None
                else set(names) - set(lawed))
    else:
        held = set(shared)
    held -= set(per_current or ())
    law_d = {n: LawForm(f) for n, f in (laws or {}).items()}
    for n in names:
        if n not in fixed_d and n not in held and n not in law_d:
            law_d[n] = LawForm("poly1")  # Spencer et al. 1997's linear laws in the command
    for n in law_d:
        if n in fixed_d:
            raise InputError(f"law: {n!r} is fixed; a fixed parameter takes no law")
    constant = [n for n in names if n in held and n not in fixed_d and n not in law_d]
    commands = np.concatenate([r.command for r in records])
    lo, hi = float(commands.min()), float(commands.max())
    if not hi > lo:
        raise InputError("a fit with laws in the command needs a command that varies (all records hold "
                         f"{lo:g})")
    if command_filter in (None, "fit", "auto"):
        fit_filter, eta = True, math.inf
    elif command_filter in ("none", False):
        fit_filter, eta = False, math.inf
    else:
        eta = float(command_filter)
        if not (math.isfinite(eta) and eta > 0):
            raise InputError(f"command_filter must be 'fit', 'none' or a rate > 0 [1/s], got {command_filter!r}")
        fit_filter = False
    return CommandLayout(model_class, fixed_d, constant, {n: law_d[n] for n in names if n in law_d}, fit_filter,
                         eta, (lo, hi))


class CommandProblem:
    """The variable-projection residual of a fit with laws in the command."""

    def __init__(self, layout: CommandLayout, records: list[CommandRecord], design_options: Mapping | None = None):
        self.layout = layout
        self.records = records
        self.design_options = dict(design_options or {})
        self.theta_names = layout.theta_names
        self.lambda_names = layout.lambda_names
        self.n_residuals = int(sum(r.prepared.n_used for r in records))
        self.n_evaluations = 0

    # ---- parameters ------------------------------------------------------------------
    def _eta(self, theta: Mapping[str, float]) -> float:
        return float(theta["eta"]) if self.layout.fit_filter else self.layout.eta

    def law_values(self, name: str, coefficients: Mapping[str, float], u: np.ndarray) -> np.ndarray:
        """A lawed parameter at the commands ``u`` from its coefficients (by full name)."""
        law = self.layout.laws[name]
        return np.asarray(law.value(u, [coefficients[f"{name}_{s}"] for s in law.suffixes]), dtype=float)

    def check(self, free: Mapping[str, float]) -> None:
        """ModelError when the parameters leave the admissible set over the fitted commands."""
        lo, hi = self.layout.command_range
        grid = np.linspace(lo, hi, LAW_CHECK_POINTS)
        base = {**self.layout.fixed, **{n: free[n] for n in self.layout.constant}}
        for k, u in enumerate(grid):
            p = dict(base)
            for n in self.layout.laws:
                p[n] = float(self.law_values(n, free, np.array([u]))[0])
            if k == 0 or k == LAW_CHECK_POINTS - 1 or any(law.degree != 1 for law in self.layout.laws.values()):
                self.layout.model_class.check_all(p, f"at command {u:.6g}")

    def filtered(self, r: CommandRecord, eta: float) -> tuple[np.ndarray, np.ndarray]:
        """(filtered command at each sample, its mean over the step ending there)."""
        if math.isinf(eta):
            return r.command, r.command
        from ..models._stepping import filter_path_into

        t = r.prepared.time
        end, mean = np.empty_like(t), np.empty_like(t)
        filter_path_into(end, mean, t, r.command, eta, float(r.command[0]))
        return end, mean

    # ---- the residual -------------------------------------------------------------------
    def designs(self, theta: Mapping[str, float]) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """Per record the offset and the columns of the linear free values; None outside the admissible set."""
        model, layout = self.layout.model_class, self.layout
        lin = set(model.linear)
        eta = self._eta(theta)
        scalars = {**{n: v for n, v in layout.fixed.items() if n not in lin},
                   **{n: theta[n] for n in layout.constant if n not in lin}}
        out = []
        for r in self.records:
            p = r.prepared
            u_end, u_mean = self.filtered(r, eta)
            lawed_nl = [n for n in layout.laws if n not in lin]
            try:
                if lawed_nl:
                    rows_s = {**scalars, **{n: self.law_values(n, theta, u_mean) for n in lawed_nl}}
                    rows_o = {**scalars, **{n: self.law_values(n, theta, u_end) for n in lawed_nl}}
                    offset, basis = model.design_rows(p.time, p.displacement, p.velocity, rows_s, rows_o,
                                                      **self.design_options)
                else:
                    offset, basis = model.design(p.time, p.displacement, p.velocity, **scalars,
                                                 **self.design_options)
            except (ModelError, ZeroDivisionError, FloatingPointError):
                return None
            offset = np.array(np.broadcast_to(np.asarray(offset, dtype=float), p.time.shape))
            basis = np.asarray(basis, dtype=float).reshape(p.time.size, -1)
            columns = []
            for j, name in enumerate(model.linear):
                if name in layout.fixed:
                    offset = offset + basis[:, j] * layout.fixed[name]
                elif name in layout.laws:
                    law = layout.laws[name]
                    nl = {k: theta[f"{name}_{s}"] for k, (s, is_lin) in enumerate(zip(law.suffixes, law.linear,
                                                                                     strict=True)) if not is_lin}
                    w = law.weights(u_end, nl)
                    columns += [basis[:, j] * w[k] for k, is_lin in enumerate(law.linear) if is_lin]
                else:
                    columns.append(basis[:, j])
            cols = np.column_stack(columns) if columns else np.zeros((p.time.size, 0))
            offset, cols = p.smooth(offset, cols)
            out.append((offset, cols))
        return out

    def solve(self, theta: Mapping[str, float]):
        """Linear values and designs at ``theta``; (None, None) for a wall."""
        designs = self.designs(theta)
        if designs is None:
            return None, None
        m = len(self.lambda_names)
        normal, rhs = np.zeros((m, m)), np.zeros(m)
        for r, (offset, cols) in zip(self.records, designs, strict=True):
            p = r.prepared
            if not (np.all(np.isfinite(offset)) and np.all(np.isfinite(cols))):
                return None, None
            b, res = cols[p.used], p.load[p.used] - offset[p.used]
            normal += p.weight**2 * (b.T @ b)
            rhs += p.weight**2 * (b.T @ res)
        if m == 0:
            return np.zeros(0), designs
        scale = np.sqrt(np.diag(normal))
        scale[scale == 0] = 1.0
        lam_s, *_ = np.linalg.lstsq(normal / np.outer(scale, scale), rhs / scale, rcond=1e-13)
        lam = lam_s / scale
        try:
            self.check({**theta, **dict(zip(self.lambda_names, lam.tolist(), strict=True))})
        except ModelError:
            return None, None
        return lam, designs

    def residual(self, theta_vec: np.ndarray) -> np.ndarray:
        """Weighted residual (measured - model) over the masked samples of every record."""
        self.n_evaluations += 1
        theta = dict(zip(self.theta_names, (float(v) for v in theta_vec), strict=True))
        lam, designs = self.solve(theta)
        if lam is None:
            return np.full(self.n_residuals, 1e3)
        return self._residual_from(lam, designs)

    def _residual_from(self, lam: np.ndarray, designs) -> np.ndarray:
        parts = []
        for r, (offset, cols) in zip(self.records, designs, strict=True):
            p = r.prepared
            pred = offset[p.used] + cols[p.used] @ lam
            parts.append(p.weight * (p.load[p.used] - pred))
        return np.concatenate(parts)

    def predictions(self, theta: Mapping[str, float]) -> tuple[np.ndarray, list[np.ndarray]]:
        lam, designs = self.solve(theta)
        if lam is None:
            raise FitError("the fitted parameters give a non-finite or inadmissible model")
        return lam, [offset + cols @ lam for offset, cols in designs]


def _window(r: CommandRecord, n: int) -> CommandRecord:
    """The first ``n`` samples of a record (the start search's sketch)."""
    p = r.prepared
    if p.time.size <= n:
        return r
    stop = n if p.stop is None else min(n, p.stop)
    used = max(stop - p.first, 1)
    q = replace(p, time=p.time[:n], displacement=p.displacement[:n], velocity=p.velocity[:n], load=p.load[:n],
                stop=stop, weight=1.0 / (p.ptp * math.sqrt(used)))
    return CommandRecord(q, r.command[:n])


def _screened_start(problem: CommandProblem, layout: CommandLayout, names: list[str], v0: np.ndarray,
                    records: list[CommandRecord]) -> np.ndarray:
    """The start, or a point of the model's own start grid (its search transforms over shared
    parameters, e.g. Bouc-Wen's beta + gamma and gamma/(beta+gamma)) where the projected
    cost is lower: a constant fit of a varying test can end at a shape on a bound."""
    best, best_cost = v0, float(np.sum(problem.residual(v0) ** 2))
    x_scale = float(np.median([r.prepared.amplitude for r in records])) or 1.0
    specs = {p.name: p for p in layout.model_class.parameters}
    for transform in layout.model_class.search:
        if not all(n in layout.constant and n in names for n in transform.params):
            continue
        for u in transform.grid(transform.bounds(specs, x_scale)):
            trial = v0.copy()
            for n, value in zip(transform.params, transform.to_values(u, x_scale), strict=True):
                trial[names.index(n)] = value
            cost = float(np.sum(problem.residual(trial) ** 2))
            if cost < best_cost:
                best, best_cost = trial, cost
    return best


def _head(r: LoopRecord, n: int) -> LoopRecord:
    """The first ``n`` samples of a loop record."""
    if r.n_samples <= n:
        return r
    cut = {k: getattr(r, k)[:n] for k in ("time", "displacement", "load", "velocity", "current_trace")
           if getattr(r, k) is not None}
    return r.with_(**cut)


def _bounds(layout: CommandLayout, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = [], []
    for n in names:
        if n == "eta":
            lo.append(ETA_BOUNDS[0])
            hi.append(ETA_BOUNDS[1])
        elif n in layout.constant:
            spec = layout.model_class.spec(n)
            lo.append(spec.lower)
            hi.append(spec.upper)
        else:  # a law coefficient: the admissibility check is the wall
            lo.append(-np.inf)
            hi.append(np.inf)
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


def _scales(layout: CommandLayout, names: list[str], start: Mapping[str, float]) -> np.ndarray:
    span = max(abs(layout.command_range[1]), abs(layout.command_range[0]), 1e-12)
    out = []
    for n in names:
        if n == "eta":
            out.append(100.0)
            continue
        base = n.rsplit("_", 1)[0] if n not in layout.constant and n not in layout.model_class.parameter_names() \
            else n
        s = max(abs(start.get(n, 0.0)), abs(layout.model_class.spec(base).scale) * 1e-3)
        if n.endswith(("_I1", "_I2", "_I3")):
            s = max(abs(start.get(base + "_I0", s)), s) / span
        out.append(s)
    return np.array(out, dtype=float)


def _local(problem: CommandProblem, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray,
           max_nfev: int | None):
    from scipy.optimize import least_squares

    x0 = np.clip(x0, lo, hi)
    return least_squares(problem.residual, x0, bounds=(lo, hi), x_scale=scale, method="trf", jac="2-point",
                         diff_step=1e-6, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev)


def fit_command(records: RecordSet | Sequence[LoopRecord], model: str | None = None, *,
                shared: Sequence[str] | None = None, per_current: Sequence[str] | None = None,
                fixed: Mapping[str, float | None] | None = None, laws: Mapping[str, str] | None = None,
                command_filter: Any = "fit", velocity: str = "auto", burn_in: float = 0.75,
                smooth: str = "auto", moving_average: object = "auto", source: str | None = None,
                max_nfev: int | None = None, constant_fit: Any = None, checksum: str = "") -> FitResult:
    """Fit a model to records whose command varies within a record (and any constant ones).

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Loops; records with ``varying_command`` follow their command sample by sample,
        the others hold their current.
    model : str, optional
        Model name (default Bouc-Wen).
    shared, per_current, fixed
        As in :func:`mrid.fitting.fit_global`: the parameters held constant (the model's
        shared ones by default), those that vary with the command (a law each), those fixed
        (the model's gauge by default) [SI].
    laws : mapping of str to str, optional
        The law in the command of a parameter (``"poly1"`` by default for every parameter
        that varies, Spencer et al. 1997's linear laws; ``poly2``, ``poly3``, ``exp``).
    command_filter : "fit", "none" or float
        The first-order filter between command and model: fitted (default; its rate eta
        [1/s] is a free value), none, or a fixed rate [1/s].
    velocity, burn_in, smooth, moving_average
        As in :func:`mrid.fitting.fit_global`.
    source : str, optional
        Where the records came from.
    max_nfev : int, optional
        Cap on the polish's residual evaluations.
    constant_fit : callable
        The fit of constant parameters that gives the starts (:func:`mrid.fitting.fit_global`,
        handed in by it: this module sits below it).
    checksum : str
        The records' checksum stamped into the table.

    Returns
    -------
    FitResult
        Its table's rows are :data:`TABLE_ROWS` commands over the fitted range with every
        lawed parameter evaluated by its law, exactly (``laws``), and the filter's rate
        (``command_filter``).
    """
    if constant_fit is None:
        raise InputError("fit_command needs the constant fit (call mrid.fitting.fit_global)")
    started = _time.perf_counter()
    records = list(records)
    if not records:
        raise InputError("no records to fit")
    model = model or "bouc-wen"
    cls = get_model(model)
    layout = _layout(cls, records, shared=shared, per_current=per_current, fixed=fixed, laws=laws,
                     command_filter=command_filter)
    prepared, _ = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth,
                                  moving_average=moving_average)
    crecords = [CommandRecord(p, np.ascontiguousarray(r.command, dtype=float)) for p, r in zip(prepared, records,
                                                                                               strict=True)]
    # 1. every parameter constant, on the window the start search uses: the established fit
    #    (exact Jacobians) gives the laws' intercepts
    flat = []
    for r in records:
        head = _head(r, START_WINDOW)  # as a constant test, windowed by the random test's bandwidth
        flat.append(head.with_(varying_command=False, current=0.0,
                               frequency=head.frequency or velocity_bandwidth(head.time, head.displacement)))
    base = constant_fit(flat, model, shared=list(cls.parameter_names()), fixed=dict(layout.fixed), velocity=velocity,
                      burn_in=burn_in, smooth=smooth, moving_average=moving_average, n_starts=1)
    start = {n: float(base.values[n][0]) for n in cls.parameter_names()}
    x0 = {n: start[n] for n in layout.constant}
    for n, law in layout.laws.items():
        for k, s in enumerate(law.suffixes):
            x0[f"{n}_{s}"] = start[n] if k == 0 else (1.0 if law.form == "exp" and s == "Is" else 0.0)
    names = layout.theta_names
    lo, hi = _bounds(layout, names)
    scale = _scales(layout, names, x0)
    problem = CommandProblem(layout, crecords)
    # the sketch integrates at the reference tolerance: finite differences of a looser
    # integrator's output are noise (its error is not smooth in the parameters)
    sketch = CommandProblem(layout, [_window(r, START_WINDOW) for r in crecords])
    attempts = []
    v0 = np.array([x0[n] for n in names if n != "eta"] + ([ETA_START] if layout.fit_filter else []), dtype=float)
    v0 = _screened_start(sketch, layout, names, v0, crecords)
    best = _local(sketch, v0, lo, hi, scale, 40 * (len(names) + 1))
    attempts.append({"start": "intercepts of the constant fit", "cost": float(2 * best.cost),
                     "samples": sketch.n_residuals, "success": bool(best.success), "message": str(best.message)})
    if layout.fit_filter:  # a slower or faster filter from the sketch's optimum: another basin?
        k = names.index("eta")
        for factor in ETA_PROBES:
            probe = best.x.copy()
            probe[k] = np.clip(probe[k] * factor, lo[k], hi[k])
            cost = 0.5 * float(np.sum(sketch.residual(probe) ** 2))
            if cost < best.cost:
                res = _local(sketch, probe, lo, hi, scale, 40 * (len(names) + 1))
                attempts.append({"start": {"eta": float(probe[k])}, "cost": float(2 * res.cost),
                                 "samples": sketch.n_residuals, "success": bool(res.success),
                                 "message": str(res.message)})
                if res.cost < best.cost:
                    best = res
    res = _local(problem, best.x, lo, hi, scale, max_nfev)
    attempts.append({"start": "best of the starts", "cost": float(2 * res.cost), "samples": problem.n_residuals,
                     "success": bool(res.success), "message": str(res.message)})
    theta = dict(zip(names, (float(v) for v in res.x), strict=True))
    lam, preds = problem.predictions(theta)
    free = {**theta, **dict(zip(problem.lambda_names, lam.tolist(), strict=True))}
    fits = [RecordFit.from_arrays(r.prepared, pred) for r, pred in zip(crecords, preds, strict=True)]
    cov_names = names + problem.lambda_names
    cov = _covariance(problem, res, theta, lam)
    return _result(cls, layout, problem, free, cov_names, cov, fits, records, res, attempts,
                   _time.perf_counter() - started, checksum, source,
                   {"velocity": velocity, "burn_in": burn_in, "smooth": smooth,
                    "moving_average": str(moving_average), "command": "varying",
                    "command_filter": "fit" if layout.fit_filter else
                    ("none" if math.isinf(layout.eta) else layout.eta), "start_fit_nrmse": base.nrmse},
                   problem.n_evaluations + sketch.n_evaluations + base.n_evaluations)


def _covariance(problem: CommandProblem, res: Any, theta: Mapping[str, float], lam: np.ndarray) -> np.ndarray:
    """s^2 (J^T J)^-1 over (theta, lambda): the nonlinear columns by forward differences
    (lambda held), the linear ones exact."""
    names = problem.theta_names
    lam_d = dict(zip(problem.lambda_names, lam.tolist(), strict=True))
    _, designs = problem.solve(theta)
    r0 = problem._residual_from(lam, designs)
    cols = []
    for n in names:
        h = 1e-6 * max(abs(theta[n]), 1e-9)
        th = {**theta, n: theta[n] + h}
        d = problem.designs(th)
        if d is None:
            th = {**theta, n: theta[n] - h}
            d, h = problem.designs(th), -h
        cols.append((problem._residual_from(lam, d) - r0) / h if d is not None else np.zeros_like(r0))
    for k in range(lam.size):
        parts = []
        for r, (_, c) in zip(problem.records, designs, strict=True):
            parts.append(-r.prepared.weight * c[r.prepared.used, k])
        cols.append(np.concatenate(parts))
    del lam_d
    jac = np.column_stack(cols) if cols else np.zeros((r0.size, 0))
    dof = max(r0.size - jac.shape[1], 1)
    s2 = float(r0 @ r0) / dof
    colscale = np.linalg.norm(jac, axis=0)
    colscale[colscale == 0] = 1.0
    u, sv, vt = np.linalg.svd(jac / colscale, full_matrices=False)
    keep = sv > 1e-12 * sv.max() if sv.size else sv.astype(bool)
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    return s2 * inv / np.outer(colscale, colscale)


def _result(cls, layout: CommandLayout, problem: CommandProblem, free: dict[str, float], cov_names: list[str],
            cov: np.ndarray, fits: list[RecordFit], records: list[LoopRecord], res: Any, attempts: list,
            elapsed: float, checksum: str, source: str | None, options: dict, n_evaluations: int) -> FitResult:
    from ..tables import concrete_unit

    kind = records[0].kind
    lo, hi = layout.command_range
    rows = np.linspace(lo, hi, TABLE_ROWS)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    index = {n: k for k, n in enumerate(cov_names)}
    values, stderr = {}, {}
    for n in cls.parameter_names():
        if n in layout.fixed:
            values[n], stderr[n] = np.full(rows.size, layout.fixed[n]), np.full(rows.size, np.nan)
        elif n in layout.constant:
            values[n], stderr[n] = np.full(rows.size, free[n]), np.full(rows.size, sd[index[n]])
        else:
            law = layout.laws[n]
            coefs = [f"{n}_{s}" for s in law.suffixes]
            values[n] = problem.law_values(n, free, rows)
            grad = np.zeros((rows.size, len(cov_names)))
            for c in coefs:
                h = 1e-6 * max(abs(free[c]), 1e-9)
                up = problem.law_values(n, {**free, c: free[c] + h}, rows)
                grad[:, index[c]] = (up - values[n]) / h
            stderr[n] = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", grad, cov, grad), 0.0, None))
    laws = {n: {"form": law.form, "coefficients": {f"{n}_{s}": free[f"{n}_{s}"] for s in law.suffixes},
                "stderr": {f"{n}_{s}": float(sd[index[f"{n}_{s}"]]) for s in law.suffixes}}
            for n, law in layout.laws.items()}
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd) if cov.size else cov
    units = {p.name: concrete_unit(p.unit, kind) for p in cls.parameters}
    coef_units = {f"{n}_{s}": law.coefficient_unit(k, units[n]) for n, law in layout.laws.items()
                  for k, s in enumerate(law.suffixes)}
    eta_sd = float(sd[index["eta"]]) if "eta" in index else math.nan
    opts = {**options, "eta": free.get("eta", None if math.isinf(layout.eta) else layout.eta), "eta_stderr": eta_sd}
    warnings = []
    if not res.success:
        warnings.append(f"solver: {res.message}")
    for n, (a, b) in zip(problem.theta_names, zip(*_bounds(layout, problem.theta_names), strict=True),
                         strict=True):
        v = free[n]
        if (math.isfinite(a) and abs(v - a) <= 1e-6 * max(abs(a), 1.0)) or \
                (math.isfinite(b) and abs(v - b) <= 1e-6 * max(abs(b), 1.0)):
            warnings.append(f"{n} is at a bound of its search range")
    return FitResult(
        model=cls.name, kind=kind, currents=rows, values=values, stderr=stderr,
        slots=[(n, None) for n in cov_names], labels=list(cov_names), covariance=cov, correlation=corr,
        records=fits, fixed=dict(layout.fixed), shared=sorted(layout.constant), n_evaluations=n_evaluations,
        elapsed=elapsed, success=bool(res.success), message=str(res.message),
        solver={"method": "trf", "jac": "2-point (finite differences: no exact sensitivities for parameters "
                "that vary within a record)", "x_scale": "given"},
        options=opts, checksum=checksum, attempts=attempts, at_bounds=[], units=units,
        invariant_values=None, source=source, laws=laws, constraints={}, coefficient_units=coef_units,
        warnings=tuple(warnings))
