"""Which test to run next: experiment design from a fitted table's own sensitivities.

Given a fitted parameter table and the loops it was fitted on, each candidate test
(a sine of amplitude ``a`` [m or rad] at frequency ``f`` [Hz] and a constant current
[A]) is simulated with the fitted model, and the exact Jacobian mrid fits with
(:func:`mrid.fitting.jacobian.free_value_jacobians`) says what it would add to the
fit's information.  The covariance the fit reports is

    C = s^2 (J^T J)^-1,   s^2 = sum of weighted squared residuals / (N - p),

with every record weighted by 1 / (peak-to-peak load * sqrt(samples))
(:mod:`mrid.fitting.problem`).  A candidate adds its block ``J_c^T J_c`` to ``J^T J``,
its expected weighted residual (the fitted data's RMSE at its current, over the
candidate's simulated peak-to-peak load, squared) to the sum and its samples to N:
so the prediction is what the fit would report after the test, to first order.

Criteria (greedy: the best candidate, then the best given it, ...):

* ``"params"`` (D-optimal): the largest increase of log det of the information, i.e.
  the largest shrinkage of the joint confidence region of all free values; the gain
  is reported as ``information_gain`` = 0.5 * delta log det [nats] and as the
  geometric mean ratio of the standard errors, exp(-gain / p);
* parameter names (A-optimal): the largest decrease of the sum of the named values'
  relative variances (their standard error over their value, squared);
* ``"envelope"``: the largest part of a target operating range (``target``: peak
  velocity, amplitude, stroke, frequency, current) that the fitted tests do not
  reach yet, D-optimal information breaking ties and taking over once it is covered.

Everything is computed in relative units (each value scaled by its magnitude) with a
weak prior (relative standard deviation :data:`PRIOR_RELATIVE_SD`) so that directions
the data do not fix at all keep a finite variance.  The prediction is linear: it
holds near the fitted values, and is wrong where the fit sits at a bound of its
search range, where the fitted shape is degenerate (both named in the plan's notes)
and for values whose relative standard error is near or above 1.

A test at a current the table does not tabulate adds per-current values of its own;
those are marginalised out (the Schur complement of their block), so it counts only
through the shared values.  Its values come from the table's current law, and a
current outside the table's range is refused unless ``extrapolate=True``.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import ComputationError, ExtrapolationError, InputError, ModelError, MridError
from .jsonsafe import json_safe
from .units import DEG_PER_RAD, KIND_UNITS

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from .loops import LoopRecord, RecordSet
    from .tables import ParameterTable

#: prior standard deviation of every value, relative to its magnitude [1]: weak enough
#: not to matter where the data fix a value, finite where they do not
PRIOR_RELATIVE_SD = 10.0
#: samples per excitation cycle of a simulated candidate (its information per sample is
#: that of the rig's record; for s^2 it counts as a fitted record of median length)
SIM_SAMPLES_PER_CYCLE = 200
#: cycles simulated after the burn-in
SIM_CYCLES = 2
#: quantities a target range may name
RANGE_QUANTITIES = ("velocity", "amplitude", "stroke", "frequency", "current")
#: relative tolerance within which two candidates cover the target range equally (the
#: information decides between them): the fitted peak velocities of a rig's currents
#: differ by a few per cent of noise, which should not choose the current
COVERAGE_TIE = 0.02


@dataclass(frozen=True)
class Candidate:
    """One candidate test: a sine ``amplitude * sin(2 pi frequency t)`` at a constant current.

    Attributes
    ----------
    amplitude : float
        Displacement amplitude [m or rad].
    frequency : float
        Excitation frequency [Hz].
    current : float
        Coil current [A].
    """

    amplitude: float
    frequency: float
    current: float

    @property
    def peak_velocity(self) -> float:
        """2 pi amplitude frequency [m/s or rad/s]."""
        return 2.0 * math.pi * self.amplitude * self.frequency


def parse_range(text: str | Mapping[str, Any] | None) -> dict[str, tuple[float, float]]:
    """A target operating range: ``"velocity=0.15,amplitude=0.01"`` -> {name: (low, high)}.

    Each value is an upper end (the range then starts at 0, or for ``frequency`` and
    ``current`` at the value itself) or ``low:high``; SI units (velocity [m/s or
    rad/s], amplitude [m or rad], stroke = peak-to-peak [m or rad], frequency [Hz],
    current [A]).  A mapping of the same is checked and returned.
    """
    if text is None:
        return {}
    items = text.items() if isinstance(text, Mapping) else (
        part.split("=", 1) if "=" in part else (part, "") for part in str(text).split(",") if part.strip())
    out: dict[str, tuple[float, float]] = {}
    for name, value in items:
        name = str(name).strip().lower()
        if name not in RANGE_QUANTITIES:
            raise InputError(f"range: {name!r} is not one of {', '.join(RANGE_QUANTITIES)} (e.g. velocity=0.15)")
        if isinstance(value, (tuple, list)):
            lo, hi = (float(v) for v in value)
        else:
            parts = str(value).split(":")
            try:
                nums = [float(p) for p in parts]
            except ValueError:
                raise InputError(f"range: {name}={value!r} is not a number or low:high") from None
            if len(nums) not in (1, 2):
                raise InputError(f"range: {name}={value!r} is not a number or low:high")
            lo, hi = (nums[0] if name in ("frequency", "current") else 0.0, nums[0]) if len(nums) == 1 else nums
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo or hi <= 0 and name != "current":
            raise InputError(f"range: {name} must be a finite range 0 <= low <= high, got {lo:g}:{hi:g}")
        out[name] = (lo, hi)
    return out


#: most candidate tests one plan ranks (each is simulated with its sensitivities: about
#: 3 ms for the seed gearbox, so 20 000 take about a minute)
MAX_CANDIDATES = 20_000


def parse_candidates(text: str) -> dict[str, list[float]]:
    """A candidate grid: ``"amplitude=0.005,0.01;frequency=1,2,4;current=0,1"`` (SI) -> lists.

    Keys ``amplitude`` [m or rad], ``frequency`` [Hz], ``current`` [A], separated by
    ``;``; values by ``,``.  Keys left out take the default grid's values.
    """
    out: dict[str, list[float]] = {}
    for part in str(text).split(";"):
        if not part.strip():
            continue
        if "=" not in part:
            raise InputError(f"candidates: {part!r} is not key=v1,v2,... (keys amplitude, frequency, current)")
        key, values = (s.strip() for s in part.split("=", 1))
        key = key.lower()
        if key not in ("amplitude", "frequency", "current"):
            raise InputError(f"candidates: {key!r} is not amplitude, frequency or current")
        try:
            nums = [float(v) for v in re.split(r"[,\s]+", values) if v]
        except ValueError:
            raise InputError(f"candidates: {key}={values!r} is not a list of numbers") from None
        if not nums or not all(math.isfinite(v) for v in nums) or any(v < 0 for v in nums) or (
                key != "current" and any(v <= 0 for v in nums)):
            raise InputError(f"candidates: {key} needs finite values (> 0 for amplitude and frequency), "
                             f"got {values!r}")
        out[key] = nums
    return out


def _nice(values: np.ndarray) -> list[float]:
    """Values rounded to 2 significant digits, unique and sorted."""
    return sorted({float(f"{v:.2g}") for v in values if v > 0})


def default_grid(table, records, *, target: Mapping[str, tuple[float, float]] | None = None,
                 n_amplitudes: int = 5, n_frequencies: int = 6) -> dict[str, list[float]]:
    """The default candidate grid: amplitudes x frequencies x the table's currents.

    Amplitudes span the smallest fitted amplitude to the largest [m or rad] (or the
    target's amplitude or half its stroke, if larger: no stroke the rig has not run
    unless asked), frequencies the lowest fitted frequency to 1.5 x the highest [Hz] (or
    the target's), geometrically; sines faster than the larger of 1.5 x the
    fitted peak velocity and the target's velocity are dropped by :func:`candidate_grid`.
    """
    target = dict(target or {})
    amps = np.array([0.5 * float(np.ptp(r.displacement)) for r in records])
    freqs = np.array([_frequency(r) for r in records])
    freqs = freqs[np.isfinite(freqs) & (freqs > 0)]
    if freqs.size == 0:
        raise InputError("candidates: the fitted records have no frequency (give --candidates)")
    a_lo, a_hi = float(amps.min()), float(amps.max())  # no stroke the rig has not run ...
    a_hi = max(a_hi, target.get("amplitude", (0, 0))[1], 0.5 * target.get("stroke", (0, 0))[1])  # ... unless asked
    f_lo, f_hi = float(freqs.min()), max(1.5 * float(freqs.max()), target.get("frequency", (0, 0))[1])
    f_lo = min(f_lo, target.get("frequency", (f_lo, 0))[0] or f_lo)
    currents = [float(i) for i in table.currents]
    if "current" in target:
        lo, hi = target["current"]
        currents = [i for i in currents if lo - 1e-9 <= i <= hi + 1e-9] or currents

    def spread(lo: float, hi: float, n: int) -> np.ndarray:
        return np.geomspace(lo, hi, n) if hi > lo * 1.0001 else np.array([lo])

    return {"amplitude": _nice(spread(a_lo, a_hi, n_amplitudes)),
            "frequency": _nice(spread(f_lo, f_hi, n_frequencies)),
            "current": currents}


def _round_up(x: float) -> float:
    """``x`` rounded up to 2 significant digits."""
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return float(f"{math.ceil(x / step - 1e-9) * step:.2g}")


def _frequency(record) -> float:
    from .loops.cycles import estimate_frequency

    f = getattr(record, "frequency", None) or estimate_frequency(record.time, record.displacement)
    return float(f) if f else float("nan")


def candidate_grid(table, records, grid: Mapping[str, Sequence[float]] | None = None, *,
                   target: Mapping[str, tuple[float, float]] | None = None,
                   max_velocity: float | None = None) -> list[Candidate]:
    """Every amplitude x frequency x current of ``grid`` (keys left out: :func:`default_grid`).

    Sines whose peak velocity exceeds ``max_velocity`` [m/s or rad/s] are dropped; by
    default the larger of 1.5 x the fitted records' peak velocity and the target's
    velocity (a rig runs what it has run, and a little more).  With a target velocity,
    each amplitude also gets the frequency (2 digits, rounded up) that reaches it, if the
    grid's frequencies go that high.  An explicit grid is kept as given when
    ``max_velocity`` is None.
    """
    base = default_grid(table, records, target=target) if not grid or len(grid) < 3 else {}
    grid = {**base, **dict(grid or {})}
    if max_velocity is None and base:
        v_fit = (float(np.nanmax(table.envelope["envelope_velocity_peak"])) if table.envelope is not None else
                 max(float(np.max(np.abs(np.gradient(r.displacement, r.time)))) for r in records))
        # a target velocity's own candidates are rounded up: 5 % room for that
        max_velocity = max(1.5 * v_fit, 1.05 * dict(target or {}).get("velocity", (0.0, 0.0))[1])
    size = len(grid["amplitude"]) * len(grid["frequency"]) * len(grid["current"])
    if size > MAX_CANDIDATES:  # checked before any candidate is built (a 3000 x 3000 grid took 4.5 GB)
        raise InputError(f"candidates: the grid holds {size} tests, more than the {MAX_CANDIDATES} mrid ranks "
                         "(docs/limits.md); give fewer amplitudes, frequencies or currents")
    freqs = {float(a): list(grid["frequency"]) for a in grid["amplitude"]}
    v_target = dict(target or {}).get("velocity", (0.0, 0.0))[1]
    if v_target > 0 and base:  # each amplitude also at the frequency that just reaches the target velocity
        f_top = max(grid["frequency"])  # within the frequencies the grid allows
        for a in freqs:
            f = _round_up(v_target / (2.0 * math.pi * a))
            if f <= f_top and f not in freqs[a]:
                freqs[a].append(f)
    out = [Candidate(a, float(f), float(i)) for i in grid["current"] for a in freqs for f in sorted(freqs[a])]
    if max_velocity is not None:
        out = [c for c in out if c.peak_velocity <= max_velocity * (1 + 1e-9)]
    if not out:
        raise InputError("candidates: no candidate left (every sine is faster than the rig's "
                         f"{max_velocity:.4g} limit)")
    return out


# ---- the fit's information at the table's values -------------------------------------------

@dataclass
class _Information:
    """The fitted problem's information in relative units, and what candidates need to join it."""

    table: Any
    layout: Any
    slots: list[tuple[str, int | None]]
    labels: list[str]
    values: np.ndarray
    reference: np.ndarray
    matrix: np.ndarray  # sum over records of (J * reference)^T (J * reference)
    ssr: float
    n: int
    prepare: dict[str, Any]
    noise: np.ndarray  # the fitted data's RMSE per table current [N*m or N]
    centre: np.ndarray  # middle of the fitted displacement range per table current [m or rad]
    samples: float  # residual samples of a fitted record (median): what a new test is counted as
    filter_cycles: float | None  # the rig's moving average, as a fraction of a cycle
    filter_seconds: float | None  # ... or in seconds
    diagnostics: list[str] = field(default_factory=list)

    @property
    def p(self) -> int:
        return len(self.slots)


def _label(slot: tuple[str, int | None], currents: np.ndarray) -> str:
    name, g = slot
    return name if g is None else f"{name}@{currents[g]:g}A"


def _fit_options(table) -> dict[str, Any]:
    fit = dict(table.metadata.get("fit") or {})
    if fit.get("laws") or fit.get("constraints") or table.fitted_laws:
        raise InputError("plan: the table was fitted with laws in current or ties; planning needs the "
                         "per-current fit (refit without --law/--constrain)")
    return fit


def _layout(table, fit: Mapping[str, Any], currents: np.ndarray):
    """The fit's layout (sharing, fixed values) over ``currents``; a table without fit options
    (e.g. a published one) gets the model's default sharing and its gauge held at the table's values."""
    from .fitting.problem import Layout

    names = list(fit["fixed"]) if "fixed" in fit else list(table.model_class.gauge)
    fixed = {}
    for n in names:
        v = np.asarray(table.values[n], dtype=float)
        if np.ptp(v) > 0:
            raise InputError(f"plan: {n} is fixed in the fit but varies with current in the table")
        fixed[n] = float(v[0])
    shared = fit.get("shared")
    if shared is not None:
        shared = [n for n in shared if n not in fixed]
    return Layout.build(table.model_class, currents.size, shared, fixed, currents=currents)


def _free_values(layout, problem, values: Mapping[str, np.ndarray]) -> tuple[dict, np.ndarray]:
    """theta (slot -> value) and lambda of ``problem`` from per-group values (name -> array)."""
    theta = {(n, g): float(values[n][0 if g is None else g]) for n, g in problem.theta_slots}
    lam = np.array([float(values[n][0 if g is None else g]) for n, g in problem.lambda_slots])
    return theta, lam


def _rig_filter(prepared, fit: Mapping[str, Any]) -> tuple[float | None, float | None]:
    """The rig's moving average for a new test: (fraction of a cycle, seconds); (None, None) for none."""
    from .fitting.measurement_filter import parse_moving_average

    given = fit.get("moving_average", "auto")
    if not (isinstance(given, str) and given.strip().lower() == "auto"):
        width = parse_moving_average(given, "table fit option moving_average")
        if width is None:
            return None, None
        return (width.value, None) if width.unit == "cycle" else (None, width.value)
    widths = [(r.smoothing * float(np.mean(np.diff(r.time))), r.frequency) for r in prepared]
    if all(w <= 0 for w, _ in widths):
        return None, None
    fractions = np.array([w * f for w, f in widths if f])
    if fractions.size == len(widths) and np.ptp(fractions) <= 0.05 * np.median(fractions):
        return float(np.median(fractions)), None  # the same fraction of the period everywhere (UTFSM: 0.1)
    return None, float(np.median([w for w, _ in widths]))


def _information(table, records) -> _Information:
    """The table's fit rebuilt on its records: the information, residual and rig settings."""
    from .fitting.diagnostics import data_scales
    from .fitting.jacobian import free_value_jacobians
    from .fitting.problem import VarProProblem, prepare_records

    fit = _fit_options(table)
    records = list(records)
    kinds = {r.kind for r in records}
    if kinds != {table.kind}:
        raise InputError(f"plan: {'/'.join(sorted(kinds))} loops, but the table is {table.kind}")
    prepare = {k: fit[k] for k in ("velocity", "burn_in", "smooth", "moving_average", "samples_per_cycle")
               if k in fit}
    prepared, currents = prepare_records(records, **prepare)
    if currents.size != table.currents.size or not np.allclose(currents, table.currents, rtol=0, atol=1e-9):
        raise InputError(f"plan: the loops are at {', '.join(f'{i:g}' for i in currents)} A, the table at "
                         f"{', '.join(f'{i:g}' for i in table.currents)} A: give the loops the table was fitted on")
    layout = _layout(table, fit, currents)
    problem = VarProProblem(layout, prepared)
    theta, lam = _free_values(layout, problem, table.values)
    outputs, blocks = free_value_jacobians(problem, theta, lam)
    slots = list(problem.theta_slots) + list(problem.lambda_slots)
    values = np.array([theta[s] for s in problem.theta_slots] + list(lam))
    specs = layout.specs
    # each value's magnitude, or today's standard error where that is larger (a value near 0)
    scale = np.array([abs(float(specs[n].scale)) or 1.0 for n, _ in slots])
    se = np.array([float(table.stderr[n][0 if g is None else g]) for n, g in slots])
    reference = np.fmax(np.abs(values), np.where(np.isfinite(se), se, 0.0))
    reference = np.where(reference > 1e-12 * scale, reference, scale)
    matrix = np.zeros((len(slots), len(slots)))
    ssr, n = 0.0, 0
    for r, out, block in zip(prepared, outputs, blocks, strict=True):
        res = r.weight * (r.load[r.used] - out[r.used])
        ssr += float(res @ res)
        n += r.n_used
        scaled = block * reference
        matrix += scaled.T @ scaled
    rmse = table.quality.get("rmse")
    if rmse is not None and np.size(rmse) == currents.size:
        noise = np.asarray(rmse, dtype=float)
    else:  # a table without quality columns: the residual of the rebuilt fit
        noise = np.array([np.sqrt(np.mean(np.concatenate([(r.load[r.used] - o[r.used]) ** 2 for r, o in
                                                          zip(prepared, outputs, strict=True) if r.group == g])))
                          for g in range(currents.size)])
    centre = np.array([np.mean([0.5 * (r.displacement.min() + r.displacement.max()) for r in prepared
                                if r.group == g]) for g in range(currents.size)])
    samples = float(np.median([r.n_used for r in prepared]))
    f_cycles, f_seconds = _rig_filter(prepared, fit)
    values_per = {k: np.asarray(v) for k, v in table.values.items()}
    diagnostics = list(table.model_class.fit_diagnostics(values_per, currents, data_scales(prepared, currents)))
    diagnostics += _at_bounds(layout, problem, prepared, theta, lam, currents)
    return _Information(table, layout, slots, [_label(s, currents) for s in slots], values, reference, matrix,
                        ssr, n, prepare, noise, centre, samples, f_cycles, f_seconds, diagnostics)


def _at_bounds(layout, problem, prepared, theta, lam, currents) -> list[str]:
    """The fitted values on a bound of the search (in the search's coordinates) or of the model."""
    from .fitting.starts import Coordinates

    coords = Coordinates(layout, problem.theta_slots, prepared, currents)
    u = coords.from_values(theta)
    out = []
    for x, label, (lo, hi), scale in zip(u, coords.labels, coords.bounds, coords.scales, strict=True):
        if any(math.isfinite(b) and abs(x - b) <= 1e-6 * max(abs(b), abs(scale)) for b in (lo, hi)):
            out.append(f"{label} is at a bound of its search range")
    specs = layout.specs
    for (n, g), v in zip(problem.lambda_slots, lam, strict=True):
        if any(math.isfinite(b) and abs(v - b) <= 1e-9 * max(abs(b), 1.0) for b in (specs[n].lower, specs[n].upper)):
            out.append(f"{_label((n, g), currents)} is at a bound ({v:g})")
    return out


# ---- candidates: simulated, differentiated, marginalised ----------------------------------

@dataclass
class _CandidateInformation:
    """What one candidate adds: its information block, expected residual and samples."""

    candidate: Candidate
    matrix: np.ndarray  # (J * reference)^T (J * reference), own per-current values marginalised out
    ssr: float  # expected weighted squared residual (the fitted noise at its current / its ptp, squared)
    n: float  # samples it adds to the residual (a fitted record's median), minus the values of its own
    ptp: float  # simulated peak-to-peak load [N*m or N]


def _check_currents(table, candidates: Sequence[Candidate], extrapolate: bool) -> None:
    lo, hi = table.current_range
    outside = sorted({c.current for c in candidates if c.current < lo - 1e-9 or c.current > hi + 1e-9})
    if outside and not extrapolate:
        raise ExtrapolationError(
            f"candidates: {', '.join(f'{i:g}' for i in outside)} A outside the table's currents "
            f"[{lo:g}, {hi:g}] A (the parameters there are an extrapolation; allow it with extrapolate=True, "
            "mrid plan --extrapolate)")


def _candidate_records(info: _Information, candidates: Sequence[Candidate]):
    """One simulated sine record per candidate, at SIM_SAMPLES_PER_CYCLE, the rig's filter declared."""
    from .loops import LoopRecord

    burn_in = float(info.prepare.get("burn_in", 0.75))
    out = []
    for k, c in enumerate(candidates):
        # room for the filter's ends (left out of the residual) and the samples that miss the peaks
        extra = (info.filter_cycles or (info.filter_seconds or 0.0) * c.frequency) + 0.25
        n = int(math.ceil((burn_in + SIM_CYCLES + extra) * SIM_SAMPLES_PER_CYCLE)) + 1
        t = np.arange(n) / (c.frequency * SIM_SAMPLES_PER_CYCLE)
        w = 2.0 * math.pi * c.frequency
        centre = float(np.interp(c.current, info.table.currents, info.centre))
        meta = {}
        if info.filter_cycles:
            meta["moving_average"] = f"{info.filter_cycles:g}cycle"
        elif info.filter_seconds:
            meta["moving_average"] = f"{info.filter_seconds:g}s"
        sine = np.sin(w * t)  # the load is unknown: a placeholder, the weight is set from the simulated load
        out.append(LoopRecord(t, centre + c.amplitude * sine, sine, c.current, info.table.kind,
                              c.amplitude * w * np.cos(w * t), f"candidate {k}", c.frequency, c.amplitude, meta))
    return out


def _values_at(table, candidates: Sequence[Candidate], extrapolate: bool):
    """The table's currents and the candidates': (currents [A], name -> values there [SI], the table's rows)."""
    _check_currents(table, candidates, extrapolate)
    currents = np.unique(np.round(np.concatenate([table.currents, [c.current for c in candidates]]), 9))
    try:
        values = table.parameters_at(currents, out_of_range="extrapolate" if extrapolate else "refuse")
    except MridError as exc:  # an extrapolated value outside its bounds
        raise type(exc)(f"candidates: {exc}") from None
    rows = np.searchsorted(currents, np.round(table.currents, 9))
    values = {n: np.array(v, dtype=float) for n, v in values.items()}
    for n in values:
        values[n][rows] = table.values[n]  # the tabulated values themselves at the tabulated currents
    for g, i in enumerate(currents):
        try:
            table.model_class(**{n: float(v[g]) for n, v in values.items()})
        except ModelError as exc:
            raise ExtrapolationError(f"candidates at {i:g} A: the table's law gives no admissible model ({exc})") \
                from None
    return currents, values, rows


def _marginalised(j_a: np.ndarray, j_b: np.ndarray) -> np.ndarray:
    """The information ``j_a`` carries once the values of ``j_b`` are fitted too (Schur complement)."""
    m = j_a.T @ j_a
    if j_b.shape[1] == 0:
        return m
    cross = j_a.T @ j_b
    return m - cross @ np.linalg.pinv(j_b.T @ j_b) @ cross.T


def _candidate_information(info: _Information, candidates: Sequence[Candidate],
                           extrapolate: bool) -> list[_CandidateInformation]:
    """Each candidate simulated with the fitted model and differentiated (exact Jacobians)."""
    from .fitting.jacobian import free_value_jacobians
    from .fitting.problem import VarProProblem, prepare_records

    table = info.table
    currents, values, rows = _values_at(table, candidates, extrapolate)
    layout = _layout(table, _fit_options(table), currents)
    options = {k: v for k, v in info.prepare.items() if k != "samples_per_cycle"}
    prepared, _ = prepare_records(_candidate_records(info, candidates), **options)
    for r in prepared:  # the group of the extended layout, not of the candidates alone
        r.group = int(np.searchsorted(currents, round(r.current, 9)))
    problem = VarProProblem(layout, prepared)
    theta, lam = _free_values(layout, problem, values)
    outputs, blocks = free_value_jacobians(problem, theta, lam)
    slots = list(problem.theta_slots) + list(problem.lambda_slots)
    row_of = {int(r): g for g, r in enumerate(rows)}  # extended group -> the table's
    old_index = {s: k for k, s in enumerate(info.slots)}
    to_old = {k: old_index[(n, None if g is None else row_of[g])] for k, (n, g) in enumerate(slots)
              if g is None or g in row_of}
    cols, idx = list(to_old), list(to_old.values())
    ext_values = np.array([theta[s] for s in problem.theta_slots] + list(lam))
    ext_scale = np.array([abs(float(layout.specs[n].scale)) or 1.0 for n, _ in slots])
    ref_ext = np.where(np.abs(ext_values) > 1e-6 * ext_scale, np.abs(ext_values), ext_scale)
    out = []
    for c, r, y, block in zip(candidates, prepared, outputs, blocks, strict=True):
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(block))):
            raise ComputationError(f"candidate {_describe(c, table.kind)}: the fitted model's output or "
                                   "sensitivities are not finite there")
        ptp = float(np.ptp(y[r.used])) or 1.0
        # the weight 1/(ptp sqrt(n)) the test will have once measured (its load was a placeholder)
        block = block / (r.weight * ptp * math.sqrt(r.n_used))
        mine = [k for k, (_, g) in enumerate(slots) if k not in to_old and g == r.group]  # its own new values
        m = np.zeros((info.p, info.p))
        m[np.ix_(idx, idx)] = _marginalised(block[:, cols] * info.reference[idx], block[:, mine] * ref_ext[mine])
        sigma = float(np.interp(c.current, table.currents, info.noise))
        out.append(_CandidateInformation(c, m, (sigma / ptp) ** 2, info.samples - len(mine), ptp))
    return out


