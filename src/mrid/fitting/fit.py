"""Global and per-record fits: trust-region least squares around the variable projection."""

from __future__ import annotations

import hashlib
import logging
import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import FitError, InputError
from ..loops import LoopRecord, RecordSet
from .jacobian import ProjectedJacobian, projected_jacobian
from .measurement_filter import parse_moving_average
from .nesting import ABOVE_RTOL, above_note, freed_parameters, simpler_options, start_from
from .problem import Layout, VarProProblem, prepare_records
from .result import FitResult, RecordFit
from .starts import Coordinates, candidate_starts, project_start
from .zeros import resolve as resolve_zeros

if TYPE_CHECKING:  # pragma: no cover
    from ..models.base import HysteresisModel

log = logging.getLogger("mrid.fit")

#: trust-region reflective settings passed to scipy.optimize.least_squares (visible and overridable)
DEFAULT_SOLVER: dict[str, Any] = {"method": "least_squares", "ftol": 1e-10, "xtol": 1e-10,
                                  "gtol": 1e-10, "max_nfev": None, "x_scale": "jac"}
#: evaluations allowed per search coordinate when ``max_nfev`` is None
NFEV_PER_PARAMETER = 100


def _checksum(records: Sequence[LoopRecord]) -> str:
    h = hashlib.sha256()
    for r in records:
        h.update(np.float64(r.current).tobytes())
        for a in (r.time, r.displacement, r.load):
            h.update(np.ascontiguousarray(a).tobytes())
    return "sha256:" + h.hexdigest()


#: samples per record a sketch keeps at least (fewer only if the record has fewer)
SKETCH_SAMPLES = 600
#: cycles of each periodic test (known frequency) the sketch keeps after the burn-in: the
#: loop repeats, so the searches find the basin on these and the polish uses every cycle
#: (issue 25: 100 Hz tests of 15-30 s hold 7-45 cycles; None keeps every cycle)
SKETCH_CYCLES: float | None = 4.0
#: relative cost change at which the sketch's searches stop when a polish follows
SKETCH_FTOL = 1e-7


