"""Hypothesis fuzz of the CSV and table readers and of the fit on small mutated inputs (issue 15).

The contract: any input either reads (fits) to finite numbers or raises an
:class:`mrid.exceptions.MridError` (which the CLI prints as one line); no other
exception, no hang.  Budgets keep the three fuzzers to about 15 s together (the hostile
suite runs within a minute).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
from hostile_files import loop_columns
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrid.exceptions import MridError
from mrid.loops import read_loops
from mrid.tables import read_table, seed_table


def fuzz(examples: int) -> settings:
    """Deterministic, database-free, no per-example deadline: a fixed budget of examples."""
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

_SMALL = loop_columns()
_ROWS = 240  # two currents' first 120 samples each: small, still a valid file
_KEEP = np.r_[0:120, 600:720]
_GOOD_CSV = "time[s],current[A],angle[rad],torque[N*m]\n" + "\n".join(
    ",".join(repr(float(_SMALL[c][k])) for c in ("time", "current", "displacement", "torque"))
    for k in _KEEP) + "\n"

_CELLS = st.sampled_from(["", "nan", "inf", "-inf", "1e200", "-1e300", "1e-320", "0", "x", "1,5", "\"",
                          "0x10", "1e999", "  ", "\u00e9", "1" * 400, "-0", "3.0", "$1"])


def _mutate_text(text: str, data) -> str:
    lines = text.splitlines()
    for _ in range(data.draw(st.integers(1, 4), label="n_mutations")):
        op = data.draw(st.sampled_from(["cell", "drop", "dup", "swap", "header", "bytes"]), label="op")
        k = data.draw(st.integers(1, len(lines) - 1), label="line")
        if op == "cell":
            cells = lines[k].split(",")
            cells[data.draw(st.integers(0, len(cells) - 1))] = data.draw(_CELLS, label="cell")
            lines[k] = ",".join(cells)
        elif op == "drop":
            del lines[k]
        elif op == "dup":
            lines.insert(k, lines[k])
        elif op == "swap":
            j = data.draw(st.integers(1, len(lines) - 1))
            lines[k], lines[j] = lines[j], lines[k]
        elif op == "header":
            lines[0] = data.draw(st.sampled_from([
                "time,current,angle,torque", "t[ms],I[mA],x[deg],torque[kN*m]", "time,time,angle,torque",
                "time[s];current[A];angle[rad];torque[N*m]", "time[s],current[A],angle[rad],force[N]",
                "time[s],current[A],angle[m],torque[N*m]", "time[xs],current[A],angle[rad],torque[N*m]"]))
        else:
            pos = data.draw(st.integers(0, len(lines[k])))
            lines[k] = lines[k][:pos] + data.draw(st.text(max_size=8)) + lines[k][pos:]
        if len(lines) < 2:
            break
    return "\n".join(lines) + "\n"


def _records_are_sane(records) -> None:
    for r in records:
        for arr in (r.time, r.displacement, r.load):
            assert np.all(np.isfinite(arr)) and np.max(np.abs(arr)) <= 1e12
        assert np.all(np.diff(r.time) >= 1e-9)


@fuzz(150)
@given(data=st.data())
def test_fuzzed_csv_reads_or_fails_with_an_mrid_error(tmp_path, data):
    path = tmp_path / "fuzz.csv"
    path.write_text(_mutate_text(_GOOD_CSV, data), encoding="utf-8", errors="surrogatepass")
    try:
        records = read_loops(path)
    except MridError:
        return
    _records_are_sane(records)


_TABLE = seed_table().to_dict()
_JUNK = st.recursive(st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats(allow_nan=False)
                     | st.text(max_size=5), lambda kids: st.lists(kids, max_size=3)
                     | st.dictionaries(st.text(max_size=3), kids, max_size=3), max_leaves=8)
_KEYS = ["format", "format_version", "model", "kind", "interpolation", "out_of_range", "metadata",
         "rows", "units"]


@fuzz(150)
@given(data=st.data(), suffix=st.sampled_from([".json", ".csv", ".h5"]))
def test_fuzzed_table_reads_or_fails_with_an_mrid_error(tmp_path, data, suffix):
    d = json.loads(json.dumps(_TABLE))
    for _ in range(data.draw(st.integers(1, 3), label="n_mutations")):
        rows = d["rows"]
        usable = isinstance(rows, list) and rows and all(isinstance(r, dict) and r for r in rows)
        if usable and data.draw(st.booleans(), label="in_rows"):
            row = rows[data.draw(st.integers(0, len(rows) - 1))]
            row[data.draw(st.sampled_from(sorted(row)), label="column")] = data.draw(_JUNK, label="value")
        else:
            d[data.draw(st.sampled_from(_KEYS), label="key")] = data.draw(_JUNK, label="value")
    path = tmp_path / f"fuzz{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps(d))
    else:
        try:  # the writers only take well-formed tables: mutate the file, not the object
            table = seed_table()
            table.write(path)
        except MridError:
            return
        text_mutated = _mutate_table_file(path, d, data)
        if text_mutated is None:
            return
    try:
        table = read_table(path)
        values = table.parameters_at(table.currents)
    except MridError:
        return
    assert all(np.all(np.isfinite(v)) for v in values.values())


def _mutate_table_file(path, d, data):
    if path.suffix == ".csv":
        path.write_text(_mutate_text(path.read_text(), data))
        return True
    import h5py

    with h5py.File(path, "a") as f:
        header = json.loads(f.attrs["header"])
        header.update({k: v for k, v in d.items() if k != "rows"})
        f.attrs["header"] = json.dumps(header)
        name = data.draw(st.sampled_from(sorted(f)), label="dataset")
        values = f[name][()]
        del f[name]
        choice = data.draw(st.sampled_from(["short", "2d", "nan", "text", "big"]), label="h5op")
        if choice == "short":
            f[name] = values[:-1]
        elif choice == "2d":
            f[name] = np.stack([values, values])
        elif choice == "nan":
            f[name] = np.where(np.arange(values.size) == 0, np.nan, values)
        elif choice == "text":
            f[name] = np.array([b"x"] * values.size)
        else:
            f[name] = values * 1e300
    return True


@fuzz(12)
@given(scale=st.sampled_from([1.0, 1e-9, 1e6, -1.0]), column=st.sampled_from(["displacement", "torque", "time"]),
       poke=st.sampled_from([None, 0.0, 1e11, -1e11, 1e-11]), drop=st.integers(0, 60))
def test_fuzzed_fit_gives_finite_numbers_or_an_mrid_error(scale, column, poke, drop):
    from mrid.fitting import fit_global
    from mrid.loops import LoopRecord, RecordSet

    cols = {k: v.copy() for k, v in _SMALL.items()}
    cols[column] = cols[column] * scale if column != "time" else cols[column] * abs(scale)
    if poke is not None:
        cols[column][37] = poke
    keep = np.ones(cols["time"].size, bool)
    keep[100:100 + drop] = False
    try:
        records = RecordSet([LoopRecord(cols["time"][keep][s], cols["displacement"][keep][s],
                                        cols["torque"][keep][s], float(i), test=f"{i:g}A")
                             for i, s in ((0.0, slice(0, 540)), (1.0, slice(1140, 1740)))])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the fit may warn about a poor start; the contract is the result
            result = fit_global(records, "bouc-wen", n_starts=1, solver={"max_nfev": 30})
    except MridError:
        return
    summary = result.summary()
    assert math.isfinite(result.nrmse)
    for spec in summary["parameters"].values():
        values = np.atleast_1d(np.asarray(spec["value"], dtype=float))
        assert np.all(np.isfinite(values)), summary["parameters"]


def test_the_unmutated_inputs_read_and_fit(tmp_path):
    """The fuzzers start from valid inputs: the contract is not met by always failing."""
    path = tmp_path / "good.csv"
    path.write_text(_GOOD_CSV)
    records = read_loops(path)
    assert len(records) == 2 and records[0].n_samples == 120
    (tmp_path / "t.json").write_text(json.dumps(_TABLE))
    assert read_table(tmp_path / "t.json").currents.size == 7