def _describe(c: Candidate, kind: str) -> str:
    x, f = _display_length(kind)
    return f"{c.amplitude * f:.4g} {x} at {c.frequency:.4g} Hz, {c.current:g} A"


def _display_length(kind: str) -> tuple[str, float]:
    """The rig's unit of displacement and its factor from SI: mm for a damper, deg for a rotary device."""
    return ("deg", DEG_PER_RAD) if kind == "rotary" else ("mm", 1e3)


# ---- coverage of a target range -------------------------------------------------------------

def _envelope_rows(table) -> dict[str, np.ndarray]:
    """The table's envelope per current, as arrays to extend (a target range needs one)."""
    if table.envelope is None:
        raise InputError("plan: the table carries no operating envelope (it was not written by a fit); "
                         "a target range needs one")
    return {k: np.array(v, dtype=float) for k, v in table.envelope.items()}


def _shortfall(env: Mapping[str, np.ndarray], target: Mapping[str, tuple[float, float]],
               rows: Sequence[int]) -> float:
    """How much of the target range the envelope misses: per current, the sum over quantities of
    the fraction not reached, averaged over the target's currents [1]."""
    total = 0.0
    for g in rows:
        half = 0.5 * (env["envelope_displacement_max"][g] - env["envelope_displacement_min"][g])
        for name, (lo, hi) in target.items():
            if name == "velocity":
                total += max(0.0, hi - env["envelope_velocity_peak"][g]) / hi
            elif name in ("amplitude", "stroke"):
                need = hi if name == "amplitude" else 0.5 * hi
                total += max(0.0, need - half) / need
            elif name == "frequency":
                f_lo, f_hi = env["envelope_frequency_min"][g], env["envelope_frequency_max"][g]
                if not (math.isfinite(f_lo) and math.isfinite(f_hi)):
                    total += 1.0
                    continue
                total += min(1.0, (max(0.0, f_lo - lo) + max(0.0, hi - f_hi)) / hi)
    return total / max(len(rows), 1)


