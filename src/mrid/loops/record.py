"""Loop records: one continuous test at one coil current, in SI.

A :class:`LoopRecord` holds time [s], displacement [rad for a rotary device, m for
a linear one], the measured load [N*m torque or N force], optionally the measured
velocity [rad/s or m/s], and the test conditions.  A :class:`RecordSet` is an
ordered, immutable collection of records of one kind (all rotary or all linear).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from ..exceptions import LoopFormatError, UnitError
from ..limits import frequency_within, peak_at_least, samples_in_range, time_steps
from ..units import KIND_UNITS, LOAD_NAME, check_command_unit, command_label

Kind = Literal["rotary", "linear"]

#: SI units of each field, by kind (from the one map, :data:`mrid.units.KIND_UNITS`)
UNITS: dict[str, dict[str, str]] = {
    kind: {f: units[f] for f in ("time", "displacement", "velocity", "load", "current", "frequency", "amplitude")}
    for kind, units in KIND_UNITS.items()
}


def _as_1d(name: str, values: Any, n: int | None, source: str) -> np.ndarray:
    arr = np.ascontiguousarray(values, dtype=float)
    if arr.ndim != 1:
        raise LoopFormatError(f"{source}: {name} must be one-dimensional, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise LoopFormatError(f"{source}: {name} has {arr.shape[0]} samples, time has {n}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise LoopFormatError(f"{source}: {name} is not finite ({float(arr[i])}) at sample {i}")
    samples_in_range(name, arr, source, LoopFormatError)
    return arr


@dataclass(frozen=True, eq=False)
class LoopRecord:
    """One continuous test at one coil current.

    Parameters
    ----------
    time : array_like
        Sample times, strictly increasing [s].
    displacement : array_like
        Displacement [rad] (rotary) or [m] (linear).
    load : array_like
        Measured torque [N*m] (rotary) or force [N] (linear).
    current : float
        The command: coil current [A], or command voltage [V] when ``command_unit`` is "V".
    kind : {"rotary", "linear"}
        Rotary (torque-angle) or linear (force-displacement) device.
    velocity : array_like, optional
        Measured velocity [rad/s] or [m/s]; None when not measured.
    test : str
        Test identifier, unique within a record set.
    frequency : float, optional
        Excitation frequency [Hz] when known from the file; else estimated.
    amplitude : float, optional
        Displacement amplitude [rad] or [m] when known from the file; else estimated.
    metadata : dict
        Anything else the reader found (source file, original units, the nominal
        test ``nominal_test``, ...).
    current_trace : array_like, optional
        The coil current as measured, one value per sample [A], when the file logs
        it; ``current`` is its median (the setpoint).
    command_unit : {"A", "V"}
        What ``current`` and ``current_trace`` hold: a coil current [A] (default) or a
        command voltage [V] (header ``voltage[V]``, ``--units current=V``).
    varying_command : bool
        True for a test whose command varies within the record (a random or switching
        current or voltage, as control researchers identify dampers): ``current_trace``
        is then the command sample by sample, which a fit follows, and ``current`` only
        its median, for labels (issue 20).
    """

    time: np.ndarray
    displacement: np.ndarray
    load: np.ndarray
    current: float
    kind: Kind = "rotary"
    velocity: np.ndarray | None = None
    test: str = ""
    frequency: float | None = None
    amplitude: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    current_trace: np.ndarray | None = None
    command_unit: str = "A"
    varying_command: bool = False

    def __post_init__(self) -> None:
        source = self.metadata.get("source", self.test or "record")
        try:
            check_command_unit(self.command_unit, source)
        except UnitError as exc:
            raise LoopFormatError(str(exc)) from None
        if self.kind not in UNITS:
            raise LoopFormatError(f"{source}: kind must be 'rotary' or 'linear', got {self.kind!r}")
        t = _as_1d("time", self.time, None, source)
        n = t.shape[0]
        if n < 2:
            raise LoopFormatError(f"{source}: a record needs at least 2 samples, got {n}")
        dt = np.diff(t)
        if (dt <= 0).any():
            i = int(np.flatnonzero(dt <= 0)[0]) + 1
            what = "duplicated" if dt[i - 1] == 0 else "decreasing"
            raise LoopFormatError(f"{source}: time is {what} at sample {i} (t = {float(t[i])!r} s)")
        time_steps(t, source, LoopFormatError)
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "displacement", _as_1d("displacement", self.displacement, n, source))
        object.__setattr__(self, "load", _as_1d(LOAD_NAME[self.kind], self.load, n, source))
        peak_at_least("displacement", self.displacement, source, LoopFormatError)
        peak_at_least(LOAD_NAME[self.kind], self.load, source, LoopFormatError)
        if self.velocity is not None:
            object.__setattr__(self, "velocity", _as_1d("velocity", self.velocity, n, source))
        if self.current_trace is not None:
            object.__setattr__(self, "current_trace",
                               _as_1d("current_trace", self.current_trace, n, source))
        if self.varying_command and self.current_trace is None:
            raise LoopFormatError(f"{source}: a record with a varying command needs its command trace "
                                  "(current_trace)")
        object.__setattr__(self, "varying_command", bool(self.varying_command))
        cur = float(self.current)
        if not np.isfinite(cur):
            raise LoopFormatError(f"{source}: current is not finite ({cur!r})")
        samples_in_range("current", np.array([cur]), source, LoopFormatError, unit=self.command_unit)
        object.__setattr__(self, "current", cur)
        for name in ("frequency", "amplitude"):
            value = getattr(self, name)
            if value is not None:
                value = float(value)
                if not (np.isfinite(value) and value > 0):
                    raise LoopFormatError(f"{source}: {name} must be positive and finite, got {value!r}")
                if name == "frequency":
                    frequency_within(value, t, source, LoopFormatError)
                else:
                    samples_in_range(name, np.array([value]), source, LoopFormatError)
                object.__setattr__(self, name, value)
        for arr in (self.time, self.displacement, self.load, self.velocity, self.current_trace):
            if arr is not None:
                arr.setflags(write=False)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.time.shape[0])

    @property
    def units(self) -> dict[str, str]:
        """SI units of every field of this record's kind (``current``: its command unit)."""
        return {**UNITS[self.kind], "current": self.command_unit}

    @property
    def load_name(self) -> str:
        """``"torque"`` for a rotary record, ``"force"`` for a linear one."""
        return LOAD_NAME[self.kind]

    @property
    def source(self) -> str:
        """Where the record came from (file and group/test), for messages."""
        return str(self.metadata.get("source", self.test or "record"))

    @property
    def command(self) -> np.ndarray:
        """The command at every sample [A] (or [V]): the trace of a varying command, else the
        constant ``current``."""
        if self.varying_command:
            return self.current_trace  # type: ignore[return-value]
        return np.full(self.n_samples, self.current)

    def with_(self, **changes: Any) -> LoopRecord:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    def __repr__(self) -> str:
        cmd = (f"varying command (median {self.current:g} {self.command_unit})" if self.varying_command
               else f"current={self.current:g} {self.command_unit}")
        return (f"LoopRecord(test={self.test!r}, {cmd}, kind={self.kind!r}, "
                f"n_samples={self.n_samples})")


