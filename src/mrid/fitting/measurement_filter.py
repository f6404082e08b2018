"""The moving average a rig's software applied to the measured loops, applied to the model too.

Many rigs (and many authors) smooth their loops with a causal moving average over a
fixed time or a fixed fraction of the excitation period, on displacement and load
alike; the UTFSM tests went through one over a tenth of the period.  Such a filter
leaves a straight line (a dashpot, a spring) as it was, but it rounds every sharp
corner of the hysteresis by a tenth of a cycle, in displacement and in velocity,
whatever the frequency.  A model driven by the filtered displacement and compared with
the filtered load is then asked to reproduce the filter's corners: the fit bends its
shape parameters to do so (on the UTFSM tests, a Bouc-Wen shape whose unloading branch
is tens of times stiffer than its loading one), and that shape does not carry over to
another frequency.

So the model's output goes through the same filter before it meets the measurement.
With ``x_m = H x`` and ``F_m = H F(x)`` for a causal moving average ``H`` of width W,
both are the centred moving average ``C`` delayed by W/2; in the delayed time base
``x_m = C x`` and ``F_m = C F(x)``.  The model is driven by ``x_m`` (for a sine,
``C x`` is ``x`` scaled by sinc(W f) = 0.984 at W = T/10, the same for every test, so
the fitted device absorbs it the same way everywhere) and its output is smoothed by
``C``.  ``C`` is linear, so the linear parameters stay linear (every design column is
filtered) and the exact Jacobian is filtered the same way.

The last W/2 of a record has no future samples for ``C``: those samples are left out
of the residual, like the burn-in at the start.  The identified model is the device,
unfiltered: the closed-loop validator and ``ParameterTable.model`` never filter.

Widths: ``"0.1cycle"`` (a fraction of the record's period: its nominal frequency, else
the estimated one), ``"25ms"``, ``"0.025s"`` or a bare number of seconds.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..exceptions import InputError

#: LoopRecord.metadata key a reader or converter sets when the file's loops were smoothed
METADATA_KEY = "moving_average"
_SPEC = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(cycles?|ms|s)?\s*$")


@dataclass(frozen=True)
class MovingAverage:
    """A moving-average width: ``value`` seconds (``unit="s"``) or periods (``unit="cycle"``)."""

    value: float
    unit: str = "s"

    def seconds(self, frequency: float | None) -> float:
        """The width in seconds for a record of this excitation frequency [Hz]."""
        if self.unit == "s":
            return self.value
        if not frequency:
            raise InputError(f"moving average of {self.value:g} cycle needs the record's frequency, "
                             "which is neither given nor estimable")
        return self.value / frequency

    def __str__(self) -> str:
        return f"{self.value:g}{'cycle' if self.unit == 'cycle' else 's'}"


def parse_moving_average(spec: object, what: str = "moving_average") -> MovingAverage | None:
    """A width from ``"0.1cycle"``, ``"25ms"``, ``"0.025s"``, ``0.025`` (seconds); None for
    ``None``/``"none"``/0.  ``what`` names the argument in the error."""
    if spec is None or isinstance(spec, MovingAverage):
        return spec
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        value, unit = float(spec), "s"
    else:
        text = str(spec).strip().lower()
        if text in ("none", "0", ""):
            return None
        m = _SPEC.match(text)
        if not m:
            raise InputError(f"{what}: {spec!r} is not a width (e.g. '0.1cycle', '25ms', '0.025s')")
        value, unit = float(m.group(1)), (m.group(2) or "s")
        if unit == "ms":
            value, unit = value * 1e-3, "s"
        unit = "cycle" if unit.startswith("cycle") else "s"
    if not math.isfinite(value) or value < 0:
        raise InputError(f"{what}: the width must be a finite number >= 0, got {spec!r}")
    if unit == "cycle" and value > 1:
        raise InputError(f"{what}: {spec!r} is wider than a cycle; a loop filtered so is no loop")
    return MovingAverage(value, unit) if value > 0 else None


def centred_moving_average(values: np.ndarray, width: float) -> np.ndarray:
    """Centred moving average of ``width`` samples along axis 0 (any shape after it).

    A width that is not an odd integer is honoured exactly as a trapezoid: the
    2m + 1 central samples with weight 1 and the two next ones with the fraction left
    (m = floor((width - 1) / 2)), so the filter stays centred for even and fractional
    widths.  Ends are padded with the end values; callers leave the half-width at the
    ends out of any comparison.  O(n) through cumulative sums, whatever the width.
    """
    a = np.asarray(values, dtype=float)
    if width <= 1.0 or a.shape[0] < 2:
        return a.copy()
    m = int((width - 1.0) // 2)
    frac = (width - (2 * m + 1)) / 2.0
    pad = m + 1
    padded = np.concatenate([np.repeat(a[:1], pad, axis=0), a, np.repeat(a[-1:], pad, axis=0)])
    cs = np.concatenate([np.zeros((1, *a.shape[1:])), np.cumsum(padded, axis=0)])
    n = a.shape[0]
    centre = cs[pad + m + 1: pad + m + 1 + n] - cs[pad - m: pad - m + n]
    out = centre
    if frac > 0:
        out = out + frac * (padded[pad - m - 1: pad - m - 1 + n] + padded[pad + m + 1: pad + m + 1 + n])
    return out / width


def half_width(width: float) -> int:
    """Samples at each end whose centred average reaches past the record."""
    return 0 if width <= 1.0 else int(math.ceil((width - 1.0) / 2.0))
