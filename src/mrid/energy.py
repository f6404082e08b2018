"""Energy dissipated per cycle (EDC) and the equivalent damping coefficient (seed Eq. 1).

EDC is the area enclosed by the load-displacement loop of one cycle, computed by
the shoelace formula on the closed polygon whose first and last vertices are the
interpolated cycle boundaries (:mod:`mrid.loops.cycles`).  The seed's Eq. 1 turns
it into a viscous coefficient that dissipates the same energy::

    C_eq = EDC / (2 pi^2 f A^2)

with f the excitation frequency [Hz] and A the displacement amplitude [rad] or
[m] (the seed says "excitation amplitude"; for a displacement-controlled test it
is the amplitude of the imposed displacement).  For x = A sin(2 pi f t) and a
viscous load c*v, EDC = pi c (2 pi f) A^2 and C_eq = c exactly.

Sign convention: ``load`` is the load the rig applies to the device, positive in
the direction of positive displacement, so a dissipative device has EDC > 0 (its
loop runs clockwise in the displacement-load plane).

Units: EDC in J (N*m*rad = J for a rotary device, N*m = J for a linear one);
C_eq in N*m*s/rad (rotary) or N*s/m (linear).
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ._atomic import atomic_path, write_text_atomic
from .csvsafe import spreadsheet_safe
from .frozen import FrozenAttributes, thaw
from .loops.cycles import Segmentation, segment_cycles
from .loops.record import LoopRecord, RecordSet
from .units import KIND_UNITS, command_name

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

log = logging.getLogger("mrid")

__all__ = ["TABLE_UNITS", "DampingRow", "DampingTable", "damping_table", "loop_sense_message",
           "energy_dissipated_per_cycle", "equivalent_damping", "loop_energy", "nominal_test", "record_damping",
           "shoelace_area"]

#: units of the damping table's columns, by kind
TABLE_UNITS: dict[str, dict[str, str]] = {
    kind: {"current": u["current"], "frequency": u["frequency"], "measured_frequency": u["frequency"],
           "amplitude": u["amplitude"], "nominal_amplitude": u["amplitude"], "edc": u["energy"],
           "edc_std": u["energy"], "ceq": u["damping"], "ceq_std": u["damping"]}
    for kind, u in KIND_UNITS.items()
}


def shoelace_area(x: Any, y: Any, *, signed: bool = False) -> float:
    """Area of the closed polygon through the points (x, y) (shoelace formula).

    Parameters
    ----------
    x, y : array_like
        Vertices in order; the polygon is closed from the last point to the first.
    signed : bool
        If True, positive for counter-clockwise vertices, negative for clockwise.

    Returns
    -------
    float
        Area [unit of x times unit of y].

    Notes
    -----
    ``A = 1/2 sum_i (x_i y_{i+1} - x_{i+1} y_i)``, computed on coordinates relative
    to their means (translation invariant for a closed polygon) to avoid
    cancellation with large offsets.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-d of the same length, got {x.shape} and {y.shape}")
    if x.shape[0] < 3:
        return 0.0
    x = x - x.mean()
    y = y - y.mean()
    a = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return a if signed else abs(a)


def loop_energy(displacement: Any, load: Any) -> float:
    """Energy dissipated around one closed loop, the contour integral of load d(displacement) [J].

    Positive for a clockwise loop in the (displacement, load) plane (dissipation).
    """
    return -shoelace_area(displacement, load, signed=True)


def loop_sense_message(records: RecordSet | Sequence[LoopRecord] | DampingTable) -> str | None:
    """One line when loops are traversed the wrong way (negative energy per cycle), else None.

    A passive damper's loop runs clockwise in the (displacement, load) plane; a
    counter-clockwise loop means the load cell or the displacement sensor reads the
    other way round, and a fit of such records ends far off.  The line names the
    records and the fix (``--flip force`` or ``--flip displacement``).
    """
    if isinstance(records, DampingTable):
        bad = [r.test for r in records.rows if r.edc < 0]
        total = len(records.rows)
    else:
        bad = [r.test for r in records if loop_energy(r.displacement, r.load) < 0]
        total = len(records)
    if not bad:
        return None
    shown = ", ".join(bad[:4]) + (f" and {len(bad) - 4} more" if len(bad) > 4 else "")
    return (f"{len(bad)} of {total} record(s) ({shown}) dissipate negative energy per cycle: the loops run "
            "counter-clockwise, so the force (torque) or the displacement sign is reversed; read them "
            "with --flip force (or --flip displacement)")