def _with_test(env: Mapping[str, np.ndarray], g: int | None, c: Candidate, centre: float) -> dict[str, np.ndarray]:
    """The envelope once test ``c`` is run at table row ``g`` (unchanged for a current between rows)."""
    if g is None:
        return dict(env)
    out = {k: v.copy() for k, v in env.items()}
    out["envelope_velocity_peak"][g] = max(out["envelope_velocity_peak"][g], c.peak_velocity)
    out["envelope_displacement_min"][g] = min(out["envelope_displacement_min"][g], centre - c.amplitude)
    out["envelope_displacement_max"][g] = max(out["envelope_displacement_max"][g], centre + c.amplitude)
    for key, pick in (("envelope_frequency_min", min), ("envelope_frequency_max", max)):
        old = out[key][g]
        out[key][g] = c.frequency if not math.isfinite(old) else pick(old, c.frequency)
    return out


def _target_rows(table, target: Mapping[str, tuple[float, float]]) -> list[int]:
    lo, hi = target.get("current", (-math.inf, math.inf))
    rows = [g for g, i in enumerate(table.currents) if lo - 1e-9 <= i <= hi + 1e-9]
    if not rows:
        raise InputError(f"range: current {lo:g}:{hi:g} A holds none of the table's currents "
                         f"({', '.join(f'{i:g}' for i in table.currents)} A)")
    return rows


