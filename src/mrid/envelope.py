"""Operating envelope of a fitted table: the excitations its parameters were fitted on.

A table fitted on sine tests up to 94 mm/s says nothing reliable at 140 mm/s.  The
envelope records, per current, the fitted data's displacement range [rad or m], peak
velocity [rad/s or m/s] and excitation-frequency range [Hz]; :func:`envelope_excess`
names what an input does outside it by more than :data:`ENVELOPE_TOLERANCE`.

Convention: an input leaves the envelope when its displacement range reaches beyond
the fitted range by more than 10 % of the fitted range's width on either side, its
peak |velocity| exceeds 1.1 x the fitted peak, or its frequency lies outside
[f_min / 1.1, 1.1 f_max].  For a rotary device (no end stops: an angle offset changes
nothing in the models) the displacement check compares the swept span (max - min)
with 1.1 x the fitted span instead of absolute angles.  Between tabulated currents the envelope is the union of
the two neighbouring rows (the fitted data nearest in current); outside the table,
the end row.  A non-periodic input (no clear frequency) is not checked in frequency.

A model from :meth:`mrid.tables.ParameterTable.model` carries the envelope at its
current (:class:`ModelEnvelope`, the model's ``envelope`` attribute) and warns when
its ``torque``/``force`` is evaluated beyond it; a model built directly carries none.
:func:`mrid.device.simulate` (``table.simulate``) checks a current history with
:func:`warn_history`, one line per setpoint; ``MRDevice.step`` does not check.
"""

from __future__ import annotations

import functools
import os
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from numpy.typing import ArrayLike

    from .tables import ParameterTable

#: relative margin before an input counts as outside the envelope [-]
ENVELOPE_TOLERANCE = 0.10

#: table column -> (quantity, unit by kind) for every envelope field
ENVELOPE_COLUMNS: dict[str, dict[str, str]] = {
    "envelope_displacement_min": {"rotary": "rad", "linear": "m"},
    "envelope_displacement_max": {"rotary": "rad", "linear": "m"},
    "envelope_velocity_peak": {"rotary": "rad/s", "linear": "m/s"},
    "envelope_frequency_min": {"rotary": "Hz", "linear": "Hz"},
    "envelope_frequency_max": {"rotary": "Hz", "linear": "Hz"},
}


class EnvelopeWarning(UserWarning):
    """An input outside the operating envelope a table was fitted on (a prediction there is an extrapolation)."""


def envelope_from_records(records: Sequence, currents: np.ndarray,
                          frequencies: Sequence[float | None] | None = None) -> dict[str, np.ndarray]:
    """Per-current envelope of fitted records.

    Parameters
    ----------
    records : sequence
        Objects with ``current`` [A], ``displacement`` [rad or m] and ``velocity``
        [rad/s or m/s] arrays, and ``time`` [s] (loop records or fitted records).
    currents : ndarray
        The table's currents [A]; every current must have at least one record.
    frequencies : sequence, optional
        Excitation frequency of each record [Hz]; estimated from the displacement
        (FFT peak) when omitted or None.

    Returns
    -------
    dict of str to ndarray
        One array per :data:`ENVELOPE_COLUMNS` entry, one value per current.
    """
    from .loops.cycles import estimate_frequency

    freqs = list(frequencies) if frequencies is not None else [None] * len(records)
    out = {name: np.full(currents.size, np.nan) for name in ENVELOPE_COLUMNS}
    for g, cur in enumerate(currents):
        rows = [(r, f) for r, f in zip(records, freqs, strict=True)
                if np.isclose(r.current, cur, rtol=0, atol=1e-9)]
        if not rows:
            continue
        xs = np.concatenate([np.asarray(r.displacement, float) for r, _ in rows])
        vs = np.concatenate([np.abs(np.asarray(r.velocity, float)) for r, _ in rows])
        fs = [f if f else estimate_frequency(r.time, r.displacement) for r, f in rows]
        fs = [f for f in fs if f and np.isfinite(f) and f > 0]
        out["envelope_displacement_min"][g] = float(xs.min())
        out["envelope_displacement_max"][g] = float(xs.max())
        out["envelope_velocity_peak"][g] = float(vs.max())
        if fs:
            out["envelope_frequency_min"][g] = float(min(fs))
            out["envelope_frequency_max"][g] = float(max(fs))
    return out