class RecordSet(Sequence[LoopRecord]):
    """An ordered, immutable set of loop records of one kind.

    Parameters
    ----------
    records : sequence of LoopRecord
        Records, all of the same kind, with unique test ids.
    metadata : dict, optional
        Where the set came from (file, checksum, reader options).
    """

    def __init__(self, records: Sequence[LoopRecord], metadata: dict[str, Any] | None = None):
        records = list(records)
        self.metadata: dict[str, Any] = dict(metadata or {})
        source = self.metadata.get("source", "record set")
        if not records:
            raise LoopFormatError(f"{source}: holds no records")
        kinds = {r.kind for r in records}
        if len(kinds) > 1:
            raise LoopFormatError(f"{source}: mixes rotary (torque) and linear (force) records")
        commands = {r.command_unit for r in records}
        if len(commands) > 1:
            first = {u: next(r for r in records if r.command_unit == u) for u in sorted(commands)}
            raise LoopFormatError(
                f"{source}: mixes command units: {first['A'].source} gives a coil current [A], "
                f"{first['V'].source} a command voltage [V]; fit, compare or combine records of one "
                "command unit (a header voltage[V] or --units current=V for voltages)")
        seen: set[str] = set()
        for i, r in enumerate(records):
            if not r.test:
                records[i] = r = r.with_(test=f"record{i}")
            if r.test in seen:
                raise LoopFormatError(f"{source}: test id {r.test!r} appears twice")
            seen.add(r.test)
        self._records = tuple(records)

    def __getitem__(self, index: Any) -> Any:  # type: ignore[override]
        if isinstance(index, slice):
            return RecordSet(self._records[index], self.metadata)
        return self._records[index]

    def __len__(self) -> int:
        return len(self._records)

    def __iter__(self) -> Iterator[LoopRecord]:
        return iter(self._records)

    @property
    def kind(self) -> Kind:
        """``"rotary"`` or ``"linear"``."""
        return self._records[0].kind

    @property
    def command_unit(self) -> str:
        """``"A"`` (coil currents) or ``"V"`` (command voltages): the unit of every record's current."""
        return self._records[0].command_unit

    @property
    def command_label(self) -> str:
        """``"current [A]"`` or ``"command [V]"``, for tables, reports and figures."""
        return command_label(self.command_unit)

    @property
    def currents(self) -> np.ndarray:
        """Sorted unique commands: coil currents [A] or command voltages [V]."""
        return np.unique([r.current for r in self._records])

    def by_test(self, test: str) -> LoopRecord:
        """The record with test id ``test``."""
        for r in self._records:
            if r.test == test:
                return r
        raise KeyError(test)

    def select(self, *, current: float | None = None, tests: Sequence[str] | None = None) -> RecordSet:
        """Records at one current [A] and/or with the given test ids."""
        out = [r for r in self._records
               if (current is None or np.isclose(r.current, current, rtol=0, atol=1e-9))
               and (tests is None or r.test in tests)]
        return RecordSet(out, self.metadata)

    def __repr__(self) -> str:
        return (f"RecordSet({len(self)} records, kind={self.kind!r}, "
                f"currents={self.currents.tolist()} {self.command_unit})")
