"""Test helper: a small fleet of synthetic rotary MR devices written as loop files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mrid.loops import LoopRecord, RecordSet, write_loops
from mrid.models import BoucWen

#: per-current alpha [N*m/rad] and c [N*m*s/rad] of the nominal unit; A = 1, beta = gamma = 600 [1/rad^2]
CURRENTS = (0.0, 0.5, 1.0)
ALPHA = (8.0, 14.0, 19.0)
C = (0.6, 1.0, 1.3)
BETA = GAMMA = 600.0


def unit_records(scale: float = 1.0, *, seed: int = 0, cycles: float = 3.0, fs: float = 400.0) -> RecordSet:
    """Sinusoidal loops (0.1 rad, 1 Hz) of a unit whose alpha is ``scale`` times nominal; 1 % noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, cycles, 1.0 / fs)
    x = 0.1 * np.sin(2 * np.pi * t)
    records = []
    for k, (i, a, c) in enumerate(zip(CURRENTS, ALPHA, C, strict=True)):
        load = BoucWen(alpha=scale * a, c=c, A=1.0, beta=BETA, gamma=GAMMA, n=2.0).torque(t, x)
        load = load + rng.normal(0.0, 0.01 * np.max(np.abs(load)), load.size)
        records.append(LoopRecord(t, x, load, i, test=f"run{k}", frequency=1.0))
    return RecordSet(records)


def write_fleet(folder: Path, n: int, *, odd: int | None = None, corrupt: str | None = None,
                **kwargs) -> list[Path]:
    """``n`` units (unit00.csv, ...; every third one as HDF5); unit ``odd`` has 1.6x the alpha.

    ``corrupt`` names an extra CSV with a garbled line in the middle (as a spreadsheet
    export of an overflowed cell writes it).
    """
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n):
        spread = 1.0 + 0.01 * np.sin(3.0 * k)
        path = folder / (f"unit{k:02d}.h5" if k % 3 == 2 else f"unit{k:02d}.csv")
        write_loops(unit_records(1.6 if k == odd else spread, seed=k, **kwargs), path)
        paths.append(path)
    if corrupt is not None:
        good = folder / "_good.csv"
        write_loops(unit_records(seed=99, **kwargs), good)
        lines = good.read_text().splitlines()
        fields = lines[len(lines) // 2].split(",")
        fields[4] = "########"
        lines[len(lines) // 2] = ",".join(fields)
        bad = folder / corrupt
        bad.write_text("\n".join(lines) + "\n")
        good.unlink()
        paths.append(bad)
    return paths