def energy_dissipated_per_cycle(segmentation: Segmentation | LoopRecord, *,
                                steady_only: bool = True) -> np.ndarray:
    """EDC of each cycle of a record [J].

    Parameters
    ----------
    segmentation : Segmentation or LoopRecord
        A segmentation, or a record to segment with :func:`segment_cycles`'s defaults.
    steady_only : bool
        Only the steady cycles (default), else every full cycle.

    Returns
    -------
    ndarray
        EDC per cycle [J], in time order.
    """
    seg = segmentation if isinstance(segmentation, Segmentation) else segment_cycles(segmentation)
    cycles = seg.steady if steady_only else seg.cycles
    out = np.empty(len(cycles))
    for i, c in enumerate(cycles):
        _, x, y = seg.loop(c)
        out[i] = loop_energy(x, y)
    return out


def equivalent_damping(edc: Any, frequency: Any, amplitude: Any) -> Any:
    """Equivalent viscous damping coefficient, seed Eq. 1.

    Parameters
    ----------
    edc : float or array_like
        Energy dissipated per cycle [J].
    frequency : float or array_like
        Excitation frequency [Hz].
    amplitude : float or array_like
        Displacement amplitude [rad] or [m].

    Returns
    -------
    float or ndarray
        C_eq [N*m*s/rad] or [N*s/m].

    Notes
    -----
    ``C_eq = EDC / (2 pi^2 f A^2)`` (Eq. 1 of the seed): the viscous coefficient
    c whose loop under x = A sin(2 pi f t) dissipates EDC = pi c omega A^2.
    """
    out = np.asarray(edc, float) / (2.0 * math.pi ** 2 * np.asarray(frequency, float)
                                    * np.asarray(amplitude, float) ** 2)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class DampingRow:
    """One record's energy analysis (units in :data:`TABLE_UNITS`)."""

    test: str
    current: float
    frequency: float
    frequency_source: str
    measured_frequency: float
    amplitude: float
    nominal_amplitude: float | None
    cycles_used: int
    cycles_excluded: int
    edc: float
    edc_std: float
    ceq: float
    ceq_std: float
    nominal_test: str = ""


def _two_figures(value: float) -> str:
    return f"{float(f'{value:.2g}'):g}"


def nominal_test(record: LoopRecord, segmentation: Segmentation | None = None) -> str:
    """The nominal test condition of a record, the key records are grouped by in plots and summaries.

    The record's ``nominal_test`` (a test id of its file run at several currents) when it
    has one, else its
    frequency [Hz] and amplitude [rad or m] rounded to 2 significant figures, each
    the record's own when the file gives it, else measured from the steady cycles
    (``"2 Hz, 0.25 rad"``): records at 1.99984 Hz and 2.00023 Hz are one test.
    """
    if record.metadata.get("nominal_test"):
        return str(record.metadata["nominal_test"])
    seg = segmentation if segmentation is not None else segment_cycles(record)
    freq = record.frequency if record.frequency is not None else seg.measured_frequency
    amp = record.amplitude if record.amplitude is not None else seg.amplitude
    return f"{_two_figures(freq)} Hz, {_two_figures(amp)} {record.units['amplitude']}"


def record_damping(record: LoopRecord | Segmentation, *, frequency_from: str = "given",
                   **segment_options: Any) -> DampingRow:
    """EDC and C_eq of one record over its steady cycles.

    ``amplitude`` is the measured mean half peak-to-peak displacement of the steady
    cycles; the record's own (nominal) amplitude, when the file gives one, is
    reported as ``nominal_amplitude``.  ``frequency`` (used in Eq. 1) is the record's
    when given, else 1 / mean steady-cycle duration; ``measured_frequency`` is always
    the latter (a given frequency more than 1% away from it is logged as a warning).
    ``edc_std`` and ``ceq_std`` are the sample standard deviations over the steady
    cycles (0 with one cycle).  ``frequency_from="cycles"`` uses the measured
    frequency in Eq. 1 even when the record gives one.
    """
    if frequency_from not in ("given", "cycles"):
        raise ValueError(f"frequency_from must be 'given' or 'cycles', got {frequency_from!r}")
    seg = record if isinstance(record, Segmentation) else segment_cycles(record, **segment_options)
    r = seg.record
    edc = energy_dissipated_per_cycle(seg)
    steady = seg.steady
    amps = np.array([c.amplitude for c in steady])
    ceqs = equivalent_damping(edc, seg.frequency, amps)
    ddof = 1 if edc.shape[0] > 1 else 0
    if frequency_from == "cycles" and seg.frequency_source == "given":
        seg = replace(seg, frequency=seg.measured_frequency, frequency_source="estimated")
    if abs(seg.measured_frequency / seg.frequency - 1.0) > 0.01:
        log.warning("%s: given frequency %.6g Hz, the cycles give %.6g Hz (%+.2f%%); C_eq "
                    "uses the given one (--frequency-from cycles: the measured one)",
                    r.source, seg.frequency, seg.measured_frequency,
                    100 * (seg.measured_frequency / seg.frequency - 1))
    amplitude = float(amps.mean())
    mean_edc = float(edc.mean())
    return DampingRow(
        test=r.test, current=r.current, frequency=seg.frequency,
        frequency_source=seg.frequency_source, measured_frequency=seg.measured_frequency,
        amplitude=amplitude,
        nominal_amplitude=r.amplitude, cycles_used=len(steady),
        cycles_excluded=len(seg.cycles) - len(steady), edc=mean_edc,
        edc_std=float(edc.std(ddof=ddof)),
        ceq=float(equivalent_damping(mean_edc, seg.frequency, amplitude)),
        ceq_std=float(np.std(ceqs, ddof=ddof)), nominal_test=nominal_test(r, seg))