def _search_problems(problem: VarProProblem, prepared, layout: Layout,
                     exact: bool = True) -> tuple[VarProProblem, VarProProblem]:
    """The problems the searches run on (issue 12): (full data, sketch).

    Both use the model's :attr:`~mrid.models.HysteresisModel.search_options` (Spencer:
    a looser integrator tolerance); every reported figure uses ``problem`` itself.  In
    the sketch, which the start grid and the multi-start searches run on, each record
    is decimated to what the model needs,
    :attr:`~mrid.models.HysteresisModel.sketch_samples_per_cycle` samples per
    excitation cycle (never below SKETCH_SAMPLES samples per record).  One search then
    polishes on the full data, unless the sketch kept every sample.  ``exact``: the
    searches use the exact Jacobian; finite differences need the reference tolerance
    (a step of ~1e-8 would difference the integrator's error at a looser one).
    """
    model = layout.model_class
    options = model.search_options if exact else {}
    full = VarProProblem(layout, prepared, options) if options else problem
    steps, stops = [], []
    for r in prepared:
        per_cycle = 1.0 / (r.frequency * float(np.mean(np.diff(r.time)))) if r.frequency else r.time.size
        # a periodic test repeats its loop: the sketch keeps SKETCH_CYCLES after the burn-in
        stop = r.first + int(math.ceil(SKETCH_CYCLES * per_cycle)) if r.frequency and SKETCH_CYCLES else None
        stop = None if stop is None or stop + per_cycle >= r.time.size else stop
        n = r.time.size if stop is None else stop
        steps.append(max(1, min(n // SKETCH_SAMPLES, int(per_cycle // model.sketch_samples_per_cycle))))
        stops.append(stop)
    if max(steps) == 1 and all(s is None for s in stops):
        return full, full
    return full, VarProProblem(layout, [r.decimated(k, s) for r, k, s in zip(prepared, steps, stops, strict=True)],
                               options)


def _warm_starts(seed_name: str, model_class: type[HysteresisModel], prepared, currents: np.ndarray,
                 solver: Mapping[str, Any], zero_tests: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Start sets from a quick fit of the model's warm-start model to the same loops.

    The warm-start model (``model_class.warm_start_model``) is fitted on the decimated
    sketch from its best grid point with a small budget; ``model_class.warm_starts``
    maps its values (name -> one value per current) to start sets.
    """
    from ..models import get_model

    layout = Layout.build(get_model(seed_name), currents.size, None, None, record_zeros=zero_tests)
    _, sketch = _search_problems(VarProProblem(layout, prepared), prepared, layout)
    coords = Coordinates(layout, sketch.theta_slots, sketch.records)
    grid = candidate_starts(coords, sketch.records)
    costs = sketch.costs([coords.to_values(u) for u in grid])  # the grid in one pass where the model can
    _, u = _local_fit(sketch, coords, grid[int(np.nanargmin(costs))], {**solver, "max_nfev": 100})
    theta = coords.to_values(u)
    lam, _ = sketch.solve(theta)
    return model_class.warm_starts(layout.values_per_group(theta, lam))


def _slots_json(values: Mapping[tuple[str, int | None], float], currents: np.ndarray) -> dict[str, float]:
    """Slot values keyed ``name`` (shared) or ``name@<current>A``, JSON-safe."""
    return {(n if g is None else f"{n}@{currents[g]:g}A"): float(v) for (n, g), v in values.items()}


@dataclass
class _Value:
    value: float


@dataclass
class SearchOutcome:
    """What one local search returns (the fields of lmfit's result that mrid reads)."""

    success: bool
    message: str
    params: dict[str, _Value]
    nfev: int
    #: the search stopped at an optimum found before (``stop_at``)
    reached_known: bool = False


class _Stop(Exception):
    def __init__(self, u: np.ndarray, message: str, reached: bool):
        super().__init__(message)
        self.u, self.message, self.reached = u, message, reached


def _local_fit(problem: VarProProblem, coords: Coordinates, u0: np.ndarray, solver: Mapping[str, Any],
               stop_at: float | None = None, stop_rtol: float = 1e-6):
    """One trust-region reflective search (scipy.optimize.least_squares) from u0: (outcome, u).

    ``solver`` holds scipy's options (``DEFAULT_SOLVER``); ``max_nfev`` counts every
    residual evaluation, finite differences included (as lmfit counts them).  Another
    ``method`` goes to ``lmfit.minimize``.  ``stop_at``: the cost of an optimum already
    found; the search ends at the first point whose cost lies within ``stop_rtol`` of it
    on either side (the same optimum, or one as good), and ``outcome.reached_known``
    then is True.  A search whose cost steps past it on the way to a lower optimum goes
    on (it was stopped there until a fit with shared alpha showed it).
    """
    if not coords.names:
        return None, np.zeros(0)
    kws = {k: v for k, v in solver.items() if k != "method"}
    if kws.get("max_nfev") is None:
        kws["max_nfev"] = NFEV_PER_PARAMETER * (len(coords.names) + 1)
    # issue 12: the exact variable-projection Jacobian from the model's sensitivities
    # (mrid.fitting.jacobian): solver={"jac": "auto"} (default) uses it where it pays,
    # "exact" always, "2-point"/"3-point" never (finite differences)
    jac = projected_jacobian(problem, coords, kws.pop("jac", "auto"))
    if solver.get("method", "least_squares") != "least_squares":
        return _lmfit_fit(problem, coords, u0, solver, kws, jac)
    from scipy.optimize import least_squares  # not lmfit: it imports scipy.stats and matplotlib

    lo, hi = (np.array(b, dtype=float) for b in zip(*coords.bounds, strict=True))
    budget, nfev = kws.pop("max_nfev"), [0]

    def residual(u):
        nfev[0] += 1
        if nfev[0] > budget:
            raise _Stop(u, f"Fit aborted: number of function evaluations > {budget}", False)
        r = problem.residual(coords.to_values(u))
        if stop_at is not None and abs(float(r @ r) - stop_at) <= stop_rtol * stop_at:
            raise _Stop(u, "stopped at an optimum found before", True)
        return r

    jac_arg = "2-point" if jac is None else jac
    try:
        ret = least_squares(residual, np.clip(u0, lo, hi), jac=jac_arg, bounds=(lo, hi),
                            max_nfev=2 * budget, **kws)
        u, ok, msg, reached = ret.x, bool(ret.success), str(ret.message), False
    except _Stop as stop:
        u, ok, msg, reached = np.array(stop.u, dtype=float), False, stop.message, stop.reached
    params = {n: _Value(float(x)) for n, x in zip(coords.names, u, strict=True)}
    return SearchOutcome(ok, msg, params, nfev[0], reached), u


#: polish by Gauss-Newton steps (:mod:`mrid.fitting.polish`); False: by the trust-region
#: search, after a sketch only (mrid before issue 25; benchmarks/bench_targets.py's reference)
GAUSS_NEWTON_POLISH = True
#: the noise floor of the polish with the model's looser search options (Spencer's
#: integrator at 1e-6): their error leaves the cost and the Jacobian noisy at about 1e-8
#: of the cost (on the UTFSM tests the Gauss-Newton decrease predicted at fresh Jacobians
#: stalls at 1-4e-8 and is not delivered); a step that predicts less than this and does
#: not deliver it ends the polish (mrid.fitting.polish)
POLISH_NOISE_RTOL = 1e-7


def _polish(problem: VarProProblem, coords: Coordinates, u0: np.ndarray, solver: Mapping[str, Any]):
    """The last search, on every sample, from the sketch's best point: (outcome, u).

    With the exact Jacobian and scipy's search, Gauss-Newton steps that reuse the
    Jacobian and end with a certificate (:func:`mrid.fitting.polish.gauss_newton_polish`,
    ``ftol`` as the search's); a trust-region search (:func:`_local_fit`) from where it
    stopped when it cannot certify, and for every other setting.
    """
    jac = projected_jacobian(problem, coords, solver.get("jac", "auto")) if coords.names else None
    if (not GAUSS_NEWTON_POLISH or not isinstance(jac, ProjectedJacobian)
            or solver.get("method", "least_squares") != "least_squares"):
        return _local_fit(problem, coords, u0, solver)
    from .polish import gauss_newton_polish

    lo, hi = (np.array(b, dtype=float) for b in zip(*coords.bounds, strict=True))
    budget = solver.get("max_nfev") or NFEV_PER_PARAMETER * (len(coords.names) + 1)
    out = gauss_newton_polish(lambda u: problem.residual(coords.to_values(u)), jac, u0, lo, hi,
                              ftol=float(solver.get("ftol", DEFAULT_SOLVER["ftol"])), max_residuals=budget,
                              noise_rtol=POLISH_NOISE_RTOL if problem.design_options else 0.0)
    log.debug("polish: %s (%d residuals, %d Jacobians)", out.message, out.n_residuals, out.n_jacobians)
    if not out.certified:
        return _local_fit(problem, coords, out.u, solver)
    params = {n: _Value(float(x)) for n, x in zip(coords.names, out.u, strict=True)}
    return SearchOutcome(True, out.message, params, out.n_residuals), out.u


def _lmfit_fit(problem, coords, u0, solver, kws, jac):
    """The search by ``lmfit.minimize`` with another ``method`` (e.g. ``"leastsq"``)."""
    import lmfit

    params = lmfit.Parameters()
    for name, x, (lo, hi) in zip(coords.names, u0, coords.bounds, strict=True):
        params.add(name, value=float(np.clip(x, lo, hi)), min=lo, max=hi)

    def residual(p):
        return problem.residual(coords.to_values(np.array([p[n].value for n in coords.names])))

    kws.pop("x_scale", None)  # least_squares' own option (DEFAULT_SOLVER); other methods reject it
    if isinstance(jac, str):
        kws["jac"] = jac
    elif jac is not None:
        kws["Dfun"] = lambda p: jac(np.array([p[n].value for n in coords.names]))
    # an exact Jacobian makes J^T J of an unidentified direction (a freed gauge) exactly
    # singular; lmfit's uncertainty estimate then takes sqrt of a negative number
    with np.errstate(invalid="ignore"):
        result = lmfit.minimize(residual, params, method=solver["method"], **kws)
    result.reached_known = False
    return result, np.array([result.params[n].value for n in coords.names])


def _attempt(start: Any, cost: float, samples: int, res: Any) -> dict[str, Any]:
    return {"start": start, "cost": cost, "samples": samples,
            "success": bool(res.success) if res is not None else True,
            "message": str(res.message) if res is not None else "linear model"}


#: relative cost difference within which two starts have found the same optimum
CONFIRM_RTOL = 1e-6
#: the same for searches on a sketch that a polish on every sample follows: they need only
#: find the basin.  Spencer with a shape per current ends its searches from different starts
#: within 1.2e-5 of each other on the UTFSM sketch (a flat valley of beta and gamma), and the
#: polish then moves the cost by 3 %: confirming to 1e-6 there cost two more full searches.
BASIN_RTOL = 1e-4


def _multi_start(sketch: VarProProblem, coords: Coordinates, grid: list[np.ndarray], n_starts: int,
                 solver: Mapping[str, Any], currents: np.ndarray, model: str, say: Callable[[str], None],
                 rtol: float = CONFIRM_RTOL, also: Sequence[np.ndarray] = ()):
    """Local searches from the best ``n_starts`` grid points; (cost, u, lmfit result, attempts) of the best.

    ``also``: starts searched after the grid's in any case (a nested fit's special case),
    each until it reaches the best optimum so far or a lower one.

    Stops when two starts agree on the optimum (further starts add nothing); a later
    start ends as soon as its cost comes within ``rtol`` of the best one's (it has
    found the same optimum: converging there again would only repeat the first search).
    """
    costs = sketch.costs([coords.to_values(u) for u in grid])
    order = np.argsort(costs)
    chosen = [grid[k] for k in order[: max(1, n_starts)] if np.isfinite(costs[k])]
    if not chosen and not also:
        raise FitError(f"model {model!r}: the model output is not finite at any start")
    best = None
    attempts = []
    for k, u0 in enumerate(chosen):
        say(f"local search {k + 1}/{len(chosen)}")
        stop = None if best is None else best[0]
        res, u = _local_fit(sketch, coords, u0, solver, stop_at=stop, stop_rtol=rtol)
        cost = sketch.cost(coords.to_values(u))
        attempts.append(_attempt(_slots_json(coords.to_values(u0), currents), cost, sketch.n_residuals, res))
        if res is not None and res.reached_known:
            attempts[-1]["message"] = f"stopped: at the best start's optimum (cost within {rtol:g})"
            break
        confirmed = best is not None and np.isfinite(cost) and abs(best[0] - cost) <= rtol * min(best[0], cost)
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, u, res)
        if confirmed:
            break
    for u0 in also:
        say("local search from the fit with fewer values")
        res, u = _local_fit(sketch, coords, u0, solver, stop_at=None if best is None else best[0], stop_rtol=rtol)
        cost = sketch.cost(coords.to_values(u))
        attempts.append(_attempt(_slots_json(coords.to_values(u0), currents), cost, sketch.n_residuals, res))
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, u, res)
    if best is None:
        msgs = "; ".join(a["message"] for a in attempts)
        raise FitError(f"model {model!r}: the fit did not converge ({msgs})")
    return (*best, attempts)


def fit_global(records: RecordSet | Sequence[LoopRecord], model: str | None = None, *,
               shared: Sequence[str] | None = None, fixed: Mapping[str, float | None] | None = None,
               per_current: Sequence[str] | None = None, constraints: Mapping[str, str] | None = None,
               laws: Mapping[str, str] | None = None, per_record: str | Sequence[str] | None = "auto",
               velocity: str = "auto", burn_in: float = 0.75, smooth: str = "auto",
               moving_average: object = "auto", samples_per_cycle: int | None = None, n_starts: int = 3,
               starts: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
               solver: Mapping[str, Any] | None = None,
               progress: Callable[[str], None] | None = None, form: str | None = None,
               command_filter: Any = "fit") -> FitResult:
    """Fit one model to loops at several currents at once (the seed's identification).

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Measured loops; several records may share a current.
    model : str, optional
        Model name (:func:`mrid.models.get_model`); None fits
        :data:`mrid.models.DEFAULT_MODEL` (``"bouc-wen"``, the seed's).
    shared : sequence of str, optional
        Parameters with one value for all currents; default: those the model declares
        as not varying with current (Bouc-Wen: A, beta, gamma, n).  The others get one
        value per current.
    fixed : mapping, optional
        Parameters held at a value [SI].  The model's gauge
        (:attr:`~mrid.models.HysteresisModel.gauge`; Bouc-Wen: ``A = 1`` and ``n = 2``)
        is fixed by default; pass ``{"A": None}`` to free one (A is then unidentifiable).
        ``{"f0": 0.0}`` gives the seed's Eq. 2 exactly (no load offset).
    per_current : sequence of str, optional
        Parameters fitted per current although the model shares them (``["f0"]``).
    constraints, laws : mapping of str to str, optional
        Ties of nonlinear parameters to expressions of others in lmfit's ``expr``
        language (``{"gamma": "beta"}``), and laws in current fitted inside the fit
        (``{"alpha": "poly2"}``, forms :data:`mrid.current_laws.FIT_LAWS`; the
        coefficients are fitted, the table evaluates the law exactly); both start from
        the unconstrained fit, projected in the model's search coordinates.  None
        applies the model's ``default_constraints`` / ``default_laws``, ``{}`` none
        (docs/fitting.md).
    per_record : str or sequence of str, optional
        Zeros fitted per record (:mod:`mrid.fitting.zeros`): ``"f0"``, a load zero per
        record (one linear column each, inside the variable projection; the model's load
        offset is then held at 0), and ``"x0"``, a displacement zero (a constant load for
        a model with a stiffness, nothing for one without: see docs/fitting.md, "Zeros
        per record"); ``"f0,x0"`` or a list for both; None or ``"none"`` for none;
        ``"auto"``: the default of :func:`mrid.fitting.zeros.default_per_record`.
    velocity : {"auto", "measured", "savgol"}
        Velocity used by the model: measured when present (``auto``), else a
        Savitzky-Golay derivative of the displacement.
    burn_in : float
        Cycles of travel at the start of each record left out of the residual while
        the model's internal state forgets its initial value [cycles].
    smooth : {"auto", "never", "always"}
        Savitzky-Golay smoothing of the displacement driving the model; ``auto``
        smooths quantised encoder signals only.
    moving_average : "auto", None or a width
        The moving average the rig applied to the loops (displacement and load
        alike); the model's output goes through it too before it meets the data
        (:mod:`mrid.fitting.measurement_filter`).  ``"auto"`` reads each record's
        ``metadata["moving_average"]`` (the bundled UTFSM tests carry theirs); a width
        (``"0.1cycle"``, ``"25ms"``, seconds) applies to every record; None to none.
        The fitted model is the device, unfiltered.
    samples_per_cycle : int, optional
        Decimate records to about this many samples per cycle before fitting (for
        slow models on oversampled, filtered data); None keeps every sample.
    n_starts : int
        Local trust-region searches started from the best points of the start grid.
    starts : mapping or list of mappings, optional
        Starting values of nonlinear parameters overriding the model defaults [SI]:
        name -> scalar or one value per current; a list gives several start sets.
        A model with a warm-start model (Spencer: Bouc-Wen) starts by default from a
        quick fit of that model (:meth:`~mrid.models.HysteresisModel.warm_starts`).
    solver : mapping, optional
        Options for ``lmfit.minimize`` / ``scipy.optimize.least_squares``
        (defaults: :data:`DEFAULT_SOLVER`).
    progress : callable, optional
        Called with a short message at each stage (the CLI shows it on stderr).
    form : str, optional
        A published form by name: ``"spencer1997"`` is Spencer et al. (1997)'s model
        (``model="spencer"``; alpha, c0, c1 linear in the command, the rest shared; with a
        varying command also the filter rate eta), the 14 parameters of their Table 1.
    command_filter : "fit", "none" or float
        For records whose command varies (:attr:`~mrid.loops.LoopRecord.varying_command`):
        the first-order filter between command and model fitted (default: on Spencer's
        synthetic damper a fit without it misses the force by 17 % of its range), none,
        or a fixed rate eta [1/s].  Such records are fitted by
        :func:`mrid.fitting.varying.fit_command` (laws in the command, sample by sample).

    Returns
    -------
    FitResult
        Parameters with standard errors, per-record quality, the parameter table.

    Raises
    ------
    FitError
        When no start converges to finite residuals.
    """
    from threadpoolctl import threadpool_limits

    model, shared, laws = _form(form, model, shared, laws)
    if any(getattr(r, "varying_command", False) for r in records):
        from .varying import fit_command

        if constraints or starts or samples_per_cycle:
            raise InputError("a fit of varying-command records takes no constraints, starts or samples_per_cycle yet")
        with threadpool_limits(limits=1, user_api="blas"):
            return fit_command(records, model, shared=shared, per_current=per_current, fixed=fixed, laws=laws,
                               command_filter=command_filter, velocity=velocity, burn_in=burn_in, smooth=smooth,
                               moving_average=moving_average,
                               source=getattr(records, "metadata", {}).get("source"), constant_fit=fit_global,
                               checksum=_checksum(records))
    # the fit's matrices are tall and thin (samples x a few parameters): threaded BLAS
    # only adds synchronisation, and on a loaded 2-core machine made fits 3x slower
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit_global(records, model, shared=shared, fixed=fixed, per_current=per_current,
                           constraints=constraints, laws=laws, per_record=per_record,
                           velocity=velocity, burn_in=burn_in,
                           smooth=smooth, moving_average=moving_average,
                           samples_per_cycle=samples_per_cycle, n_starts=n_starts,
                           starts=starts, solver=solver, progress=progress)


#: published forms by name: (model, shared parameters, laws in the command)
FORMS = {"spencer1997": ("spencer", ("k0", "k1", "x0", "A", "beta", "gamma", "n"),
                         {"alpha": "poly1", "c0": "poly1", "c1": "poly1"})}


def _form(form: str | None, model: str | None, shared, laws):
    """(model, shared, laws) of a named published form; the arguments unchanged without one."""
    if form is None:
        return model, shared, laws
    if form not in FORMS:
        raise InputError(f"unknown form {form!r} (expected one of {', '.join(FORMS)})")
    name, form_shared, form_laws = FORMS[form]
    if model not in (None, name) or shared is not None or laws:
        raise InputError(f"form {form!r} sets the model ({name}), its sharing and its laws: give none of them")
    return name, list(form_shared), dict(form_laws)


def _fit_global(records, model, *, shared, fixed, per_current, constraints, laws, per_record, velocity, burn_in,
                smooth, moving_average, samples_per_cycle, n_starts, starts, solver, progress) -> FitResult:
    from ..models import DEFAULT_MODEL, get_model

    t0 = _time.perf_counter()
    model = DEFAULT_MODEL if model is None else model
    model_class = get_model(model)
    if n_starts < 1:
        raise InputError(f"n_starts must be at least 1, got {n_starts}")
    if not isinstance(records, RecordSet):
        records = RecordSet(list(records))
    solver_opts = {**DEFAULT_SOLVER, **(solver or {})}
    prepared, currents = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth,
                                          moving_average=moving_average, samples_per_cycle=samples_per_cycle)
    constraints, laws = _apply_defaults(model_class, constraints, laws, fixed, currents.size)
    load_zeros, notes = resolve_zeros(model_class, per_record, records)
    zero_tests = [r.test for r in prepared] if load_zeros else []
    layout = Layout.build(model_class, currents.size, shared, fixed, per_current=per_current,
                          constraints=constraints, laws=laws, currents=currents, record_zeros=zero_tests)
    _check_starts(starts, layout)
    problem = VarProProblem(layout, prepared)
    coords = Coordinates(layout, problem.theta_slots, prepared, currents)
    say = progress or (lambda msg: None)
    freed = freed_parameters(layout)
    if freed:  # the special case with those shared: this fit starts from it and never ends above it
        say(f"start from the fit with {', '.join(freed)} shared")
        parent = fit_global(records, model, fixed=fixed, constraints=constraints, per_record=per_record,
                            velocity=velocity, burn_in=burn_in, smooth=smooth, moving_average=moving_average,
                            samples_per_cycle=samples_per_cycle, n_starts=n_starts, solver=solver,
                            **simpler_options(layout, freed, shared, per_current, laws))
        nested = [candidate_starts(coords, prepared, start_from(parent, layout))[0]]
    else:
        nested = []
    if (layout.ties or layout.laws) and starts is None:
        say("start from the unconstrained fit")
        direct, reference = _unconstrained_starts(records, model, layout, shared=shared, fixed=fixed,
                                                  per_current=per_current, per_record=zero_tests and ["f0"],
                                                  velocity=velocity, burn_in=burn_in,
                                                  smooth=smooth, moving_average=moving_average,
                                                  samples_per_cycle=samples_per_cycle,
                                                  n_starts=n_starts, solver=solver)
        untied_laws = None
        if layout.laws:  # the same ties with the lawed parameters per current: the laws' first start
            plain = Layout.build(model_class, currents.size, shared, fixed, constraints=constraints, laws={},
                                 per_current=sorted(set(per_current or ()) | set(layout.laws)), currents=currents,
                                 record_zeros=zero_tests)
            untied_laws = Coordinates(plain, plain.theta_slots(), prepared, currents)
        starts = [_projected_start(coords, prepared, direct, reference, untied_laws), {}]

    # coarse grid, then local trust-region searches from the best distinct points
    seed_name = model_class.warm_start_model(set(layout.nonlinear)) if starts is None else None
    if seed_name is not None:
        say(f"warm start from a {seed_name} fit")
        starts = _warm_starts(seed_name, model_class, prepared, currents, solver_opts, zero_tests)
    grid = candidate_starts(coords, prepared, starts)
    if starts is not None and len(grid) < n_starts:  # more searches asked than given starts: the model's grid too
        grid += candidate_starts(coords, prepared)
    say(f"start grid: {len(grid)} points")
    # the start grid and the multi-start searches run on a decimated path (z depends only
    # on the path, so it is a faithful sketch); one search then polishes on the full data
    exact = isinstance(projected_jacobian(problem, coords, solver_opts.get("jac", "auto")), ProjectedJacobian)
    full, sketch = _search_problems(problem, prepared, layout, exact)
    # searches that a polish follows need only find the basin: the polish moves the
    # last digits anyway (to the full data's optimum)
    # with the exact Jacobian a Gauss-Newton polish follows even when the sketch kept every
    # sample (100 Hz tests): the searches then also need only find the basin (issue 25)
    polish = sketch is not full or (GAUSS_NEWTON_POLISH and exact
                                    and solver_opts.get("method", "least_squares") == "least_squares")
    rough = {**solver_opts, "ftol": max(solver_opts["ftol"], SKETCH_FTOL)} if polish else solver_opts
    cost, u, res, attempts = _multi_start(sketch, coords, grid, n_starts, rough, currents, model, say,
                                          BASIN_RTOL if polish else CONFIRM_RTOL, nested)
    if polish:
        say("polishing on the full data")
        res, u = _polish(full, coords, u, solver_opts)
        attempts.append(_attempt("best of the above", full.cost(coords.to_values(u)), full.n_residuals, res))
    for searched in {id(p): p for p in (full, sketch) if p is not problem}.values():
        problem.n_evaluations += searched.n_evaluations
    if nested:
        u, res = _not_above(problem, coords, u, res, nested[0], freed, notes)
    if res is not None and not res.success:
        raise FitError(f"model {model!r}: the fit did not converge: {res.message} "
                       f"(after {problem.n_evaluations} evaluations; raise the budget: solver={{'max_nfev': N}}, "
                       "mrid fit --max-nfev N; or check that the model suits the data)")
    theta = coords.to_values(u)
    try:
        lam, preds = problem.predictions(theta)
    except FloatingPointError:
        raise FitError(f"model {model!r}: the model output is not finite at the fit's end point "
                       "(every start hit the edge of the admissible parameters)") from None
    elapsed = _time.perf_counter() - t0
    say(f"done in {elapsed:.2f} s")
    record_fits = [RecordFit.from_arrays(r, p) for r, p in zip(prepared, preds, strict=True)]
    return FitResult.build(
        model=model, layout=layout, problem=problem, currents=currents, theta=theta, lam=lam,
        records=record_fits, kind=records.kind, lmfit_result=res, attempts=attempts,
        elapsed=elapsed, solver={k: v for k, v in solver_opts.items()},
        options={"velocity": velocity, "burn_in": burn_in, "smooth": smooth,
                 "moving_average": moving_average if isinstance(moving_average, str) or moving_average is None
                 else str(parse_moving_average(moving_average)),
                 "samples_per_cycle": samples_per_cycle, "n_starts": n_starts,
                 "per_record": ["f0"] if zero_tests else [],
                 "shared": sorted(layout.shared), "fixed": layout.fixed,
                 "constraints": {n: t.expr for n, t in layout.ties.items()},
                 "laws": {n: law.form for n, law in layout.laws.items()}},
        checksum=_checksum(records), coords=coords, source=records.metadata.get("source"),
        command_unit=records.command_unit, notes=notes)


def _check_starts(starts: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None, layout: Layout) -> None:
    """Every name of a given start is a searched value of this fit (a typo is not ignored)."""
    searched = {n for n, _ in layout.theta_slots()}
    for given in [starts] if starts is None or isinstance(starts, Mapping) else starts:
        for name in given or {}:
            if name in searched:
                continue
            why = ("is solved by linear least squares and needs no start" if name in layout.model_class.linear else
                   "is fixed" if name in layout.fixed else "is tied to others" if name in layout.ties else
                   "has a law in current (start its coefficients)" if name in layout.laws else
                   f"is not a parameter of model {layout.model_class.name!r}")
            raise InputError(f"start: {name!r} {why} (searched: {', '.join(sorted(searched)) or 'none'})")


def _not_above(problem: VarProProblem, coords: Coordinates, u: np.ndarray, res: Any, special: np.ndarray,
               freed: Sequence[str], notes: list[str]) -> tuple[np.ndarray, Any]:
    """(u, search outcome), or the special case's point ``special`` with a note in ``notes``
    when the search ended above it (a nested fit never ends above its special case)."""
    cost, special_cost = problem.cost(coords.to_values(u)), problem.cost(coords.to_values(special))
    if not cost > special_cost * (1.0 + ABOVE_RTOL):
        return u, res
    notes.append(above_note(freed, cost, special_cost))
    params = {n: _Value(float(x)) for n, x in zip(coords.names, special, strict=True)}
    return special, SearchOutcome(True, "kept the optimum of the fit with fewer values (it was lower)", params, 0)


def _apply_defaults(model_class: type[HysteresisModel], constraints: Mapping[str, str] | None,
                    laws: Mapping[str, str] | None,
                    fixed: Mapping[str, Any] | None, n_currents: int) -> tuple[dict[str, str], dict[str, str]]:
    """The caller's ties and laws, or (None) the model's defaults that can apply to this fit.

    A default is dropped when the user fixed a parameter it names, and a default law
    when the fit has no more currents than the law has coefficients (it would
    constrain nothing, or could not be fitted); given ties and laws are kept as given.
    """
    import re

    from ..current_laws import LawForm

    held = {k for k, v in (fixed or {}).items() if v is not None}
    if constraints is None:
        constraints = {n: e for n, e in model_class.default_constraints.items()
                       if not ({n} | set(re.findall(r"[A-Za-z_]\w*", e))) & held}
    if laws is None:
        laws = {n: f for n, f in model_class.default_laws.items()
                if n not in held and len(LawForm(f).suffixes) < n_currents}
    return dict(constraints), dict(laws)


def _unconstrained_starts(records: RecordSet, model: str, layout: Layout, *, shared, fixed, per_current,
                          **options: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The same fit without ties and laws, for a tied or lawed fit's start: (direct start, its values).

    Lawed parameters (and the other parameters of a search transform that holds
    one, so that the model's search coordinates still apply) are fitted per current.
    The direct start takes the values as they are, each law's coefficients from a
    least-squares fit of the law to the per-current values; the values (name -> one
    per current group [SI]) let :func:`_projected_start` improve on it.
    """
    free = set(layout.laws)
    for tr in layout.model_class.search:
        if free & set(tr.params):
            free |= set(tr.params)
    pre = fit_global(records, model, shared=shared, fixed=fixed, constraints={}, laws={},
                     per_current=sorted(set(per_current or ()) | free), **options)
    out: dict[str, Any] = {n: v for n, v in pre.values.items() if n not in layout.fixed}
    for n, law in layout.laws.items():
        for c, v in zip(layout.law_coefficients[n], law.start(pre.currents, pre.values[n]), strict=True):
            out[c] = v
    direct = {n: (v[0] if n in layout.shared else v) if isinstance(v, np.ndarray) else v for n, v in out.items()}
    return direct, {n: np.asarray(v, dtype=float) for n, v in pre.values.items()}


def _projected_start(coords: Coordinates, prepared, direct: Mapping[str, Any], reference: Mapping[str, np.ndarray],
                     untied_laws: Coordinates | None) -> dict[str, Any]:
    """The tied or lawed fit's start: the point of its parameters closest to the unconstrained
    fit in the model's search coordinates (:func:`mrid.fitting.starts.project_start`).

    Two starts of that search: the direct one (values as they are, laws fitted to the raw
    values), and, when there are laws, the laws fitted to the per-current values of the
    same ties without laws (``untied_laws``: its coordinates), themselves projected first.
    Taking the unconstrained values as they are broke the UTFSM thesis form (beta = gamma,
    gamma by an exp law): the free fit had beta = -0.999 gamma at 0 A (gamma 3.7e10, beta +
    gamma 3.7e7), so ``beta = gamma`` made beta + gamma 2000 times too large (a yield
    displacement of 4 um, where z saturates at once): the start's NRMSE was 28 %, and the
    fit could end there (27 % against the free fit's 4 %).
    """
    layout = coords.layout
    starts = [candidate_starts(coords, prepared, dict(direct))[0]]
    if untied_laws is not None:
        u = project_start(untied_laws, reference, candidate_starts(untied_laws, prepared, dict(direct))[:1])
        theta = untied_laws.to_values(u)
        per_group = [untied_laws.layout.nonlinear_for_group(theta, g) for g in range(layout.n_groups)]
        staged = {**direct, **_overrides(theta, layout.n_groups)}
        for name, law in layout.laws.items():
            if name in per_group[0]:  # not a linear parameter's law (its coefficients are solved exactly)
                values = np.array([p[name] for p in per_group])
                staged.update(zip(layout.law_coefficients[name], law.start(layout.currents, values), strict=True))
        starts.append(candidate_starts(coords, prepared, staged)[0])
    return _overrides(coords.to_values(project_start(coords, reference, starts)), layout.n_groups)


def _overrides(values: Mapping[tuple[str, int | None], float], n_groups: int) -> dict[str, Any]:
    """Start overrides (name -> scalar, or one value per current group) from slot values."""
    out: dict[str, Any] = {}
    for (name, g), v in values.items():
        if g is None:
            out[name] = v
        else:
            out.setdefault(name, np.zeros(n_groups))[g] = v
    return out


def fit_records(records: RecordSet | Sequence[LoopRecord], model: str | None = None,
                **options: Any) -> list[FitResult]:
    """Fit every record on its own (all parameters per record); options as :func:`fit_global`."""
    if not isinstance(records, RecordSet):
        records = RecordSet(list(records))
    return [fit_global(RecordSet([r], records.metadata), model, **options) for r in records]