def envelope_at(envelope: Mapping[str, np.ndarray], currents: np.ndarray, current: float) -> dict[str, float]:
    """The envelope at ``current`` [A]: the union of the neighbouring rows (the end row outside)."""
    k = int(np.searchsorted(currents, current))
    rows = [j for j in (k - 1, k) if 0 <= j < currents.size]
    if k < currents.size and np.isclose(currents[k], current, rtol=0, atol=1e-9):
        rows = [k]
    pick = {name: np.asarray(envelope[name])[rows] for name in ENVELOPE_COLUMNS}
    # a column a table leaves empty (null) gives NaN: that quantity is not checked
    return {"envelope_displacement_min": _nan_reduce(np.nanmin, pick["envelope_displacement_min"]),
            "envelope_displacement_max": _nan_reduce(np.nanmax, pick["envelope_displacement_max"]),
            "envelope_velocity_peak": _nan_reduce(np.nanmax, pick["envelope_velocity_peak"]),
            "envelope_frequency_min": _nan_reduce(np.nanmin, pick["envelope_frequency_min"]),
            "envelope_frequency_max": _nan_reduce(np.nanmax, pick["envelope_frequency_max"])}


def _nan_reduce(func: Callable[[np.ndarray], Any], values: np.ndarray) -> float:
    return float(func(values)) if np.any(np.isfinite(values)) else float("nan")


def envelope_excess(limits: Mapping[str, float], displacement: np.ndarray, velocity: np.ndarray | None,
                    frequency: float | None, *, kind: str = "linear",
                    tolerance: float = ENVELOPE_TOLERANCE) -> list[str]:
    """What an input does outside the envelope ``limits``; empty when it stays inside.

    Parameters
    ----------
    limits : mapping
        One row of the envelope (:func:`envelope_at`).
    displacement : ndarray
        Input displacement [rad or m].
    velocity : ndarray, optional
        Input velocity [rad/s or m/s]; not checked when None.
    frequency : float, optional
        Input excitation frequency [Hz]; not checked when None or 0.
    kind : {"rotary", "linear"}
        Selects the units in the messages.
    tolerance : float
        Relative margin [-] (default 10 %).

    Returns
    -------
    list of str
        One phrase per quantity outside, with the input's and the fitted values.
    """
    xu, vu = ENVELOPE_COLUMNS["envelope_displacement_min"][kind], ENVELOPE_COLUMNS["envelope_velocity_peak"][kind]
    out = []
    lo, hi = limits["envelope_displacement_min"], limits["envelope_displacement_max"]
    x = np.asarray(displacement, float)
    margin = tolerance * (hi - lo)
    if kind == "rotary":
        if np.isfinite(hi - lo) and np.ptp(x) > (1.0 + tolerance) * (hi - lo):
            out.append(f"angle span {np.ptp(x):.4g} {xu} ({np.ptp(x) / (hi - lo):.2f} x the fitted {hi - lo:.4g} {xu})")
    elif np.isfinite(lo) and np.isfinite(hi) and (x.min() < lo - margin or x.max() > hi + margin):
        out.append(f"displacement {x.min():.4g} to {x.max():.4g} {xu} (fitted {lo:.4g} to {hi:.4g} {xu})")
    vmax = limits["envelope_velocity_peak"]
    if velocity is not None and np.isfinite(vmax):
        v = float(np.max(np.abs(velocity)))
        if v > (1.0 + tolerance) * vmax:
            out.append(f"peak velocity {v:.4g} {vu} ({v / vmax:.2f} x the fitted {vmax:.4g} {vu})")
    fmin, fmax = limits["envelope_frequency_min"], limits["envelope_frequency_max"]
    if frequency and np.isfinite(fmin) and np.isfinite(fmax):
        if frequency < fmin / (1.0 + tolerance) or frequency > fmax * (1.0 + tolerance):
            out.append(f"frequency {frequency:.4g} Hz (fitted {fmin:.4g} to {fmax:.4g} Hz)")
    return out


def warn_outside(where: str, excess: Sequence[str], stacklevel: int = 3) -> None:
    """One :class:`EnvelopeWarning` line naming the record/input and what leaves the envelope."""
    if excess:
        warnings.warn(f"{where}: outside the fitted operating envelope by more than "
                      f"{ENVELOPE_TOLERANCE:.0%}: " + "; ".join(excess) + " (the prediction extrapolates)",
                      EnvelopeWarning, stacklevel=stacklevel)


