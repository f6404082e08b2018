"""MATLAB files as rigs save them (issue 23): v5 by scipy.io.savemat, v7.3 written with h5py.

A viscous damper F = c v of known c [N*s/m] is written as a time vector ``t`` and an
N x 3 matrix of displacement [mm], velocity [mm/s] and force [N] at 100 Hz; the damping
table must give c back (C_eq of a viscous load is c), whatever the MAT layout (vectors,
a matrix, a k x N matrix, struct fields, v5 or v7.3) and however the columns are mapped.
Then the refusals: ambiguous names, a struct nested too deep, a compressed variable
that inflates beyond the limit, a v7.3 dataset declaring more than the limit.
"""

from __future__ import annotations

import logging

import h5py
import numpy as np
import pytest
import scipy.io as sio
from click.testing import CliRunner

from mrid.cli import main
from mrid.energy import damping_table
from mrid.exceptions import LoopFormatError
from mrid.loops import mat_io, read_loops

FS, FREQ, AMP_MM = 100.0, 1.0, 10.0   # [Hz], [Hz], [mm]
C = 2500.0                             # [N*s/m]
RENAME = ["data_1=displacement[mm]", "data_2=velocity[mm/s]", "data_3=force[N]"]


def rig() -> tuple[np.ndarray, np.ndarray]:
    """Time [s] and the N x 3 matrix: displacement [mm], velocity [mm/s], force [N]."""
    t = np.arange(0.0, 5.5 / FREQ, 1.0 / FS)
    x = AMP_MM * np.sin(2 * np.pi * FREQ * t)
    v = AMP_MM * 2 * np.pi * FREQ * np.cos(2 * np.pi * FREQ * t)
    return t, np.column_stack([x, v, C * v * 1e-3])


def write_v73(path, variables: dict) -> None:
    """A MATLAB v7.3 file as MATLAB writes it: HDF5 behind a 512-byte header, arrays transposed."""
    def put(group, name, value):
        if isinstance(value, dict):
            sub = group.create_group(name)
            sub.attrs["MATLAB_class"] = np.bytes_("struct")
            for key, val in value.items():
                put(sub, key, val)
            return
        d = group.create_dataset(name, data=np.atleast_2d(np.asarray(value, dtype=float)).T)
        d.attrs["MATLAB_class"] = np.bytes_("double")

    with h5py.File(path, "w", userblock_size=512) as fh:
        for key, val in variables.items():
            put(fh, key, val)
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(116))


def c_eq(records) -> float:
    return float(damping_table(records).rows[0].ceq)


def test_v5_matrix_renamed_gives_c(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t[:, None], "data": data, "cal": np.eye(3), "note": "rig 2"}, do_compression=True)
    records = read_loops(path, rename=RENAME, current=0.5)
    r = records[0]
    assert (r.kind, r.current, r.command_unit) == ("linear", 0.5, "A")
    np.testing.assert_allclose(r.displacement, data[:, 0] * 1e-3, rtol=1e-15)
    np.testing.assert_allclose(r.velocity, data[:, 1] * 1e-3, rtol=1e-15)
    assert c_eq(records) == pytest.approx(C, rel=0.01)


def test_columns_and_units_map_matrix_columns(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "data": data})  # t as a 1 x N row vector
    records = read_loops(path, columns="time,displacement,velocity,force",
                         units="displacement=mm,velocity=mm/s", current=1.0)
    assert c_eq(records) == pytest.approx(C, rel=0.01)


def test_struct_fields_and_scalar_voltage(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"rig": {"time": t, "D": data[:, 0], "F": data[:, 2], "voltage": 1.5, "fs": FS}})
    records = read_loops(path, units="displacement=mm")
    r = records[0]
    assert (r.current, r.command_unit, r.velocity) == (1.5, "V", None)
    assert c_eq(records) == pytest.approx(C, rel=0.01)


def test_k_by_n_matrix_read_by_rows(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "data": data.T})
    records = read_loops(path, rename=RENAME, current=0.5)
    np.testing.assert_array_equal(records[0].load, data[:, 2])


def test_v73_matches_v5(tmp_path):
    t, data = rig()
    sio.savemat(tmp_path / "v5.mat", {"t": t[:, None], "data": data, "rig": {"current": 0.25}})
    write_v73(tmp_path / "v73.mat", {"t": t[:, None], "data": data, "rig": {"current": 0.25}})
    with h5py.File(tmp_path / "v73.mat") as fh:
        assert fh["data"].shape == (3, t.size)  # stored transposed, as MATLAB does
    a, b = (read_loops(tmp_path / name, rename=RENAME)[0] for name in ("v5.mat", "v73.mat"))
    assert (a.current, b.current) == (0.25, 0.25)
    for field in ("time", "displacement", "velocity", "load"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_verbose_lists_columns_and_left_out(tmp_path, caplog):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "data": data, "cal": np.eye(3), "note": "x"})
    with caplog.at_level(logging.INFO, logger="mrid"):
        read_loops(path, rename=RENAME, current=0.5)
    text = caplog.text
    assert "columns t, data_1, data_2, data_3" in text
    assert "cal (3 x 3, not 550 samples)" in text and "note (text)" in text


def test_cli_ceq_reads_mat(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "data": data})
    args = ["ceq", str(path), "--current", "0.5", "--json"] + [a for r in RENAME for a in ("--rename", r)]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert '"ceq' in res.output


