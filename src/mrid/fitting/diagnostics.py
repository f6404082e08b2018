"""Diagnostics that speak: what a fitted model misses, said in the user's parameter names.

Model-agnostic checks on the residuals (a record's mean residual beyond 3 standard
errors of the mean, a residual correlated with displacement or velocity beyond
:data:`MIN_CORRELATION`) and on the
values (a standard error above the value, a linear parameter at a bound); the model's
own checks (a degenerate hysteresis shape, a smoothing or yield scale outside the
data's range) come from its hook :meth:`mrid.models.HysteresisModel.fit_diagnostics`.

Residuals of hysteresis fits are strongly autocorrelated (a model error repeats every
cycle), so the standard error of their mean uses an effective sample size
``n_eff = n / (1 + 2 sum_k rho_k)``, the sum of the residual's autocorrelations over
its initial positive sequence (Geyer, Statist. Sci. 7 (1992) 473,
doi:10.1214/ss/1177011137); white noise gives ``n_eff = n``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..models.base import HysteresisModel

#: standard errors of the mean beyond which a record's mean residual is systematic
MEAN_SIGMAS = 3.0
#: a residual correlated with displacement or velocity beyond this (it explains more than
#: 9 % of the residual's variance) and beyond 3/sqrt(n) says the model misses a term
MIN_CORRELATION = 0.3


def effective_sample_size(e: np.ndarray) -> float:
    """``n / (1 + 2 sum rho_k)`` over the initial positive autocorrelations of ``e`` [samples]."""
    n = e.size
    d = e - e.mean()
    var = float(d @ d)
    if n < 4 or var == 0.0:
        return float(n)
    f = np.fft.rfft(d, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / var
    # Geyer's initial positive sequence: tau = -1 + 2 * sum_k (rho_2k + rho_2k+1) while positive
    m = n // 2
    pairs = acf[0:2 * m:2] + acf[1:2 * m:2]
    stop = int(np.argmax(pairs <= 0)) if np.any(pairs <= 0) else pairs.size
    tau = max(-1.0 + 2.0 * float(np.sum(pairs[:stop])), 1.0)
    return float(n) / tau


def _offset_hint(model_class: type[HysteresisModel], fixed: Mapping[str, float], shared: Sequence[str]) -> str:
    name = model_class.load_offset
    if name is None:
        return "the model misses an offset (it has no offset parameter)"
    if name in fixed:
        return f"the model misses an offset ({name} is fixed at {fixed[name]:g}; free it)"
    if name in shared:
        return (f"the offset differs between records ({name} is shared; --per-record f0 fits a zero per record, "
                f"e.g. per file, --per-current {name} one per current)")
    return "the model misses an offset"


def residual_warnings(records: Sequence[Any], model_class: type[HysteresisModel], fixed: Mapping[str, float],
                      shared: Sequence[str], load_unit: str) -> list[str]:
    """Systematic residuals of each record (:class:`~mrid.fitting.result.RecordFit`)."""
    out = []
    for r in records:
        m = r.mask
        e = (r.measured - r.predicted)[m]
        if e.size < 10:
            continue
        n_eff = effective_sample_size(e)
        mean, sd = float(e.mean()), float(e.std())
        sem = sd / np.sqrt(n_eff)
        label = f"{r.test} ({r.current:g} A)"
        if sd > 0 and abs(mean) > MEAN_SIGMAS * sem:
            out.append(f"{label}: systematic residual, mean {mean:+.4g} {load_unit} "
                       f"({abs(mean) / sem:.1f} standard errors of the mean, n_eff = {n_eff:.0f}): "
                       + _offset_hint(model_class, fixed, shared))
        # the regressor is deterministic: only the noise is random, and white noise gives |r| ~ 1/sqrt(n)
        limit = max(MIN_CORRELATION, MEAN_SIGMAS / np.sqrt(e.size))
        for what, series, term in (("displacement", r.displacement, "a stiffness"),
                                   ("velocity", r.velocity, "a velocity term")):
            s = series[m]
            if sd == 0 or np.ptp(s) == 0:
                continue
            rho = float(np.corrcoef(e, s)[0, 1])
            if abs(rho) > limit:
                out.append(f"{label}: residual correlated with {what} (r = {rho:+.2f}): "
                           f"the model misses {term}")
    return out


def value_warnings(values: Mapping[str, np.ndarray], stderr: Mapping[str, np.ndarray],
                   fixed: Mapping[str, float], linear_at_bounds: Sequence[str],
                   load_offset: str | None) -> list[str]:
    """Standard errors above the value, linear parameters at a bound."""
    out = [f"{label} is at a bound of its range" for label in linear_at_bounds]
    for n, v in values.items():
        if n in fixed or n == load_offset:  # an offset consistent with 0 is an answer: "no offset"
            continue
        se = stderr[n]
        bad = np.isfinite(se) & (se > np.abs(v))
        if bad.any():
            out.append(f"{n}: standard error exceeds the value at {int(bad.sum())} current(s): "
                       "poorly identified")
    return out


def data_scales(records: Sequence[Any], currents: np.ndarray) -> dict[str, np.ndarray]:
    """Per current: displacement amplitude, top |velocity|, median |step| of the fitted data.

    ``amplitude`` [rad or m] is the largest half peak-to-peak displacement of the
    records at that current, ``top_velocity`` [rad/s or m/s] the largest |velocity|,
    ``step`` [rad or m] the median displacement change between samples.
    """
    amp, top, step = (np.zeros(currents.size) for _ in range(3))
    for r in records:
        g = int(np.argmin(np.abs(currents - r.current)))
        x, v = r.displacement[r.mask], r.velocity[r.mask]
        amp[g] = max(amp[g], 0.5 * float(np.ptp(x)))
        top[g] = max(top[g], float(np.max(np.abs(v))))
        dx = np.abs(np.diff(x))
        step[g] = max(step[g], float(np.median(dx[dx > 0])) if np.any(dx > 0) else 0.0)
    return {"amplitude": amp, "top_velocity": top, "step": step}