@dataclass(frozen=True)
class ModelEnvelope:
    """The operating envelope a model instance carries: one table row at one current.

    Set by :meth:`mrid.tables.ParameterTable.model`; the model's ``torque``/``force``
    then warns (:class:`EnvelopeWarning`, one line per call) for an input whose
    displacement range or peak |velocity| leaves ``limits`` by more than 10 %.  The
    frequency is not checked there: a model evaluates any history, periodic or not
    (``mrid predict`` checks a record's frequency).

    Attributes
    ----------
    current : float
        The model's current [A].
    kind : {"rotary", "linear"}
        Device kind (units of the messages; a rotary device checks the angle span).
    limits : mapping of str to float
        The envelope at ``current`` (:func:`envelope_at`).
    model : str
        Registry name of the model, for the message.
    """

    current: float
    kind: str
    limits: Mapping[str, float]
    model: str = "model"

    def excess(self, displacement: np.ndarray, velocity: np.ndarray | None) -> list[str]:
        """What an input [rad or m, rad/s or m/s] does outside the envelope (empty: inside)."""
        return envelope_excess(self.limits, displacement, velocity, None, kind=self.kind)

    def warn(self, displacement: np.ndarray, velocity: np.ndarray | None) -> None:
        """One :class:`EnvelopeWarning` line, pointing at the caller's code, when the input leaves it."""
        excess = self.excess(displacement, velocity)
        if excess:
            warn_outside(f"{self.model} model at {self.current:g} A", excess, stacklevel=_user_stacklevel())


_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def _user_stacklevel() -> int:
    """The ``stacklevel`` of ``warn_outside``'s ``warnings.warn`` that names the first frame outside mrid.

    A model's torque reaches the warning through one to three mrid frames (a subclass's
    ``torque`` calling the base's, ``force`` calling ``torque``); the warning should
    name the user's line, not one of them.
    """
    frame: FrameType | None = sys._getframe(1)
    level = 2  # 1: warnings.warn inside warn_outside, 2: its caller
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE_DIR + os.sep):
        frame, level = frame.f_back, level + 1
    return level


@dataclass(frozen=True)
class TestedInput:
    """One input reduced to what the envelope checks, for drawing it over the envelope.

    Attributes
    ----------
    label : str
        The test's name (``"5mm2A"``, ``"stair (PID)"``).
    current : float
        Its current [A] (a closed-loop run: the mean current).
    displacement_min, displacement_max : float
        Its displacement range [rad or m].
    velocity_peak : float
        Its peak |velocity| [rad/s or m/s].
    frequency : float or None
        Its excitation frequency [Hz]; None when not known or not periodic.
    inside : bool
        True when it stays inside the table's envelope (10 % margin).
    source : str
        What it is: ``"fitted"`` (a record the table was fitted on), ``"test"`` (a
        record or prediction), ``"closed loop"`` (a validator run).
    """

    label: str
    current: float
    displacement_min: float
    displacement_max: float
    velocity_peak: float
    frequency: float | None
    inside: bool
    source: str = "test"


def tested_inputs(table: ParameterTable, source: Any, *, kind: str = "test") -> list[TestedInput]:
    """The inputs of ``source`` against ``table``'s envelope, one :class:`TestedInput` each.

    Parameters
    ----------
    table : ParameterTable
        The table whose envelope judges the inputs (it must have one for ``inside``
        to mean anything; without one every input is inside).
    source : Prediction, ScenarioResults or sequence of records
        A :func:`mrid.fitting.predict` result (its ``in_envelope`` flags are kept, they
        include the frequency check), the validator's runs (each run at its mean
        current, angles in the units the table reads, as the validator checks), or
        records with ``test``, ``current`` [A], ``displacement`` [rad or m] and
        ``velocity`` [rad/s or m/s] (a :class:`~mrid.loops.LoopRecord`'s ``frequency``
        [Hz] is checked when known).
    kind : str
        The :attr:`TestedInput.source` of the results.

    Notes
    -----
    Dispatched on the type of ``source`` (:func:`inputs_tested`): the packages that
    define a result type register how its inputs are read (``fitting`` the prediction,
    ``validation`` the closed-loop runs), so this module imports neither.
    """
    return inputs_tested(source, table, kind)


@functools.singledispatch
def inputs_tested(source: Any, table: Any, kind: str) -> list[TestedInput]:
    """:func:`tested_inputs` with ``source`` first, dispatched on its type; this default
    reads a sequence of records (:class:`~mrid.loops.LoopRecord` or a fit's records)."""
    from .loops.record import LoopRecord

    return [tested_input(table, str(r.test), float(r.current), r.displacement, r.velocity,
                         r.frequency if isinstance(r, LoopRecord) else None, None, kind)
            for r in source]


