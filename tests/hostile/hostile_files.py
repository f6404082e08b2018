"""Hostile input files, written the way a careless rig, a broken tool or an attacker writes them.

Every file is small (at most ~10 MB, most under 100 KB) so the suite stays cheap.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mrid.models import get_model
from mrid.tables import seed_table

CURRENTS = (0.0, 0.5, 1.0)
FS = 200.0  # [Hz]
CYCLES = 3


def loop_columns() -> dict[str, np.ndarray]:
    """A good rotary rig recording: 3 currents, 3 cycles at 1 Hz, 10 deg amplitude (SI inside)."""
    bw = get_model("bouc-wen")
    t = np.arange(0.0, CYCLES, 1.0 / FS)
    x = np.deg2rad(10.0) * np.sin(2 * np.pi * t)
    cols: dict[str, list[np.ndarray]] = {"time": [], "current": [], "displacement": [], "torque": []}
    rng = np.random.default_rng(1)
    for k, i in enumerate(CURRENTS):
        m = bw(alpha=100.0 + 60.0 * i, c=0.1 + 0.2 * i, A=1.0, beta=300.0, gamma=100.0, n=2.0)
        load = m.torque(t, x)
        cols["time"].append(t + 10.0 * k)
        cols["current"].append(np.full(t.size, i))
        cols["displacement"].append(x)
        cols["torque"].append(load + rng.normal(0.0, 0.005 * np.ptp(load), t.size))
    return {n: np.concatenate(v) for n, v in cols.items()}


def write_loop_csv(path: Path, scale: dict[str, float] | None = None,
                   poke: tuple[str, int, float] | None = None, test: str | None = None) -> Path:
    """The good recording as CSV (``time[s],current[A],angle[rad],torque[N*m]``).

    ``scale`` multiplies whole columns; ``poke`` = (column, row, value) sets one sample;
    ``test`` adds a test column whose ids are ``test`` + current.
    """
    cols = loop_columns()
    for name, factor in (scale or {}).items():
        cols[name] = cols[name] * factor
    if poke is not None:
        cols[poke[0]][poke[1]] = poke[2]
    head = ["time[s]", "current[A]", "angle[rad]", "torque[N*m]"]
    rows = np.column_stack([cols["time"], cols["current"], cols["displacement"], cols["torque"]])
    lines = [",".join(head + (["test"] if test is not None else []))]
    for r in rows:
        cells = [repr(float(v)) for v in r]
        if test is not None:
            cells.append(f"{test}{r[1]:g}")
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def write_loop_csv_with_velocity(path: Path, poke_row: int, value: float) -> Path:
    """The good recording with a measured velocity column, one sample set to ``value``."""
    cols = loop_columns()
    t, x = cols["time"], cols["displacement"]
    v = np.gradient(x, t)
    v[poke_row] = value
    rows = np.column_stack([t, cols["current"], x, v, cols["torque"]])
    text = "time[s],current[A],angle[rad],velocity[rad/s],torque[N*m]\n"
    text += "\n".join(",".join(repr(float(c)) for c in r) for r in rows) + "\n"
    path.write_text(text)
    return path


def write_table_json(path: Path, edit=None) -> Path:
    """The seed's table as JSON; ``edit(d)`` may change the dict before writing."""
    d = seed_table().to_dict()
    if edit is not None:
        d = edit(d) or d
    path.write_text(json.dumps(d))
    return path


def write_constant_table(path: Path) -> Path:
    """A table whose parameters do not change with current (0.2-0.8 A)."""
    d = seed_table().to_dict()
    d["rows"] = [dict(d["rows"][3], current=c) for c in (0.2, 0.5, 0.8)]
    path.write_text(json.dumps(d))
    return path


def deep_json(depth: int) -> str:
    return "[" * depth + "]" * depth


def write_huge_declared_hdf5(path: Path, table: bool = False) -> Path:
    """A ~100 KB HDF5 file whose compressed, chunked dataset declares 1e9 float64 values."""
    import h5py

    with h5py.File(path, "w") as f:
        if table:
            f.attrs["header"] = json.dumps({k: v for k, v in seed_table().to_dict().items() if k != "rows"})
            where = f
        else:
            f.attrs.update(format="mrid-loops", format_version=1, kind="rotary")
            where = f.create_group("r0")
            where.attrs.update(current=0.5, kind="rotary", test="r0")
        for name in ("current", "alpha") if table else ("time", "displacement", "load"):
            # never written: the file declares 8 GB of fill values and stores none of them
            where.create_dataset(name, shape=(10**9,), dtype="<f8", chunks=(2**16,), compression="gzip")
    return path


def write_loops_hdf5(path: Path, mutate) -> Path:
    """mrid's loop layout with one record; ``mutate(file, group)`` breaks it."""
    import h5py

    cols = loop_columns()
    n = 600
    with h5py.File(path, "w") as f:
        f.attrs.update(format="mrid-loops", format_version=1, kind="rotary")
        g = f.create_group("r0")
        g.attrs.update(current=0.5, kind="rotary", test="r0")
        g.create_dataset("time", data=cols["time"][:n])
        g.create_dataset("displacement", data=cols["displacement"][:n])
        g.create_dataset("load", data=cols["torque"][:n])
        mutate(f, g)
    return path


def write_table_hdf5(path: Path, mutate) -> Path:
    """The seed's table as HDF5, then ``mutate(file)`` breaks it."""
    import h5py

    seed_table().write(path)
    with h5py.File(path, "a") as f:
        mutate(f)
    return path