class DampingTable(FrozenAttributes):
    """The damping table of a record set: one row per record, sorted by current (immutable:
    rows and segmentations are tuples, the metadata a read-only mapping).

    Parameters
    ----------
    rows : sequence of DampingRow
    kind : {"rotary", "linear"}
        Fixes the units (:attr:`units`).
    segmentations : sequence of Segmentation, optional
        The segmentations the rows come from (for plots and reports).
    metadata : dict, optional
        Source of the records.
    """

    columns = ("test", "current", "frequency", "measured_frequency", "amplitude",
               "nominal_amplitude", "cycles_used", "cycles_excluded", "edc", "edc_std", "ceq", "ceq_std",
               "nominal_test")

    def __init__(self, rows: Sequence[DampingRow], kind: str,
                 segmentations: Sequence[Segmentation] = (),
                 metadata: dict[str, Any] | None = None, command_unit: str = "A"):
        self.rows = tuple(rows)
        self.kind = kind
        self.command_unit = command_unit
        self.segmentations = tuple(segmentations)
        self.metadata = dict(metadata or {})
        self._freeze("metadata")

    def __reduce__(self) -> tuple[Any, ...]:  # a mappingproxy cannot be pickled
        return type(self), (self.rows, self.kind, self.segmentations, thaw(self.metadata))

    @property
    def units(self) -> dict[str, str]:
        """Unit of each numeric column (``current``: A for a coil current, V for a command voltage)."""
        return {**TABLE_UNITS[self.kind], "current": self.command_unit}

    def __len__(self) -> int:
        return len(self.rows)

    def groups(self) -> dict[str, list[DampingRow]]:
        """Rows by nominal test (:func:`nominal_test`), each sorted by current, in order of first row."""
        out: dict[str, list[DampingRow]] = {}
        for row in self.rows:
            out.setdefault(row.nominal_test, []).append(row)
        return {k: sorted(v, key=lambda r: r.current) for k, v in out.items()}

    def column(self, name: str) -> np.ndarray:
        """One column as an array (``nominal_amplitude`` None -> NaN)."""
        return np.array([np.nan if getattr(r, name) is None else getattr(r, name)
                         for r in self.rows])

    def to_records(self) -> list[dict[str, Any]]:
        """JSON-safe list of rows (floats, ints, str; a missing nominal amplitude is None)."""
        out = []
        for r in self.rows:
            d = asdict(r)
            out.append({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                        for k, v in d.items()})
        return out

    def to_pandas(self) -> pd.DataFrame:
        """The table as a DataFrame; units in ``df.attrs["units"]``."""
        import pandas as pd

        df = pd.DataFrame([asdict(r) for r in self.rows])
        df["nominal_amplitude"] = df["nominal_amplitude"].astype(float)
        df.attrs["units"] = self.units
        df.attrs["kind"] = self.kind
        return df

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: mrid version, kind, units, source and rows."""
        from . import __version__

        return {"mrid_version": __version__, "kind": self.kind, "command_unit": self.command_unit,
                "units": self.units,
                "equation": "ceq = edc / (2 pi^2 frequency amplitude^2) (seed Eq. 1)",
                "source": self.metadata.get("source"), "records": self.to_records()}

    def report(self) -> str:
        """Aligned text table with units in the header."""
        u = self.units
        heads = ["test", f"{command_name(self.command_unit)}[{self.command_unit}]", "f[Hz]",
                 f"A[{u['amplitude']}]", "cycles",
                 "EDC[J]", "EDC std[J]", f"C_eq[{u['ceq']}]", f"C_eq std[{u['ceq']}]"]
        body = [[r.test, f"{r.current:.4g}", f"{r.frequency:.5g}", f"{r.amplitude:.5g}",
                 f"{r.cycles_used}", f"{r.edc:.5g}", f"{r.edc_std:.3g}", f"{r.ceq:.5g}",
                 f"{r.ceq_std:.3g}"] for r in self.rows]
        widths = [max(len(h), *(len(row[i]) for row in body)) for i, h in enumerate(heads)]
        lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w)
                           for i, (h, w) in enumerate(zip(heads, widths, strict=True)))]
        lines += ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                            for i, (c, w) in enumerate(zip(row, widths, strict=True)))
                  for row in body]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write as CSV, JSON or HDF5 by suffix (``.csv``, ``.json``, ``.h5``), atomically.

        CSV headers carry units in brackets (``ceq[N*m*s/rad]``); JSON and HDF5
        store them as metadata.
        """
        suffix = os.fspath(path).lower().rsplit(".", 1)[-1]
        if suffix == "csv":
            self.write_csv(path)
        elif suffix == "json":
            self.write_json(path)
        elif suffix in ("h5", "hdf5", "hdf"):
            self.write_hdf5(path)
        else:
            from .exceptions import InputError

            raise InputError(f"{path}: unknown output format (use .csv, .json or .h5)")

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """CSV with units in brackets in the header."""
        df = self.to_pandas()
        u = self.units
        df.columns = [f"{command_name(self.command_unit) if c == 'current' else c}[{u[c]}]" if c in u else c
                      for c in df.columns]
        with atomic_path(path) as tmp:
            spreadsheet_safe(df).to_csv(tmp, index=False, lineterminator="\n")

    def write_json(self, path: str | os.PathLike[str]) -> None:
        """JSON object: mrid version, kind, units, source, records."""
        write_text_atomic(path, json.dumps(self.to_dict(), indent=2) + "\n")

    def write_hdf5(self, path: str | os.PathLike[str]) -> None:
        """HDF5: one dataset per column under ``/damping``, each with a ``units`` attribute."""
        import h5py

        from . import __version__

        with atomic_path(path) as tmp, h5py.File(tmp, "w") as fh:
            fh.attrs["format"] = "mrid-damping-table"
            fh.attrs["format_version"] = 1
            fh.attrs["mrid_version"] = __version__
            fh.attrs["kind"] = self.kind
            fh.attrs["command_unit"] = self.command_unit
            g = fh.create_group("damping")
            g.attrs["equation"] = "ceq = edc / (2 pi^2 frequency amplitude^2) (seed Eq. 1)"
            for name in self.columns:
                if name in ("test", "nominal_test"):
                    g.create_dataset(name, data=[getattr(r, name) for r in self.rows],
                                     dtype=h5py.string_dtype())
                    continue
                d = g.create_dataset(name, data=self.column(name))
                if name in self.units:
                    d.attrs["units"] = self.units[name]


def damping_table(records: RecordSet | Sequence[LoopRecord], *, frequency_from: str = "given",
                  **segment_options: Any) -> DampingTable:
    """Segment every record and tabulate EDC and C_eq (seed Eq. 1), sorted by current.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Records of one kind.
    frequency_from : {"given", "cycles"}
        Frequency of Eq. 1: the record's when given (default), else measured; or
        always the measured one (1 / mean steady-cycle duration).
    **segment_options
        Passed to :func:`mrid.loops.segment_cycles` (``transient_cycles``,
        ``ramp_tolerance`` ...).

    Returns
    -------
    DampingTable

    Raises
    ------
    SegmentationError
        A record without a usable cycle (the message names it).
    """
    records = records if isinstance(records, RecordSet) else RecordSet(records)
    segs = [segment_cycles(r, **segment_options) for r in records]
    pairs = sorted(zip(segs, range(len(segs)), strict=True),
                   key=lambda p: (p[0].record.current, p[0].frequency, p[1]))
    segs = [s for s, _ in pairs]
    rows = [record_damping(s, frequency_from=frequency_from) for s in segs]
    return DampingTable(rows, records.kind, segs, records.metadata, command_unit=records.command_unit)