def tested_input(table: ParameterTable, label: str, current: float, displacement: ArrayLike, velocity: ArrayLike,
                 frequency: float | None,
                 inside: bool | None, kind: str) -> TestedInput:
    """One input [rad or m, rad/s or m/s] at ``current`` [A] against ``table``'s envelope
    (``inside`` None: judged here by :meth:`ParameterTable.envelope_excess`)."""
    x = np.asarray(displacement, float)
    v = np.asarray(velocity, float)
    if inside is None:
        inside = not table.envelope_excess(current, x, v, frequency)
    return TestedInput(label, current, float(x.min()), float(x.max()), float(np.max(np.abs(v))),
                       float(frequency) if frequency else None, bool(inside), kind)


#: a current history with more distinct values than this is judged as continuously varying [1]
MAX_SETPOINTS = 32


def warn_history(table: ParameterTable, current: np.ndarray, displacement: np.ndarray, velocity: np.ndarray) -> None:
    """One :class:`EnvelopeWarning` line per current setpoint of a history that leaves ``table``'s envelope.

    The rule (:func:`mrid.device.simulate`): a piecewise-constant current (at most
    :data:`MAX_SETPOINTS` distinct values) is checked at each distinct value, with all
    the samples held at it (the range, or angle span, they reach together, as a model's
    ``torque`` checks its whole input); a current with more values (a continuous
    command) is checked once, over the whole history, against the envelope over the
    current range it spans (the union of its rows: a line then means the input leaves
    the envelope of every current it passes).  Silent for a table without an envelope.

    Parameters
    ----------
    table : ParameterTable
        The device (its ``envelope``, ``currents``, ``kind``, ``model_name``).
    current : ndarray
        Commanded current at every sample [A] (the setpoints, before any coil lag).
    displacement, velocity : ndarray
        The input at the samples [rad or m], [rad/s or m/s].
    """
    if table.envelope is None or displacement.size == 0:
        return
    stacklevel = _user_stacklevel()
    for where, excess in _history_excess(table, current, displacement, velocity):
        warn_outside(where, excess, stacklevel=stacklevel)


def _history_excess(table: ParameterTable, current: np.ndarray, x: np.ndarray,
                    v: np.ndarray) -> list[tuple[str, list[str]]]:
    """(where, what leaves the envelope) per setpoint outside; see :func:`warn_history`."""
    envelope = table.envelope
    if envelope is None:
        return []
    name, kind = f"{table.model_name} model", table.kind
    # a continuous command shows too many values in its first samples already: no pass over the runs then
    continuous = np.unique(current[:4 * MAX_SETPOINTS + 1]).size > MAX_SETPOINTS
    if not continuous:
        starts = np.concatenate(([0], np.flatnonzero(current[1:] != current[:-1]) + 1))
        values = current[starts]
        continuous = np.unique(values).size > MAX_SETPOINTS
    if continuous:
        lo, hi = float(current.min()), float(current.max())
        limits = envelope_over(envelope, table.currents, lo, hi)
        excess = envelope_excess(limits, x, v, None, kind=kind)
        return [(f"{name} at {lo:g} to {hi:g} A", excess)] if excess else []
    # per stretch of constant current: its extremes in one pass each (reduceat), then per value
    x_min, x_max = np.minimum.reduceat(x, starts), np.maximum.reduceat(x, starts)
    v_peak = np.maximum.reduceat(np.abs(v), starts)
    out = []
    for value in np.unique(values):
        held = values == value  # its stretches, together: the range (or span) they reach, as model() checks
        reach = np.array([float(x_min[held].min()), float(x_max[held].max())])
        limits = envelope_at(envelope, table.currents, float(value))
        excess = envelope_excess(limits, reach, v_peak[held], None, kind=kind)
        if excess:
            out.append((f"{name} at {value:g} A", excess))
    return out


def envelope_over(envelope: Mapping[str, np.ndarray], currents: np.ndarray, lo: float, hi: float) -> dict[str, float]:
    """The envelope over the currents [lo, hi] [A]: the union of :func:`envelope_at` at both ends and between."""
    inside = np.flatnonzero((currents > lo) & (currents < hi))
    rows = [envelope_at(envelope, currents, lo), envelope_at(envelope, currents, hi)]
    rows += [envelope_at(envelope, currents, float(currents[k])) for k in inside]
    union = {}
    for column, reduce in (("envelope_displacement_min", np.nanmin), ("envelope_displacement_max", np.nanmax),
                           ("envelope_velocity_peak", np.nanmax), ("envelope_frequency_min", np.nanmin),
                           ("envelope_frequency_max", np.nanmax)):
        union[column] = _nan_reduce(reduce, np.array([r[column] for r in rows]))
    return union
