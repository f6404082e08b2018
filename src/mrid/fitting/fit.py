"""Global and per-record fits: trust-region least squares around the variable projection."""

from __future__ import annotations

import hashlib
import logging
import time as _time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..exceptions import FitError, InputError
from ..loops import LoopRecord, RecordSet
from .jacobian import projected_jacobian
from .problem import Layout, VarProProblem, prepare_records
from .result import FitResult, RecordFit
from .starts import Coordinates, candidate_starts

log = logging.getLogger("mrid.fit")

#: trust-region reflective settings passed to scipy through lmfit (visible and overridable)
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


#: samples per record kept for the start grid and the multi-start searches
SKETCH_SAMPLES = 600
#: ... but never fewer than this many per excitation cycle
SKETCH_PER_CYCLE = 50


def _sketch(problem: VarProProblem, prepared, layout: Layout) -> VarProProblem:
    """The same problem on decimated paths: about SKETCH_SAMPLES samples per record, but
    never fewer than SKETCH_PER_CYCLE per excitation cycle."""
    # issue 12: a model whose cost is set by its own time scales (an adaptive integrator,
    # e.g. Spencer) gains nothing from a sketch; it would only add a polishing search
    if not layout.model_class.decimation_pays:
        return problem
    steps = []
    for r in prepared:
        per_cycle = 1.0 / (r.frequency * float(np.mean(np.diff(r.time)))) if r.frequency else r.time.size
        steps.append(max(1, min(r.time.size // SKETCH_SAMPLES, int(per_cycle // SKETCH_PER_CYCLE))))
    if max(steps) == 1:
        return problem
    return VarProProblem(layout, [r.decimated(k) for r, k in zip(prepared, steps, strict=True)])


def _warm_starts(seed_name: str, model_class: type, prepared, currents: np.ndarray,
                 solver: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Start sets from a quick fit of the model's warm-start model to the same loops.

    The warm-start model (``model_class.warm_start_model``) is fitted on the decimated
    sketch from its best grid point with a small budget; ``model_class.warm_starts``
    maps its values (name -> one value per current) to start sets.
    """
    from ..models import get_model

    layout = Layout.build(get_model(seed_name), currents.size, None, None)
    sketch = _sketch(VarProProblem(layout, prepared), prepared, layout)
    coords = Coordinates(layout, sketch.theta_slots, sketch.records)
    grid = candidate_starts(coords, sketch.records)
    costs = [sketch.cost(coords.to_values(u)) for u in grid]
    _, u = _local_fit(sketch, coords, grid[int(np.nanargmin(costs))], {**solver, "max_nfev": 100})
    theta = coords.to_values(u)
    lam, _ = sketch.solve(theta)
    return model_class.warm_starts(layout.values_per_group(theta, lam))


def _slots_json(values: Mapping[tuple[str, int | None], float], currents: np.ndarray) -> dict[str, float]:
    """Slot values keyed ``name`` (shared) or ``name@<current>A``, JSON-safe."""
    return {(n if g is None else f"{n}@{currents[g]:g}A"): float(v) for (n, g), v in values.items()}


def _local_fit(problem: VarProProblem, coords: Coordinates, u0: np.ndarray, solver: Mapping[str, Any]):
    """One trust-region reflective search (lmfit -> scipy.optimize.least_squares) from u0."""
    import lmfit

    params = lmfit.Parameters()
    for name, x, (lo, hi) in zip(coords.names, u0, coords.bounds, strict=True):
        params.add(name, value=float(np.clip(x, lo, hi)), min=lo, max=hi)

    def residual(p):
        u = np.array([p[n].value for n in coords.names])
        return problem.residual(coords.to_values(u))

    kws = {k: v for k, v in solver.items() if k != "method"}
    if kws.get("max_nfev") is None:
        kws["max_nfev"] = NFEV_PER_PARAMETER * (len(coords.names) + 1)
    if not coords.names:
        return None, np.zeros(0)
    # issue 12: the exact variable-projection Jacobian from the model's sensitivities
    # (mrid.fitting.jacobian): solver={"jac": "auto"} (default) uses it where it pays,
    # "exact" always, "2-point"/"3-point" never (lmfit's finite differences)
    jac = projected_jacobian(problem, coords, kws.pop("jac", "auto"))
    if isinstance(jac, str):
        kws["jac"] = jac
    elif jac is not None:
        kws["Dfun"] = lambda p: jac(np.array([p[n].value for n in coords.names]))
    # an exact Jacobian makes J^T J of an unidentified direction (a freed gauge) exactly
    # singular; lmfit's uncertainty estimate then takes sqrt of a negative number
    with np.errstate(invalid="ignore"):
        result = lmfit.minimize(residual, params, method=solver.get("method", "least_squares"), **kws)
    u = np.array([result.params[n].value for n in coords.names])
    return result, u


def _attempt(start: Any, cost: float, samples: int, res: Any) -> dict[str, Any]:
    return {"start": start, "cost": cost, "samples": samples,
            "success": bool(res.success) if res is not None else True,
            "message": str(res.message) if res is not None else "linear model"}


def _multi_start(sketch: VarProProblem, coords: Coordinates, grid: list[np.ndarray], n_starts: int,
                 solver: Mapping[str, Any], currents: np.ndarray, model: str, say: Callable[[str], None]):
    """Local searches from the best ``n_starts`` grid points; (cost, u, lmfit result, attempts) of the best.

    Stops early when two starts agree on the optimum (further starts add nothing).
    """
    costs = np.array([sketch.cost(coords.to_values(u)) for u in grid])
    order = np.argsort(costs)
    chosen = [grid[k] for k in order[: max(1, n_starts)] if np.isfinite(costs[k])]
    if not chosen:
        raise FitError(f"model {model!r}: the model output is not finite at any start")
    best = None
    attempts = []
    for k, u0 in enumerate(chosen):
        say(f"local search {k + 1}/{len(chosen)}")
        res, u = _local_fit(sketch, coords, u0, solver)
        cost = sketch.cost(coords.to_values(u))
        attempts.append(_attempt(_slots_json(coords.to_values(u0), currents), cost, sketch.n_residuals, res))
        confirmed = best is not None and np.isfinite(cost) and abs(best[0] - cost) <= 1e-6 * min(best[0], cost)
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, u, res)
        if confirmed:
            break
    if best is None:
        msgs = "; ".join(a["message"] for a in attempts)
        raise FitError(f"model {model!r}: the fit did not converge ({msgs})")
    return (*best, attempts)


def fit_global(records: RecordSet | Sequence[LoopRecord], model: str | None = None, *,
               shared: Sequence[str] | None = None, fixed: Mapping[str, float | None] | None = None,
               per_current: Sequence[str] | None = None, constraints: Mapping[str, str] | None = None,
               laws: Mapping[str, str] | None = None,
               velocity: str = "auto", burn_in: float = 0.75, smooth: str = "auto",
               samples_per_cycle: int | None = None, n_starts: int = 3,
               starts: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
               solver: Mapping[str, Any] | None = None,
               progress: Callable[[str], None] | None = None) -> FitResult:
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
        the unconstrained fit.  None applies the model's ``default_constraints`` /
        ``default_laws``, ``{}`` none (docs/fitting.md).
    velocity : {"auto", "measured", "savgol"}
        Velocity used by the model: measured when present (``auto``), else a
        Savitzky-Golay derivative of the displacement.
    burn_in : float
        Cycles of travel at the start of each record left out of the residual while
        the model's internal state forgets its initial value [cycles].
    smooth : {"auto", "never", "always"}
        Savitzky-Golay smoothing of the displacement driving the model; ``auto``
        smooths quantised encoder signals only.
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

    # the fit's matrices are tall and thin (samples x a few parameters): threaded BLAS
    # only adds synchronisation, and on a loaded 2-core machine made fits 3x slower
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit_global(records, model, shared=shared, fixed=fixed, per_current=per_current,
                           constraints=constraints, laws=laws, velocity=velocity, burn_in=burn_in,
                           smooth=smooth, samples_per_cycle=samples_per_cycle, n_starts=n_starts,
                           starts=starts, solver=solver, progress=progress)


def _fit_global(records, model, *, shared, fixed, per_current, constraints, laws, velocity, burn_in, smooth,
                samples_per_cycle, n_starts, starts, solver, progress) -> FitResult:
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
                                          samples_per_cycle=samples_per_cycle)
    constraints, laws = _apply_defaults(model_class, constraints, laws, fixed, currents.size)
    layout = Layout.build(model_class, currents.size, shared, fixed, per_current=per_current,
                          constraints=constraints, laws=laws, currents=currents)
    problem = VarProProblem(layout, prepared)
    coords = Coordinates(layout, problem.theta_slots, prepared, currents)
    say = progress or (lambda msg: None)
    if (layout.ties or layout.laws) and starts is None:
        say("start from the unconstrained fit")
        starts = [_unconstrained_starts(records, model, layout, shared=shared, fixed=fixed,
                                        per_current=per_current, velocity=velocity, burn_in=burn_in,
                                        smooth=smooth, samples_per_cycle=samples_per_cycle,
                                        n_starts=n_starts, solver=solver), {}]

    # coarse grid, then local trust-region searches from the best distinct points
    seed_name = model_class.warm_start_model(set(layout.nonlinear)) if starts is None else None
    if seed_name is not None:
        say(f"warm start from a {seed_name} fit")
        starts = _warm_starts(seed_name, model_class, prepared, currents, solver_opts)
    grid = candidate_starts(coords, prepared, starts)
    say(f"start grid: {len(grid)} points")
    # the start grid and the multi-start searches run on a decimated path (z depends only
    # on the path, so it is a faithful sketch); one search then polishes on the full data
    sketch = _sketch(problem, prepared, layout)
    cost, u, res, attempts = _multi_start(sketch, coords, grid, n_starts, solver_opts, currents, model, say)
    if sketch is not problem:
        say("polishing on the full data")
        res, u = _local_fit(problem, coords, u, solver_opts)
        cost = problem.cost(coords.to_values(u))
        attempts.append(_attempt("best of the above", cost, problem.n_residuals, res))
        problem.n_evaluations += sketch.n_evaluations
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
                 "samples_per_cycle": samples_per_cycle, "n_starts": n_starts,
                 "shared": sorted(layout.shared), "fixed": layout.fixed,
                 "constraints": {n: t.expr for n, t in layout.ties.items()},
                 "laws": {n: law.form for n, law in layout.laws.items()}},
        checksum=_checksum(records), coords=coords, source=records.metadata.get("source"))


def _apply_defaults(model_class: type, constraints: Mapping[str, str] | None, laws: Mapping[str, str] | None,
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
                          **options: Any) -> dict[str, Any]:
    """Starting values for a tied or lawed fit: the same fit without ties and laws.

    Lawed parameters (and the other parameters of a search transform that holds
    one, so that the model's search coordinates still apply) are fitted per current;
    each law's coefficients start from a least-squares fit of the law to those values.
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
    return {n: (v[0] if n in layout.shared else v) if isinstance(v, np.ndarray) else v for n, v in out.items()}


def fit_records(records: RecordSet | Sequence[LoopRecord], model: str | None = None,
                **options: Any) -> list[FitResult]:
    """Fit every record on its own (all parameters per record); options as :func:`fit_global`."""
    if not isinstance(records, RecordSet):
        records = RecordSet(list(records))
    return [fit_global(RecordSet([r], records.metadata), model, **options) for r in records]