# ---- greedy selection -------------------------------------------------------------------------

def _objective(objective: str | Sequence[str], info: _Information, target) -> tuple[str, list[int]]:
    """("params" | "names" | "envelope", the slot indices an A-optimal criterion sums over)."""
    if isinstance(objective, str) and objective.strip().lower() in ("params", "envelope"):
        kind = objective.strip().lower()
        if kind == "envelope" and not target:
            raise InputError("plan: objective 'envelope' needs a target range (e.g. --range velocity=0.15)")
        return kind, list(range(info.p))
    names = [n.strip() for n in (objective.split(",") if isinstance(objective, str) else objective) if n.strip()]
    known = {n for n, _ in info.slots}
    unknown = [n for n in names if n not in known]
    if not names or unknown:
        free = ", ".join(sorted(known, key=[n for n, _ in info.slots].index))
        raise InputError(f"plan: objective {', '.join(unknown) or objective!r} is not 'params', 'envelope' or "
                         f"free parameters of this fit ({free})")
    return "names", [k for k, (n, _) in enumerate(info.slots) if n in names]


class _State:
    """The information after some tests: matrix, residual sum, samples; the criteria."""

    def __init__(self, info: _Information, matrix: np.ndarray, ssr: float, n: float):
        self.info, self.matrix, self.ssr, self.n = info, matrix, ssr, n
        s2 = ssr / max(n - info.p, 1.0)
        self.information = matrix / s2 + np.eye(info.p) / PRIOR_RELATIVE_SD**2
        sign, self.logdet = np.linalg.slogdet(self.information)
        if sign <= 0:
            self.logdet = -math.inf
        self._cov = None

    @property
    def covariance(self) -> np.ndarray:
        """Covariance of the values in relative units [1]."""
        if self._cov is None:
            self._cov = np.linalg.inv(self.information)
        return self._cov

    def relative_se(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def plus(self, c: _CandidateInformation) -> _State:
        return _State(self.info, self.matrix + c.matrix, self.ssr + c.ssr, self.n + c.n)

    def a_value(self, slots: Sequence[int]) -> float:
        return float(np.sum(np.diag(self.covariance)[list(slots)]))


def _select(info: _Information, cands: list[_CandidateInformation], budget: int, kind: str, slots: list[int],
            target, env, rows) -> list[dict[str, Any]]:
    """The greedy choice: each step the best remaining candidate given the ones before."""
    state = base = _State(info, info.matrix, info.ssr, info.n)
    short = _shortfall(env, target, rows) if target else None
    remaining = list(range(len(cands)))
    index = {round(float(i), 9): g for g, i in enumerate(info.table.currents)}
    chosen = []
    for rank in range(1, min(budget, len(cands)) + 1):
        steps = []  # (k, state after, D gain, criterion, coverage gain, envelope after)
        for k in remaining:
            c = cands[k]
            new = state.plus(c)
            gain = 0.5 * (new.logdet - state.logdet)
            score = gain if kind != "names" else state.a_value(slots) - new.a_value(slots)
            covered, env_c = None, None
            if short is not None:
                centre = float(np.interp(c.candidate.current, info.table.currents, info.centre))
                env_c = _with_test(env, index.get(round(c.candidate.current, 9)), c.candidate, centre)
                covered = short - _shortfall(env_c, target, rows)
            steps.append((k, new, gain, score, covered, env_c))
        if kind == "envelope":  # the most coverage first; within COVERAGE_TIE of it, the information
            top = max(st[4] for st in steps)
            steps = [st for st in steps if st[4] >= top - COVERAGE_TIE * abs(top)]
        k, new, gain, _, covered, env_c = max(steps, key=lambda st: st[3])
        remaining.remove(k)
        chosen.append(_row(rank, cands[k], state, new, base, gain, slots, covered,
                           None if short is None else short - covered))
        state = new
        if short is not None:
            env, short = env_c, short - covered
    return chosen


def _by_value(info: _Information, scaled: np.ndarray) -> np.ndarray:
    """Standard errors in reference units as standard error / |value| [1]; NaN for a value at 0."""
    scale = np.array([abs(float(info.layout.specs[n].scale)) or 1.0 for n, _ in info.slots])
    nonzero = np.abs(info.values) > 1e-9 * scale
    return np.where(nonzero, scaled * info.reference / np.where(nonzero, np.abs(info.values), 1.0), np.nan)


def _row(rank: int, c: _CandidateInformation, before: _State, after: _State, base: _State, gain: float,
         slots: list[int], coverage: float | None, shortfall: float | None) -> dict[str, Any]:
    info = before.info
    se0, se1 = _by_value(info, before.relative_se()), _by_value(info, after.relative_se())
    p = info.p
    total = 0.5 * (after.logdet - base.logdet)
    ratio = np.nan_to_num(se1 / np.where(se0 > 0, se0, 1.0), nan=1.0)
    order = [slots[j] for j in np.argsort(ratio[slots])[:3]]  # among the objective's values
    effects = {info.labels[j]: {"relative_se_before": float(se0[j]), "relative_se_after": float(se1[j])}
               for j in order if ratio[j] < 0.999}
    mean = se1[slots][np.isfinite(se1[slots])]
    row = {"rank": rank, "amplitude": c.candidate.amplitude, "frequency": c.candidate.frequency,
           "current": c.candidate.current, "peak_velocity": c.candidate.peak_velocity,
           "information_gain": float(gain), "cumulative_gain": float(total),
           "se_ratio": float(math.exp(-total / p)),
           "mean_relative_se": float(np.mean(mean)) if mean.size else float("nan"), "load_ptp": c.ptp,
           "effects": effects, "relative_se": {info.labels[j]: float(se1[j]) for j in range(p)}}
    if coverage is not None:
        row["coverage_gain"] = float(coverage)
        row["range_shortfall"] = float(shortfall)
    return row


# ---- the plan ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class TestPlan:
    """Tests to run next, in the order a greedy design picks them (:func:`make_plan`).

    Attributes
    ----------
    model, kind : str
        The table's model and device kind.
    objective : str
        ``"params"`` (D-optimal), ``"envelope"`` (coverage of ``target``, then D-optimal)
        or the A-optimal parameter names (``"names: beta, gamma"``).
    rows : list of dict
        One per proposed test, SI: ``rank``, ``amplitude`` [m or rad], ``frequency`` [Hz],
        ``current`` [A], ``peak_velocity`` [m/s or rad/s], ``information_gain`` (this test's,
        0.5 delta log det [nats]), ``cumulative_gain`` [nats], ``se_ratio`` (geometric
        mean of the standard errors after all tests so far over today's [1]),
        ``mean_relative_se`` (standard error / |value|, mean over the objective's values,
        those at 0 left out [1]), ``load_ptp`` [N*m or N], ``effects`` (the objective's
        values it fixes most: standard error / |value| before and after [1]),
        ``relative_se`` (every free value after it, standard error / |value|; NaN for a
        value at 0 [1]) and, with a target range, ``coverage_gain`` (the part of the
        target's shortfall it removes) and ``range_shortfall`` (what is left) [1].
    baseline : list of dict
        Every free value today: ``label``, ``value`` [SI], ``stderr`` (as the linearised
        prediction computes it) and ``table_stderr`` (as the fit reported it) [SI],
        ``relative_se`` (standard error / |value|; NaN for a value at 0) [1].
    target : dict
        The target range, name -> (low, high) [SI].
    n_candidates : int
        Candidates ranked.
    notes : list of str
        What the prediction assumes and where it will be wrong.
    units : dict
        SI unit of each row field.
    """

    __test__ = False  # not a pytest class, whatever its name

    model: str
    kind: str
    objective: str
    rows: list[dict[str, Any]]
    baseline: list[dict[str, Any]]
    target: dict[str, tuple[float, float]]
    n_candidates: int
    notes: list[str]
    units: dict[str, str]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: one row per proposed test (SI), today's values, the notes and the units."""
        return json_safe({"model": self.model, "kind": self.kind, "objective": self.objective,
                          "n_candidates": self.n_candidates, "target": {k: list(v) for k, v in self.target.items()},
                          "units": self.units, "notes": self.notes, "baseline": self.baseline, "rows": self.rows})

    def to_pandas(self) -> pd.DataFrame:
        """One row per proposed test: the scalar fields of :attr:`rows` (SI), effects as text."""
        import pandas as pd

        frame = pd.DataFrame([{k: v for k, v in r.items() if k not in ("effects", "relative_se")}
                              for r in self.rows])
        if self.rows:
            frame["effects"] = [self._effects_text(r, percent=False) for r in self.rows]
        frame.attrs["notes"] = list(self.notes)
        frame.attrs["units"] = dict(self.units)
        return frame

    @staticmethod
    def _effects_text(row: Mapping[str, Any], percent: bool = True) -> str:
        def fmt(x: float) -> str:
            if not percent:
                return f"{x:.3g}"
            return f"{100 * x:.2g}%" if x < 0.1 else f"{100 * x:.0f}%" if x < 10 else f"{x:.3g}x"

        return "; ".join(f"{k} {fmt(d['relative_se_before'])} -> {fmt(d['relative_se_after'])}"
                         for k, d in row["effects"].items())

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """One row per proposed test, SI, units in the header, atomically (a plain table: the
        notes are in :meth:`to_dict` and the text report)."""
        from ._atomic import atomic_path

        header = {"rank": "1", "amplitude": self.units["amplitude"], "frequency": "Hz", "current": "A",
                  "peak_velocity": self.units["peak_velocity"], "information_gain": "nats",
                  "cumulative_gain": "nats", "se_ratio": "1", "mean_relative_se": "1",
                  "load_ptp": self.units["load_ptp"], "coverage_gain": "1", "range_shortfall": "1"}
        frame = self.to_pandas()
        frame.columns = [f"{c}[{header[c]}]" if c in header else c for c in frame.columns]
        labels = [b["label"] for b in self.baseline]
        for lab in labels:
            frame[f"relative_se:{lab}[1]"] = [r["relative_se"][lab] for r in self.rows]
        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                frame.to_csv(fh, index=False, float_format="%.6g")

    def report(self) -> str:
        """The plan as text, in the rig's units (mm or deg, Hz, A)."""
        x, fx = _display_length(self.kind)
        lines = [f"{self.model} ({self.kind}): {len(self.rows)} test(s) chosen from {self.n_candidates} "
                 f"candidates; objective {self.objective}"]
        head = (f"{'rank':>4s} {'amplitude[' + x + ']':>15s} {'frequency[Hz]':>13s} {'current[A]':>10s} "
                f"{'peak vel.[' + x + '/s]':>16s} {'gain[nats]':>10s} {'SE ratio':>8s} {'mean rel.SE':>11s}")
        if self.target:
            head += f" {'covers':>7s}"
        lines.append(head)
        for r in self.rows:
            line = (f"{r['rank']:4d} {r['amplitude'] * fx:15.4g} {r['frequency']:13.4g} {r['current']:10.4g} "
                    f"{r['peak_velocity'] * fx:16.4g} {r['information_gain']:10.3g} {r['se_ratio']:8.3f} "
                    f"{r['mean_relative_se']:11.3g}")
            if self.target:
                line += f" {r['coverage_gain']:7.3f}"
            lines.append(line)
            if r["effects"]:
                lines.append(f"{'':5s}fixes most: {self._effects_text(r)}")
        if self.target:
            left = self.rows[-1]["range_shortfall"] if self.rows else float("nan")
            rng = ", ".join(f"{k} {_range_text(k, v, self.kind)}" for k, v in self.target.items())
            lines.append(f"target range: {rng}; left uncovered after these tests: {left:.3g} "
                         "(0: every target current reaches it)")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _range_text(name: str, bounds: tuple[float, float], kind: str) -> str:
    x, fx = _display_length(kind)
    unit, f = {"velocity": (f"{x}/s", fx), "amplitude": (x, fx), "stroke": (x, fx), "frequency": ("Hz", 1.0),
               "current": ("A", 1.0)}[name]
    lo, hi = bounds
    return f"{lo * f:.4g} to {hi * f:.4g} {unit}"


def _notes(info: _Information, kind: str) -> list[str]:
    load = KIND_UNITS[info.table.kind]["load"]
    noise = ", ".join(f"{s:.3g}" for s in info.noise)
    out = [f"a linearised prediction: the fit's exact Jacobian at the table's values, each candidate "
           f"simulated with the fitted model ({SIM_SAMPLES_PER_CYCLE} samples per cycle; counted as a record of "
           f"the fitted records' median length, {info.samples:.0f} samples, whatever its frequency), the fitted "
           f"data's RMSE as its noise ({noise} {load} per current)"
           + (f", the rig's moving average of {info.filter_cycles:g} cycle" if info.filter_cycles else
              f", the rig's moving average of {info.filter_seconds:g} s" if info.filter_seconds else "")
           + f"; a weak prior (relative standard deviation {PRIOR_RELATIVE_SD:g}) keeps unfixed values finite",
           "samples are treated as independent (as the fit's covariance does): filtered or correlated data "
           "make every standard error, today's and the predicted, optimistic alike"]
    wrong = list(info.diagnostics)  # values at bounds, degenerate or unsaturated shapes
    if wrong:
        out.append("the linearisation will be wrong here: " + "; ".join(wrong)
                   + " (a refit may move these values far from where they were differentiated)")
    poor = [b["label"] for b in _baseline(info, _State(info, info.matrix, info.ssr, info.n))
            if b["relative_se"] >= 1.0]
    if poor:
        out.append(f"relative standard error at or above 100 % today ({', '.join(poor)}): far from linear, "
                   "the predicted reductions there are indications, not figures")
    return out


def _baseline(info: _Information, state: _State) -> list[dict[str, Any]]:
    rel = state.relative_se()
    by_value = _by_value(info, rel)
    table = info.table
    out = []
    for (n, g), label, v, ref, r, rv in zip(info.slots, info.labels, info.values, info.reference, rel, by_value,
                                             strict=True):
        se_table = float(table.stderr[n][0 if g is None else g])
        out.append({"label": label, "value": float(v), "stderr": float(r * ref), "table_stderr": se_table,
                    "relative_se": float(rv)})
    return out


def make_plan(table: ParameterTable, records: RecordSet | Sequence[LoopRecord], *,
              candidates: Sequence[Candidate] | Mapping[str, Sequence[float]] | None = None,
              budget: int = 3, objective: str | Sequence[str] | None = None,
              target: str | Mapping[str, Any] | None = None, extrapolate: bool = False) -> TestPlan:
    """Rank candidate tests by what they add to a fitted table's identification.

    Parameters
    ----------
    table : ParameterTable
        A fitted table (its fit options, sharing and gauge are read from its metadata).
    records : RecordSet or sequence of LoopRecord
        The loops the table was fitted on (the same currents).
    candidates : sequence of Candidate or mapping, optional
        The candidate tests, or a grid ``{"amplitude": [...] [m or rad], "frequency": [...]
        [Hz], "current": [...] [A]}`` (keys left out from :func:`default_grid`); default
        :func:`candidate_grid`.
    budget : int
        Tests to choose (greedily, each given the ones before).
    objective : str or sequence of str, optional
        ``"params"`` (D-optimal on every free value), ``"envelope"`` (cover ``target``
        first) or parameter names (A-optimal on their relative variances); default
        ``"envelope"`` with a target, else ``"params"``.
    target : str or mapping, optional
        Operating range the tests should reach (:func:`parse_range`), e.g.
        ``"velocity=0.15,amplitude=0.01"`` (SI).
    extrapolate : bool
        Allow candidates at currents outside the table's range (their parameters from
        the table's current law continued).

    Returns
    -------
    TestPlan

    Raises
    ------
    InputError
        Bad arguments, loops that are not the table's, a table fitted with laws or ties.
    ExtrapolationError
        A candidate outside the table's currents without ``extrapolate``.
    """
    if not isinstance(budget, (int, np.integer)) or isinstance(budget, bool) or budget < 1:
        raise InputError(f"budget must be a whole number >= 1, got {budget!r}")
    target_d = parse_range(target)
    kind_name = objective if objective is not None else ("envelope" if target_d else "params")
    records = list(records)
    info = _information(table, records)
    kind, slots = _objective(kind_name, info, target_d)
    if candidates is None or isinstance(candidates, Mapping):
        cand_list = candidate_grid(table, records, candidates, target=target_d)
    else:
        cand_list = list(candidates)
        if not cand_list or not all(isinstance(c, Candidate) for c in cand_list):
            raise InputError("candidates: give Candidate objects or a grid mapping")
    cands = _candidate_information(info, cand_list, extrapolate)
    env = _envelope_rows(table) if target_d else None
    rows = _target_rows(table, target_d) if target_d else []
    chosen = _select(info, cands, budget, kind, slots, target_d, env, rows)
    label = kind if kind != "names" else "names: " + ", ".join(dict.fromkeys(info.slots[j][0] for j in slots))
    label = {"params": "params (D-optimal on all free values)",
             "envelope": "envelope (cover the target range, then D-optimal)"}.get(label, label + " (A-optimal)")
    units = KIND_UNITS[table.kind]
    return TestPlan(table.model_name, table.kind, label, chosen,
                    _baseline(info, _State(info, info.matrix, info.ssr, info.n)), target_d, len(cands),
                    _notes(info, kind), {"amplitude": units["amplitude"], "frequency": "Hz", "current": "A",
                                         "peak_velocity": units["velocity"], "information_gain": "nats",
                                         "load_ptp": units["load"]})


def plan_tests(table: ParameterTable, records: RecordSet | Sequence[LoopRecord], *,
               candidates: Sequence[Candidate] | Mapping[str, Sequence[float]] | None = None, budget: int = 3,
               objective: str | Sequence[str] | None = None, target: str | Mapping[str, Any] | None = None,
               extrapolate: bool = False) -> pd.DataFrame:
    """:func:`make_plan` as a DataFrame: one row per proposed test, SI (amplitude [m or rad],
    frequency [Hz], current [A], peak_velocity [m/s or rad/s], predicted effects); the
    notes and units in ``frame.attrs``."""
    return make_plan(table, records, candidates=candidates, budget=budget, objective=objective, target=target,
                     extrapolate=extrapolate).to_pandas()


def planned_inputs(table, plan: TestPlan, limit: int = 3) -> list:
    """The plan's first ``limit`` tests as :class:`mrid.envelope.TestedInput` (source ``"planned"``),
    for drawing over the envelope."""
    from .envelope import TestedInput

    centre = [0.5 * (table.envelope["envelope_displacement_min"][g] + table.envelope["envelope_displacement_max"][g])
              for g in range(table.currents.size)] if table.envelope is not None else [0.0] * table.currents.size
    out = []
    for r in plan.rows[:limit]:
        c = Candidate(r["amplitude"], r["frequency"], r["current"])
        mid = float(np.interp(c.current, table.currents, centre))
        x = np.array([mid - c.amplitude, mid + c.amplitude])
        inside = not table.envelope_excess(c.current, x, np.array([c.peak_velocity]), c.frequency)
        out.append(TestedInput(f"plan {r['rank']}", c.current, float(x[0]), float(x[1]),
                               c.peak_velocity, c.frequency, inside, "planned"))
    return out
