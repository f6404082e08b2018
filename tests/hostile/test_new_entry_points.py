"""Issue 15's boundary checks at the entry points added since it was written.

The readers of issue 10 (dialect sniffing, several paths, file-name patterns for any
text file, a measured current trace in HDF5), the tables' covariance, the device API
and ``mrid batch`` each open or parse user files in a new place; every check of
``mrid.limits`` must hold there too.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hostile_files import write_constant_table, write_loop_csv, write_loops_hdf5, write_table_json

from mrid import batch, fleet
from mrid.exceptions import ComputationError, ExtrapolationError, InputError, LoopFormatError, TableError
from mrid.loops import read_csv, read_hdf5, read_loops
from mrid.tables import ParameterTable, read_table, seed_table


def _fifo(tmp: Path, name: str) -> Path:
    path = tmp / name
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("reader", [read_csv, read_hdf5, lambda p: read_loops(p)])
def test_every_reader_refuses_a_fifo_before_opening_it(tmp_path, reader):
    fifo = _fifo(tmp_path, "loops.csv")
    with pytest.raises(LoopFormatError, match="loops.csv: is a FIFO"):  # blocks forever if it opened it
        reader(fifo)


def test_a_fifo_among_several_inputs_is_refused(tmp_path):
    good = write_loop_csv(tmp_path / "good.csv")
    with pytest.raises(LoopFormatError, match="b.h5: is a FIFO"):
        read_loops([good, _fifo(tmp_path, "b.h5")])


def test_a_long_header_below_comment_lines_is_refused(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("# rig 4, run 2\n# exported by LabVIEW\ntime," + "x" * 70_000 + "\n1,2\n")
    with pytest.raises(LoopFormatError, match=r"c.csv: line 3 is longer than the 65536 bytes .* header line"):
        read_csv(path)


def test_a_10mb_data_line_in_a_headerless_rig_file_is_refused(tmp_path):
    path = tmp_path / "run.txt"
    path.write_text("0 0.1 1.0\n0.01 0.2 2.0\n" + "0.1 " * 400_000 + "\n")
    with pytest.raises(LoopFormatError, match="run.txt: line 3 is 1600000 bytes long"):
        read_csv(path, columns="time,displacement,torque", current=0.5)


def test_units_option_conflicts_are_refused_equal_ones_accepted(tmp_path):
    path = write_loop_csv(tmp_path / "u.csv")  # angle[rad]
    with pytest.raises(LoopFormatError, match="column 'angle\\[rad\\]' gives its unit.*displacement=deg"):
        read_csv(path, units="displacement=deg")
    assert len(read_csv(path, units="displacement=rad")) == 3


def test_a_nested_quantifier_pattern_is_refused_for_a_single_file_too(tmp_path):
    path = write_loop_csv(tmp_path / "run_1A.csv")
    with pytest.raises(LoopFormatError, match="exponential time"):
        read_csv(path, pattern=r"run_(?P<current>(\d+)+)A\.csv")


def test_a_complex_current_trace_in_hdf5_is_refused(tmp_path):
    def complex_trace(f, g):
        g.create_dataset("current_trace", data=np.full(600, 0.5) * (1 + 1j))

    with pytest.raises(LoopFormatError, match="current_trace.*complex|current.*complex"):
        read_hdf5(write_loops_hdf5(tmp_path / "c.h5", complex_trace))


def test_a_current_trace_beyond_the_dynamic_range_is_refused(tmp_path):
    def huge_trace(f, g):
        trace = np.full(600, 0.5)
        trace[7] = 1e300
        g.create_dataset("current_trace", data=trace)

    with pytest.raises(LoopFormatError, match="dynamic range"):
        read_hdf5(write_loops_hdf5(tmp_path / "t.h5", huge_trace))


@pytest.mark.parametrize(("cell", "message"), [('"0.1"', "not a number"), ("9" * 400, "too large"),
                                               ("true", "not a number")])
def test_covariance_entries_must_be_finite_numbers(tmp_path, cell, message):
    def add_covariance(d):
        d["covariance"] = {"parameters": ["alpha[0]", "c[0]"], "matrix": [[1.0, 0.0], [0.0, 1.0]]}

    path = write_table_json(tmp_path / "cov.json", add_covariance)
    path.write_text(path.read_text().replace("[1.0, 0.0]", f"[{cell}, 0.0]", 1))
    with pytest.raises(TableError, match=f"cov.json: .*covariance matrix.*{message}"):
        read_table(path)


def test_covariance_labels_must_be_names(tmp_path):
    path = write_table_json(tmp_path / "lab.json", lambda d: d.update(covariance={"parameters": 5, "matrix": []}))
    with pytest.raises(TableError, match="lab.json: .*list of names"):
        read_table(path)


def test_the_device_refuses_outside_a_constant_table_and_checks_extrapolated_bounds(tmp_path):
    table = read_table(write_constant_table(tmp_path / "c.json"))  # 0.2-0.8 A
    t = np.linspace(0.0, 1.0, 201)
    x = 0.1 * np.sin(2 * np.pi * t)
    with pytest.raises(ExtrapolationError, match="0.9 A is outside the table's range"):
        table.simulate(t, x, 0.9)
    with pytest.raises(ExtrapolationError, match="outside"):
        table.device().step(0.01, 0.1, 1.5, 1e-3)
    assert np.all(np.isfinite(table.simulate(t, x, 0.9, clamp=True)))
    seed = seed_table().with_options(method="linear")
    with pytest.raises(ComputationError, match="parameter alpha extrapolated to -5 A"):
        seed.simulate(t, x, np.linspace(0.0, -5.0, t.size), out_of_range="extrapolate")


def test_batch_and_fleet_refuse_special_files_before_reading(tmp_path):
    with pytest.raises(InputError, match="dev.csv: is a FIFO"):
        batch.check_devices([_fifo(tmp_path, "dev.csv")])
    with pytest.raises(InputError, match="summary.csv: is a FIFO"):
        fleet.read_summary(_fifo(tmp_path, "summary.csv"))


def test_batch_refits_where_a_fifo_or_deep_json_sits_in_place_of_a_previous_table(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    devices = [write_loop_csv(tmp_path / "dev.csv"), write_loop_csv(tmp_path / "deep.csv")]
    _fifo(out, "dev.json")  # reading it would block forever
    (out / "deep.json").write_text("[" * 100_000 + "]" * 100_000)  # parsing it would overflow the stack
    assert batch.pending(devices, out) == [str(d) for d in devices]


def test_a_fitted_covariance_may_hold_nan_a_file_writes_it_as_null():
    table = seed_table()
    values = {n: v for n, v in table.values.items()}
    cov = {"parameters": ["alpha[0]", "c[0]"], "matrix": np.array([[1.0, np.nan], [np.nan, 1.0]])}
    built = ParameterTable("bouc-wen", table.currents, values, covariance=cov)
    d = built.to_dict()
    assert d["covariance"]["matrix"][0][1] is None
    assert np.isnan(ParameterTable.from_dict(d).covariance["matrix"][0, 1])