def test_ambiguous_names_refused(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "a": {"force": data[:, 2]}, "b": {"force": data[:, 2]}, "x": data[:, 0]})
    with pytest.raises(LoopFormatError, match=r"ambiguous variables: 'a.force' and 'b.force'"):
        read_loops(path, current=0.5)


def test_columns_count_must_match(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t, "data": data})
    with pytest.raises(LoopFormatError,
                       match=r"has 4 columns \(t, data_1, data_2, data_3\), the columns option gives 3"):
        read_loops(path, columns="time,displacement,force", current=0.5)


def test_struct_nesting_limit(tmp_path):
    t, data = rig()
    nested: dict = {"force": data[:, 2]}
    for _ in range(mat_io.MAX_STRUCT_DEPTH + 1):
        nested = {"s": nested}
    path = tmp_path / "deep.mat"
    write_v73(path, {"t": t[:, None], "x": data[:, :1], "deep": nested})
    with pytest.raises(LoopFormatError, match="nests deeper than 8 levels"):
        read_loops(path, current=0.5)


def test_compressed_variable_inflating_beyond_limit_refused(tmp_path, monkeypatch):
    t, _ = rig()
    path = tmp_path / "bomb.mat"
    sio.savemat(path, {"t": t, "zeros": np.zeros(200_000)}, do_compression=True)  # 1.6 MB inflated
    assert path.stat().st_size < 20_000
    monkeypatch.setattr(mat_io, "MAX_DATASET_BYTES", 1_000_000)
    with pytest.raises(LoopFormatError, match="more than 1000000 bytes"):
        read_loops(path, current=0.5)


def test_v73_declared_size_refused(tmp_path, monkeypatch):
    t, data = rig()
    path = tmp_path / "big.mat"
    write_v73(path, {"t": t[:, None], "data": data})
    monkeypatch.setattr(mat_io, "MAX_DATASET_BYTES", 1000)
    with pytest.raises(LoopFormatError, match="declares .* values"):
        read_loops(path, current=0.5)


def test_not_a_mat_file(tmp_path):
    path = tmp_path / "junk.mat"
    path.write_bytes(b"\x00\x01garbage" * 20)
    with pytest.raises(LoopFormatError, match="junk.mat: "):
        read_loops(path, current=0.5)


def test_unnamed_matrix_roles_inferred_from_the_derivative(tmp_path, caplog):
    t, data = rig()  # a viscous force is c times the velocity: never taken for the velocity
    rng = np.random.default_rng(5)
    measured_v = data[:, 1] * (1 + 0.01 * rng.standard_normal(t.size))  # a tachometer's noise
    path = tmp_path / "run.mat"
    sio.savemat(path, {"t": t[:, None], "data": np.column_stack([data[:, 2], data[:, 0], measured_v])})
    with caplog.at_level(logging.WARNING, logger="mrid"):
        records = read_loops(path, current=0.5, units="displacement=mm,velocity=mm/s")
    assert "read data_2, data_3, data_1 as displacement, velocity" in caplog.messages[0]
    np.testing.assert_array_equal(records[0].load, data[:, 2])
    assert c_eq(records) == pytest.approx(C, rel=0.01)


def test_no_inference_when_no_column_is_a_derivative(tmp_path):
    t, data = rig()
    rng = np.random.default_rng(6)
    path = tmp_path / "run.mat"
    noise = rng.standard_normal((t.size, 2))
    sio.savemat(path, {"t": t, "data": np.column_stack([data[:, 0], noise])})
    with pytest.raises(LoopFormatError, match=r"cannot map the variables to loop columns: missing displacement, "
                                              r"torque or force; found t -> time, data_1 -> ignored"):
        read_loops(path, current=0.5)


def test_simulink_to_workspace_forms(tmp_path):
    """[t, u] arrays and structures with time, each with its own (equal) time base."""
    t, data = rig()
    path = tmp_path / "sim.mat"
    sio.savemat(path, {"dist": np.column_stack([t, data[:, 0]]), "forc": np.column_stack([t, data[:, 2]]),
                       "vel": {"time": t[:, None], "signals": {"values": data[:, 1:2], "label": "v"},
                               "blockName": "model/vel"}})
    r = read_loops(path, current=0.5, units="displacement=mm,velocity=mm/s")[0]
    np.testing.assert_array_equal(r.time, t)
    np.testing.assert_array_equal(r.load, data[:, 2])
    np.testing.assert_allclose(r.velocity, data[:, 1] * 1e-3, rtol=1e-15)


def test_time_from_the_sampling_step(tmp_path):
    t, data = rig()
    path = tmp_path / "run.mat"
    sio.savemat(path, {"Ts": 1.0 / FS, "dist": data[:, 0], "forc": data[:, 2]})
    r = read_loops(path, current=0.5, units="displacement=mm")[0]
    np.testing.assert_allclose(r.time, t, rtol=0, atol=1e-12)
    assert c_eq(read_loops(path, current=0.5, units="displacement=mm")) == pytest.approx(C, rel=0.01)


def test_a_fifo_named_mat_is_never_opened(tmp_path):
    import os

    from mrid.loops import loop_format

    fifo = tmp_path / "run.mat"
    os.mkfifo(fifo)
    assert mat_io.mat_version(fifo) is None  # an open() would block until a writer comes
    assert loop_format(fifo) == "mat"  # by its suffix
    with pytest.raises(LoopFormatError, match="FIFO"):
        read_loops(fifo, current=0.5)
