"""Cycle segmentation of periodic loop records.

:func:`segment_cycles` cuts a record into excitation cycles at the upward crossings
of the displacement's mean level, interpolated between samples, so a non-integer
number of samples per cycle is handled exactly.  A Schmitt trigger (hysteresis
band around the level) makes the crossings robust to noise and to quantised
encoders; the level is the mean over whole cycles, so DC offsets do not matter.

Excluded, each with its reason: the samples before the first and after the last
boundary (incomplete cycles), the first full cycle (the transient), cycles whose
amplitude is well below the record's (ramp-in / ramp-out) and cycles whose
duration is far from the period (irregular).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import SegmentationError
from .record import LoopRecord

#: half-width of the trigger band, as a fraction of the robust amplitude
HYSTERESIS = 0.1
#: a cycle whose amplitude is below (1 - RAMP_TOLERANCE) times the record's is a ramp
RAMP_TOLERANCE = 0.1
#: a cycle whose duration differs from the median by more than this fraction is irregular
PERIOD_TOLERANCE = 0.2


@dataclass(frozen=True)
class Cycle:
    """One cycle between two boundaries (upward crossings of the mean level).

    Attributes
    ----------
    index : int
        0-based index among the record's full cycles.
    t_start, t_end : float
        Interpolated boundary times [s].
    k_start, k_end : int
        The cycle's samples are ``k_start + 1 .. k_end`` (inclusive); the boundary
        points lie between samples ``k`` and ``k + 1``.
    amplitude : float
        Half peak-to-peak displacement of the cycle [rad] or [m]; the peaks are
        refined by a parabola through the three samples around each extremum.
    steady : bool
        Used for energy (not excluded).
    reason : str
        Why the cycle is excluded; empty when steady.
    """

    index: int
    t_start: float
    t_end: float
    k_start: int
    k_end: int
    amplitude: float
    steady: bool
    reason: str = ""

    @property
    def duration(self) -> float:
        """Cycle duration [s]."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class Segmentation:
    """Cycles of one record, with the exclusions and the estimated test conditions.

    Attributes
    ----------
    record : LoopRecord
        The segmented record.
    level : float
        Mean displacement level of the crossings [rad] or [m].
    frequency : float
        Excitation frequency [Hz]: the record's when given, else estimated.
    frequency_source : {"given", "estimated"}
        Where ``frequency`` comes from.
    boundary_time, boundary_displacement, boundary_load : ndarray
        Boundary points [s], [rad|m], [N*m|N]: interpolated between samples; at the
        record's ends extrapolated by at most 1.5 sample intervals when the record
        starts or stops right at a crossing.
    cycles : tuple of Cycle
        Every full cycle, steady or excluded.
    """

    record: LoopRecord
    level: float
    frequency: float
    frequency_source: str
    boundary_time: np.ndarray
    boundary_displacement: np.ndarray
    boundary_load: np.ndarray
    cycles: tuple[Cycle, ...]

    @property
    def steady(self) -> tuple[Cycle, ...]:
        """The cycles used for energy."""
        return tuple(c for c in self.cycles if c.steady)

    @property
    def amplitude(self) -> float:
        """Mean half peak-to-peak displacement of the steady cycles [rad] or [m]."""
        return float(np.mean([c.amplitude for c in self.steady]))

    @property
    def measured_frequency(self) -> float:
        """1 / mean duration of the steady cycles [Hz]."""
        return float(1.0 / np.mean([c.duration for c in self.steady]))

    @property
    def exclusions(self) -> list[str]:
        """Every exclusion with its reason, in time order."""
        t = self.record.time
        out = []
        if self.boundary_time[0] > t[0]:
            out.append(f"{t[0]:.6g}-{self.boundary_time[0]:.6g} s before the first boundary: "
                       "incomplete cycle")
        out += [f"cycle {c.index} ({c.t_start:.6g}-{c.t_end:.6g} s): {c.reason}"
                for c in self.cycles if not c.steady]
        if self.boundary_time[-1] < t[-1]:
            out.append(f"{self.boundary_time[-1]:.6g}-{t[-1]:.6g} s after the last boundary: "
                       "incomplete cycle")
        return out

    def loop(self, cycle: Cycle | int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time [s], displacement and load of one cycle, boundary points included.

        The first and last points are the interpolated boundaries, so the polygon
        (displacement, load) closes exactly at the crossing level.
        """
        c = self.cycles[cycle] if isinstance(cycle, int) else cycle
        r = self.record
        i = c.index
        sl = slice(c.k_start + 1, c.k_end + 1)

        def cat(b: np.ndarray, a: np.ndarray) -> np.ndarray:
            return np.concatenate(([b[i]], a[sl], [b[i + 1]]))

        return (cat(self.boundary_time, r.time), cat(self.boundary_displacement, r.displacement),
                cat(self.boundary_load, r.load))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {"test": self.record.test, "current": self.record.current,
                "frequency": self.frequency, "frequency_source": self.frequency_source,
                "level": self.level, "cycles": len(self.cycles), "steady": len(self.steady),
                "exclusions": self.exclusions}

    def report(self) -> str:
        """A few lines of text: conditions, cycles used, exclusions."""
        u = self.record.units
        lines = [f"record {self.record.test!r} at {self.record.current:g} A: "
                 f"f = {self.frequency:.6g} Hz ({self.frequency_source}), "
                 f"{len(self.steady)} of {len(self.cycles)} full cycles used, "
                 f"amplitude {self.amplitude:.6g} {u['displacement']}"]
        lines += [f"  excluded: {e}" for e in self.exclusions]
        return "\n".join(lines)


def _uniform(time: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    dt = np.diff(time)
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) > 0.01 * step:
        grid = time[0] + step * np.arange(int((time[-1] - time[0]) / step) + 1)
        x = np.interp(grid, time, x)
    return x, step


def estimate_frequency(time: np.ndarray, displacement: np.ndarray) -> float:
    """Excitation frequency from the FFT peak of the detrended displacement [Hz].

    The peak bin of the Hann-windowed, zero-padded spectrum is refined by a parabola
    through the log magnitudes of the three bins around it.

    Parameters
    ----------
    time : ndarray
        Sample times [s], increasing (resampled to uniform if needed).
    displacement : ndarray
        Displacement [rad] or [m].

    Returns
    -------
    float
        Frequency [Hz]; 0.0 when the displacement is constant.
    """
    x, step = _uniform(np.asarray(time, float), np.asarray(displacement, float))
    stride = max(1, x.shape[0] // (1 << 20))
    if stride > 1:  # long records: a decimated copy is enough for the peak
        x = x[::stride]
        step *= stride
    n = x.shape[0]
    if n < 4:
        return 0.0
    s = np.arange(n, dtype=float)
    x = x - np.polyval(np.polyfit(s, x, 1), s)
    if not np.any(x):
        return 0.0
    nfft = 1 << int(np.ceil(np.log2(4 * n)))
    spec = np.abs(np.fft.rfft(x * np.hanning(n), nfft))
    k = int(np.argmax(spec[1:])) + 1
    delta = 0.0
    if 1 <= k < spec.shape[0] - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        den = a - 2 * b + c
        if den < 0:
            delta = 0.5 * (a - c) / den
    return float((k + delta) / (nfft * step))


def _upward_crossings(x: np.ndarray, level: float, h: float) -> list[int]:
    """Indices k with x[k] < level <= x[k+1] at each low->high transition of the trigger."""
    state = np.zeros(x.shape[0], dtype=np.int8)
    state[x < level - h] = -1
    state[x > level + h] = 1
    nz = np.flatnonzero(state)
    if nz.size == 0:
        return []
    s = state[nz]
    # transitions low -> high between consecutive armed samples
    ups = np.flatnonzero((s[:-1] == -1) & (s[1:] == 1))
    out = []
    below = x < level
    for u in ups:
        i0, j = int(nz[u]), int(nz[u + 1])
        w = below[i0:j] & ~below[i0 + 1:j + 1]
        ks = np.flatnonzero(w)
        out.append(i0 + int(ks[-1]))
    # the record may start on the rising stretch before the first high state
    if s[0] == 1:
        j = int(nz[0])
        w = below[:j] & ~below[1:j + 1]
        ks = np.flatnonzero(w)
        out.insert(0, int(ks[-1]) if ks.size else -1)
    # ... or end on the rising stretch after the last low state
    if s[-1] == -1:
        i0 = int(nz[-1])
        w = below[i0:-1] & ~below[i0 + 1:]
        ks = np.flatnonzero(w)
        out.append(i0 + int(ks[-1]) if ks.size else x.shape[0] - 1)
    return out


def _boundary(t: np.ndarray, x: np.ndarray, y: np.ndarray, k: int, level: float
              ) -> tuple[float, float, float] | None:
    """Crossing point between samples k and k+1 (k = -1 or n-1: extrapolated <= 1 step)."""
    n = t.shape[0]
    if k == -1:
        a, b = 0, 1
    elif k == n - 1:
        a, b = n - 2, n - 1
    else:
        a, b = k, k + 1
    dx = x[b] - x[a]
    if dx <= 0:
        return None
    s = (level - x[a]) / dx
    if k == -1 and not (-1.5 <= s <= 0.0):
        return None
    if k == n - 1 and not (1.0 <= s <= 2.5):
        return None
    tc = t[a] + s * (t[b] - t[a])
    yc = y[a] + s * (y[b] - y[a])
    return float(tc), float(level), float(yc)


def _extremum(x: np.ndarray, a: int, b: int, sign: float) -> float:
    """Max (sign=1) or min (sign=-1) of x[a:b], refined by a parabola through 3 samples.

    The vertex offset is limited to half a sample, so a quantised plateau (equal
    samples) gives the sample value.
    """
    seg = sign * x[a:b]
    if seg.size == 0:
        return -np.inf * sign
    j = int(np.argmax(seg))
    peak = float(seg[j])
    if 0 < j < seg.size - 1:
        y0, y1, y2 = float(seg[j - 1]), peak, float(seg[j + 1])
        den = y0 - 2 * y1 + y2
        if den < 0:
            d = 0.5 * (y0 - y2) / den
            if abs(d) <= 0.5:
                peak = y1 - 0.25 * (y0 - y2) * d
    return sign * peak


def _trigger(x: np.ndarray, hysteresis: float, name: str) -> tuple[float, float]:
    """First crossing level and Schmitt half-band [displacement unit].

    The band is the larger of ``hysteresis`` times the robust amplitude and 3 sigma of
    the sample noise (robust sigma from second differences), at most half the amplitude.
    """
    lo, hi = np.percentile(x, [0.5, 99.5])
    robust_amp = 0.5 * (hi - lo)
    if not robust_amp > 1e-12 * max(1.0, abs(hi), abs(lo)):
        raise SegmentationError(f"{name}: zero displacement amplitude (no cycles to analyse)")
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    sigma = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / np.sqrt(6.0) if d2.size else 0.0
    h = min(max(hysteresis * robust_amp, 3.0 * sigma), 0.5 * robust_amp)
    return float(0.5 * (hi + lo)), h


def _crossings(t: np.ndarray, x: np.ndarray, level: float, h: float,
               f_hint: float | None) -> tuple[float, list[int]]:
    """Refined level and upward crossings, at most one per half period of ``f_hint``."""
    ks = _upward_crossings(x, level, h)
    if len(ks) >= 2:
        # refine the level as the mean over the whole cycles, then recross
        a, b = max(ks[0], 0), min(ks[-1], x.shape[0] - 1)
        if b > a:
            level = float(np.mean(x[a:b + 1]))
            ks = _upward_crossings(x, level, h)
    if f_hint and f_hint > 0 and len(ks) > 1:
        # noise larger than the trigger band can add crossings: keep one per half period
        kept = [ks[0]]
        for k in ks[1:]:
            if t[min(max(k, 0), t.shape[0] - 1)] - t[min(max(kept[-1], 0), t.shape[0] - 1)] \
                    >= 0.5 / f_hint:
                kept.append(k)
        ks = kept
    return level, ks


def _classify(x: np.ndarray, kb: np.ndarray, bt: np.ndarray, bx: np.ndarray,
              transient_cycles: int, ramp_tolerance: float,
              period_tolerance: float) -> list[Cycle]:
    """Full cycles between boundaries, each steady or excluded with its reason."""
    durations = np.diff(bt)
    median_period = float(np.median(durations))
    amps = []
    for i in range(len(kb) - 1):
        a, b = kb[i] + 1, kb[i + 1] + 1
        mx = max(_extremum(x, a, b, 1.0), bx[i], bx[i + 1])
        mn = min(_extremum(x, a, b, -1.0), bx[i], bx[i + 1])
        amps.append(0.5 * (mx - mn))
    amps_arr = np.array(amps)
    ref_amp = float(np.median(amps_arr))
    cycles = []
    for i, (amp, dur) in enumerate(zip(amps_arr, durations, strict=True)):
        reason = ""
        if i < transient_cycles:
            reason = "transient (first cycle)" if transient_cycles == 1 else "transient"
        elif amp < (1.0 - ramp_tolerance) * ref_amp:
            reason = f"ramp (amplitude {100 * amp / ref_amp:.0f}% of the record's)"
        elif abs(dur - median_period) > period_tolerance * median_period:
            reason = f"irregular (duration {dur:.6g} s, period {median_period:.6g} s)"
        cycles.append(Cycle(index=i, t_start=float(bt[i]), t_end=float(bt[i + 1]),
                            k_start=int(kb[i]), k_end=int(kb[i + 1]), amplitude=float(amp),
                            steady=not reason, reason=reason))
    return cycles


def segment_cycles(record: LoopRecord, *, frequency: float | None = None,
                   transient_cycles: int = 1, hysteresis: float = HYSTERESIS,
                   ramp_tolerance: float = RAMP_TOLERANCE,
                   period_tolerance: float = PERIOD_TOLERANCE) -> Segmentation:
    """Cut a record into cycles at the upward crossings of its mean displacement.

    Parameters
    ----------
    record : LoopRecord
        The record.
    frequency : float, optional
        Excitation frequency [Hz]; default the record's, else estimated from the
        data (FFT peak, then the mean period between crossings).
    transient_cycles : int
        Number of leading full cycles excluded as transient (default 1).
    hysteresis : float
        Half-width of the trigger band as a fraction of the robust amplitude; widened
        to 3 standard deviations of the sample noise when that is larger (at most
        half the amplitude) [1].
    ramp_tolerance : float
        Cycles with an amplitude below ``(1 - ramp_tolerance)`` times the median
        cycle amplitude are excluded as ramp-in/ramp-out [1].
    period_tolerance : float
        Cycles whose duration differs from the median by more than this fraction
        are excluded as irregular [1].

    Returns
    -------
    Segmentation

    Raises
    ------
    SegmentationError
        Zero amplitude, a record shorter than one full cycle, or no steady cycle
        left after the exclusions; the message names the record.
    """
    if transient_cycles < 0:
        raise ValueError("transient_cycles must be >= 0")
    t, x, y = record.time, record.displacement, record.load
    name = f"{record.source}"
    level, h = _trigger(x, hysteresis, name)
    f_hint = frequency if frequency is not None else record.frequency
    if f_hint is None:
        f_hint = estimate_frequency(t, x)
    level, ks = _crossings(t, x, level, h, f_hint)
    points = [(k, p) for k in ks if (p := _boundary(t, x, y, k, level)) is not None]
    if len(points) < 2:
        raise SegmentationError(
            f"{name}: shorter than one full cycle ({len(points)} upward crossing(s) of the "
            f"mean displacement in {t[-1] - t[0]:.6g} s)")
    kb = np.array([k for k, _ in points])
    bt = np.array([p[0] for _, p in points])
    bx = np.array([p[1] for _, p in points])
    by = np.array([p[2] for _, p in points])
    cycles = _classify(x, kb, bt, bx, transient_cycles, ramp_tolerance, period_tolerance)
    steady = [c for c in cycles if c.steady]
    if not steady:
        why = "; ".join(f"cycle {c.index}: {c.reason}" for c in cycles)
        raise SegmentationError(f"{name}: no steady cycle left ({len(cycles)} full cycle(s): "
                                f"{why})")
    if frequency is None:
        frequency = record.frequency
    source = "given"
    if frequency is None:
        source = "estimated"
        frequency = 1.0 / float(np.mean([c.duration for c in steady]))
    return Segmentation(record=record, level=float(level), frequency=float(frequency),
                        frequency_source=source, boundary_time=bt, boundary_displacement=bx,
                        boundary_load=by, cycles=tuple(cycles))
