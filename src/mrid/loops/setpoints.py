"""Records from a measured coil current: consecutive samples near one setpoint.

A rig logs the coil current it measures, a few mA of noise around each setpoint,
not the setpoint.  :func:`group_setpoints` cuts such a trace into runs of
consecutive samples within a tolerance of the run's running mean; runs shorter
than ``min_samples`` (the ramp between two setpoints) join the run that follows.
A record's current is the median of its samples.

Convention: the tolerance defaults to 2 % of the current range or 5 mA, whichever
is larger (:func:`default_tolerance`).  A record whose current drifts by more than
half the tolerance from its first to its last tenth, or whose samples spread
(0.5 to 99.5 percentile) over more than the tolerance, is reported by a warning on
the ``mrid`` logger; a current that wanders (drifts by more than the tolerance
within a record, or spends more than 10 % of the samples between setpoints) is an
error: it has no setpoints to group by.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..exceptions import LoopFormatError

log = logging.getLogger("mrid")

#: samples a run needs to count as a setpoint; shorter runs are ramps between setpoints
MIN_SAMPLES = 20
#: consecutive samples beyond the tolerance that start a new setpoint (noise spikes do not)
PERSIST = 3
#: largest share of samples allowed in ramps between setpoints
MAX_TRANSITION_SHARE = 0.10
#: a test whose command has more setpoint runs than this, or whose runs last less than
#: MIN_SETPOINT_SECONDS in the median, is a varying-command test (``--command auto``)
MAX_SETPOINT_RUNS = 32
#: median duration of a setpoint run below which the command counts as varying [s]
MIN_SETPOINT_SECONDS = 0.5


class WanderingCurrent(LoopFormatError):
    """The current has no setpoints to group by (it drifts or ramps within a record)."""


@dataclass(frozen=True)
class Setpoint:
    """One run of samples at one current setpoint.

    Attributes
    ----------
    start, stop : int
        Sample range ``[start, stop)`` of the run.
    current : float
        Median current of the run [A].
    spread : float
        0.5-99.5 percentile range of the run's current [A].
    drift : float
        Median of the last tenth minus median of the first tenth [A].
    """

    start: int
    stop: int
    current: float
    spread: float
    drift: float


def default_tolerance(current: np.ndarray) -> float:
    """Default grouping tolerance [A]: 2 % of the current range or 5 mA, whichever is larger."""
    span = float(current.max() - current.min()) if current.size else 0.0
    return max(0.02 * span, 0.005)


def _merge_ramps(starts: np.ndarray, n: int, min_samples: int) -> tuple[np.ndarray, int]:
    """Join runs shorter than ``min_samples`` to the run after them (the last to the one before)."""
    edges = np.append(starts, n)
    lengths = np.diff(edges)
    long = lengths >= min_samples
    if not long.any():
        return np.array([0]), n
    kept = starts[long]
    kept[0] = 0  # ramps before the first setpoint belong to it
    return kept, int(lengths[~long].sum())


def _describe(current: np.ndarray, a: int, b: int) -> Setpoint:
    run = current[a:b]
    n = run.shape[0]
    part = np.partition(run, [(n - 1) // 2, n // 2])
    median = float(np.mean(part[[(n - 1) // 2, n // 2]]))  # exactly np.median(run)
    # spread and drift only decide warnings: from an evenly strided sample of <= 20000
    sub = run[::max(1, n // 20_000)]
    lo, hi = np.percentile(sub, [0.5, 99.5])
    tenth = max(1, sub.shape[0] // 10)
    drift = float(np.median(sub[-tenth:]) - np.median(sub[:tenth]))
    return Setpoint(a, b, median, float(hi - lo), drift)


def _clean_steps(current: np.ndarray, tol: float) -> list[Setpoint] | None:
    """Runs of a noise-free current (constant between steps larger than ``tol``), else None."""
    head = current[:10_001]
    if 2 * np.count_nonzero(head[1:] != head[:-1]) > head.shape[0]:  # noisy from the start
        return None
    steps = np.flatnonzero(current[1:] != current[:-1]) + 1
    if 2 * steps.shape[0] > current.shape[0]:  # changes at most samples: a measured current
        return None
    if np.any(np.abs(current[steps] - current[steps - 1]) <= tol):
        return None
    edges = np.concatenate(([0], steps, [current.shape[0]]))
    return [Setpoint(int(a), int(b), float(current[a]), 0.0, 0.0)
            for a, b in zip(edges[:-1], edges[1:], strict=True)]


def group_setpoints(current: np.ndarray, tolerance: float | None = None, *, where: str = "current",
                    line0: int = 0, min_samples: int = MIN_SAMPLES, warn: bool = True) -> list[Setpoint]:
    """Cut a measured current trace into setpoint runs.

    Parameters
    ----------
    current : ndarray
        Measured coil current, one value per sample, in file order [A].
    tolerance : float, optional
        Largest distance of a sample from its run's running mean [A]; default
        :func:`default_tolerance`.
    where : str
        File (and record) for messages.
    line0 : int
        File line of sample 0, for messages.
    min_samples : int
        Runs shorter than this are ramps between setpoints.
    warn : bool
        Log drift and spread warnings (False: a probe, :func:`command_varies`).

    Returns
    -------
    list of Setpoint
        In sample order.

    Raises
    ------
    LoopFormatError
        The current wanders: a run drifts by more than the tolerance, or more than
        10 % of the samples lie on ramps between setpoints.
    """
    current = np.ascontiguousarray(current, dtype=float)
    n = current.shape[0]
    tol = default_tolerance(current) if tolerance is None else float(tolerance)
    if not (np.isfinite(tol) and tol > 0):
        raise LoopFormatError(f"{where}: current tolerance must be positive, got {tolerance!r}")
    if n == 0:
        return []
    clean = _clean_steps(current, tol)
    if clean is not None:
        return clean
    from ._setpoint_kernel import setpoint_starts  # numba, imported only for a measured current

    starts, ramp_samples = _merge_ramps(setpoint_starts(current, tol, PERSIST), n,
                                        min(min_samples, max(2, n // 2)))
    if ramp_samples > MAX_TRANSITION_SHARE * n:
        raise WanderingCurrent(
            f"{where}: the current wanders between setpoints: {ramp_samples} of {n} samples "
            f"lie on no plateau within +/-{tol:.3g} A; give a test column, a wider "
            "--current-tolerance, or one file per current (or --command varying to fit it as a varying command)")
    edges = np.append(starts, n)
    runs = [_describe(current, int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    for s in runs:
        lines = f"lines {s.start + line0}-{s.stop - 1 + line0}"
        if abs(s.drift) > tol:
            raise WanderingCurrent(
                f"{where}: the current wanders between setpoints: on {lines} it drifts "
                f"{s.drift:+.3g} A (tolerance {tol:.3g} A); give a test column, a wider "
                "--current-tolerance, or one file per current (or --command varying to fit it as a varying "
                "command)")
        if not warn:
            continue
        if abs(s.drift) > tol / 2:
            log.warning("%s: %s: the current drifts %+.3g A across the record (tolerance %.3g A)",
                        where, lines, s.drift, tol)
        if s.spread > tol:
            log.warning("%s: %s: the current varies by %.3g A within the record (tolerance "
                        "%.3g A); its current is the median, %.6g A", where, lines, s.spread,
                        tol, s.current)
    return runs


def command_varies(current: np.ndarray, time: np.ndarray | None, tolerance: float | None = None, *,
                   where: str = "current", line0: int = 0) -> bool:
    """True when a test's command is not a few setpoints (``--command auto``, issue 20).

    Varying: the trace wanders (:func:`group_setpoints` refuses it), or it switches
    between more than :data:`MAX_SETPOINT_RUNS` setpoints along one continuous time axis
    (e.g. Spencer et al.'s random 0-2.25 V every few milliseconds).  A setpoint test (one
    current per record, a staircase of a few, or setpoints whose time restarts at each) is
    not; a short telegraph command of a few switches reads as setpoints unless
    ``--command varying`` says otherwise.
    """
    try:
        runs = group_setpoints(current, tolerance, where=where, line0=line0, warn=False)
    except WanderingCurrent:
        return True
    continuous = time is None or bool(np.all(np.diff(time) > 0))
    return continuous and len(runs) > MAX_SETPOINT_RUNS


def switching(runs: list[Setpoint], time: np.ndarray | None, *, count: bool = True) -> str | None:
    """Why setpoint runs are a switching command (too many, or held too briefly), else None.

    ``count=False`` judges the holds only (many long setpoints are a staircase a user may
    ask to cut, ``--command setpoints``)."""
    if count and len(runs) > MAX_SETPOINT_RUNS:
        return f"it holds {len(runs)} setpoints (more than {MAX_SETPOINT_RUNS})"
    if time is not None and len(runs) > 1:
        held = float(np.median([time[r.stop - 1] - time[r.start] for r in runs]))
        if held < MIN_SETPOINT_SECONDS:
            return f"its setpoints last {held:.3g} s in the median (less than {MIN_SETPOINT_SECONDS:g} s)"
    return None
