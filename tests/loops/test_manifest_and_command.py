"""A second lab's files (issue 23): a manifest, command voltages, flipped channels, derived velocities.

The device is a Bingham damper, F = f_c(u) tanh(v / v_s) + c0 v, with a yield force f_c
growing with the command voltage u [V]; each test is a MATLAB file (time vector and an
N x 3 matrix of displacement [mm], velocity [mm/s], force [N] at 100 Hz), the voltage of
each file is in a manifest (CSV or spreadsheet), as labs keep it.  The fit must give
f_c back at every voltage, and every output must say "command [V]", not "current [A]".
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pandas as pd
import pytest
import scipy.io as sio
from click.testing import CliRunner

from mrid.cli import main
from mrid.energy import damping_table, loop_sense_message
from mrid.exceptions import InputError, LoopFormatError, TableError
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet, read_loops, write_csv, write_hdf5
from mrid.loops.manifest import read_manifest
from mrid.loops.velocity_source import velocity_derivation
from mrid.tables import ParameterTable, read_table

FS, FREQ, AMP_MM = 100.0, 1.0, 10.0   # [Hz], [Hz], [mm]
C0, V_S = 800.0, 0.01                 # [N*s/m], [m/s]
VOLTS = (0.5, 1.0, 2.0)               # [V]
RENAME = ["data_1=displacement[mm]", "data_2=velocity[mm/s]", "data_3=force[N]"]
RENAME_ARGS = [a for r in RENAME for a in ("--rename", r)]


def f_c(volts: float) -> float:
    """Yield force of the test device [N] at a command voltage [V]."""
    return 300.0 + 400.0 * volts


def rig_matrix(volts: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, 5.5 / FREQ, 1.0 / FS)
    x = AMP_MM * np.sin(2 * np.pi * FREQ * t)
    v = AMP_MM * 2 * np.pi * FREQ * np.cos(2 * np.pi * FREQ * t)
    force = f_c(volts) * np.tanh(v * 1e-3 / V_S) + C0 * v * 1e-3
    return t, np.column_stack([x, v, force])


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A folder of .mat tests and a manifest ``file,voltage[V],frequency[Hz],notes`` beside them."""
    folder = tmp_path_factory.mktemp("lab")
    rows = []
    for k, volts in enumerate(VOLTS):
        t, data = rig_matrix(volts)
        sio.savemat(folder / f"run{k}.mat", {"t": t[:, None], "data": data})
        rows.append({"file": f"run{k}.mat", "voltage[V]": volts, "frequency[Hz]": FREQ, "notes": "rig 2"})
    pd.DataFrame(rows).to_csv(folder / "manifest.csv", index=False)
    pd.DataFrame(rows).to_excel(folder / "manifest.xlsx", index=False)
    pd.DataFrame(rows).to_excel(folder / "manifest.ods", index=False, engine="odf")
    return folder


@pytest.mark.parametrize("name", ["manifest.csv", "manifest.xlsx", "manifest.ods"])
def test_manifest_gives_each_file_its_voltage(lab, name):
    records = read_loops([], manifest=lab / name, rename=RENAME)
    assert [r.test for r in records] == ["run0", "run1", "run2"]
    assert [r.current for r in records] == list(VOLTS)
    assert records.command_unit == "V" and {r.frequency for r in records} == {FREQ}


def test_fit_recovers_yield_force_per_voltage_and_says_volts(lab, tmp_path):
    out = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["fit", "--manifest", str(lab / "manifest.csv"), *RENAME_ARGS,
                                    "--model", "bingham", "--fix", "v_smooth=0.01", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "command[V]" in res.output and "current[A]" not in res.output
    d = json.loads(out.read_text())
    assert d["command_unit"] == "V" and d["units"]["current"] == "V"
    np.testing.assert_allclose([row["f_c"] for row in d["rows"]], [f_c(v) for v in VOLTS], rtol=1e-6)
    table = read_table(out)
    assert "outside [0.5, 2] V" in table.report() and "command[V]" in table.report()
    pred = tmp_path / "pred.csv"
    res = CliRunner().invoke(main, ["predict", str(out), "--manifest", str(lab / "manifest.xlsx"), *RENAME_ARGS,
                                    "-o", str(pred)])
    assert res.exit_code == 0, res.output
    assert "command[V]" in res.output
    assert pd.read_csv(pred).columns[1] == "command[V]"


def test_table_command_unit_round_trips_in_every_format(lab, tmp_path):
    table = fit_global(read_loops([], manifest=lab / "manifest.csv", rename=RENAME), "bingham",
                       fixed={"v_smooth": V_S}).table()
    assert table.command_unit == "V"
    for suffix in (".json", ".csv", ".h5"):
        back = read_table(table.write(tmp_path / f"p{suffix}"))
        assert back.command_unit == "V"
        np.testing.assert_array_equal(back.currents, table.currents)
        for name, values in table.values.items():
            np.testing.assert_array_equal(back.values[name], values)
    header = (tmp_path / "p.csv").read_text().splitlines()[0]
    assert header.startswith("command[V],f_c[N]")
    old = table.to_dict()
    del old["command_unit"]  # a file written before the command unit: coil currents
    assert ParameterTable.from_dict(old).command_unit == "A"
    with pytest.raises(TableError, match="command unit must be 'A' .* or 'V'"):
        ParameterTable.from_dict({**old, "command_unit": "W"})


def test_predict_refuses_another_command_unit(lab):
    table = fit_global(read_loops([], manifest=lab / "manifest.csv", rename=RENAME), "bingham",
                       fixed={"v_smooth": V_S}).table()
    amps = read_loops(lab / "run1.mat", rename=RENAME, current=1.0)
    from mrid.fitting import predict

    with pytest.raises(InputError, match=r"table is fitted to command voltages \[V\], the records give coil currents"):
        predict(table, amps)


def _record(volts: float, unit: str, test: str) -> LoopRecord:
    t, data = rig_matrix(volts)
    return LoopRecord(t, data[:, 0] * 1e-3, data[:, 2], volts, kind="linear", test=test, command_unit=unit)


def test_records_of_two_command_units_are_refused_together():
    with pytest.raises(LoopFormatError, match=r"mixes command units: .*a coil current \[A\], .*a command voltage"):
        RecordSet([_record(1.0, "A", "a"), _record(1.0, "V", "b")])


@pytest.mark.parametrize(("header", "option", "unit"), [
    ("voltage[V]", None, "V"), ("command[V]", None, "V"), ("Y[V]", None, "V"), ("voltage", None, "V"),
    ("current", "current=V", "V"), ("current[mA]", None, "A"), ("I", None, "A")])
def test_voltage_headers(tmp_path, header, option, unit):
    t, data = rig_matrix(1.0)
    path = tmp_path / "run.csv"
    pd.DataFrame({"time[s]": t, "D[mm]": data[:, 0], "F[N]": data[:, 2], header: 1000.0 if "mA" in header else 1.0}
                 ).to_csv(path, index=False)
    records = read_loops(path, units=option)
    assert records.command_unit == unit and records[0].current == pytest.approx(1.0)
    assert records[0].displacement.max() == pytest.approx(AMP_MM * 1e-3, rel=1e-3)  # D is displacement
    assert records[0].test == f"1{unit}"
    write_csv(records, tmp_path / "back.csv")
    write_hdf5(records, tmp_path / "back.h5")
    for back in (read_loops(tmp_path / "back.csv"), read_loops(tmp_path / "back.h5")):
        assert back.command_unit == unit and back[0].current == records[0].current


def test_accepted_units_print_as_written(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text("time,current[W],x,F\n0,1,0,1\n0.1,1,1,0\n")
    with pytest.raises(LoopFormatError, match=r"\(accepted: A, V, mA, mV\)"):
        read_loops(path)


def test_manifest_row_options_and_errors(lab, tmp_path):
    pd.DataFrame({"file": ["run0.mat", "run1.mat"], "current[mA]": [500, 1000], "flip": ["force", ""],
                  "rename": [";".join(RENAME)] * 2}).to_csv(lab / "amps.csv", index=False)
    records = read_loops([], manifest=lab / "amps.csv")
    assert records.command_unit == "A" and [r.current for r in records] == [0.5, 1.0]
    assert records[0].load[10] == pytest.approx(-rig_matrix(0.5)[1][10, 2])  # flipped for that file only
    assert records[1].load[10] == pytest.approx(rig_matrix(1.0)[1][10, 2])
    (tmp_path / "m.csv").write_text("path_to,voltage[V]\nrun0.mat,1\n")
    with pytest.raises(LoopFormatError, match="no 'file' column"):
        read_manifest(tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text("file,voltage[V]\nnothere.mat,1\n")
    with pytest.raises(LoopFormatError, match=r"m.csv, line 2: .*nothere.mat: no such file"):
        read_loops([], manifest=tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text(f"file,voltage[V]\n{lab / 'run0.mat'},high\n")
    with pytest.raises(LoopFormatError, match=r"m.csv, line 2, column 'voltage\[V\]': 'high' is not a number"):
        read_manifest(tmp_path / "m.csv")


def test_cli_without_loops_or_manifest_is_a_usage_error():
    res = CliRunner().invoke(main, ["fit"])
    assert res.exit_code == 2 and "Missing argument 'LOOPS...' (loop files, folders, or --manifest FILE)" in res.output


def test_flipped_force_is_reported_with_the_fix(lab):
    records = read_loops(lab / "run1.mat", rename=RENAME, current=1.0, flip="force")
    assert all(r.edc < 0 for r in damping_table(records).rows)
    message = loop_sense_message(records)
    assert message.startswith("1 of 1 record(s) (1A) dissipate negative energy") and "--flip force" in message
    assert loop_sense_message(read_loops(lab / "run1.mat", rename=RENAME, current=1.0)) is None
    res = CliRunner().invoke(main, ["ceq", str(lab / "run1.mat"), "--current", "1", *RENAME_ARGS, "--flip", "force"])
    assert res.exit_code == 0 and "mrid: warning: 1 of 1 record(s) (1A) dissipate negative" in res.output
    res = CliRunner().invoke(main, ["fit", str(lab / "run1.mat"), "--current", "1", *RENAME_ARGS, "--flip", "force",
                                    "--model", "bingham", "--fix", "v_smooth=0.01"])
    assert "mrid: warning: 1 of 1 record(s) (1A) dissipate negative" in res.output  # fit says it too
    twice = read_loops(lab / "run1.mat", rename=RENAME, current=1.0, flip="force,displacement")
    assert all(r.edc > 0 for r in damping_table(twice).rows)  # both flipped: the loop turns the right way


def test_flip_names_a_channel(lab):
    with pytest.raises(LoopFormatError, match="--flip 'velocity': expected force"):
        read_loops(lab / "run1.mat", rename=RENAME, current=1.0, flip="velocity")


def test_a_velocity_that_is_a_difference_of_displacement_is_derived():
    rng = np.random.default_rng(3)
    t, data = rig_matrix(1.0)
    x = data[:, 0] * 1e-3
    backward = np.concatenate(([0.0], np.diff(x) / np.diff(t)))
    assert velocity_derivation(t, x, backward) == "backward difference"
    assert velocity_derivation(t, x, np.round(np.gradient(x, t), 7)) == "central difference"
    measured = data[:, 1] * 1e-3 * (1 + 0.01 * rng.standard_normal(t.size))  # a tachometer, 1 % noise
    assert velocity_derivation(t, x, measured) is None


def test_plain_fit_of_rig_files_and_a_voltage_manifest(lab, tmp_path, caplog):
    """As the lab stored them: unnamed N x 3 matrices beside ``t``, a manifest ``file,voltage[V]``."""
    pd.DataFrame({"file": [str(lab / f"run{k}.mat") for k in range(3)], "voltage[V]": VOLTS}).to_csv(
        tmp_path / "manifest.csv", index=False)
    out = tmp_path / "p.json"
    with caplog.at_level(logging.WARNING, logger="mrid"):
        res = CliRunner().invoke(main, ["fit", "--manifest", str(tmp_path / "manifest.csv"), "--model", "bingham",
                                        "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "read data_1, data_2, data_3 as displacement, velocity" in caplog.text
    rows = json.loads(out.read_text())["rows"]
    np.testing.assert_allclose([row["f_c"] for row in rows], [f_c(v) for v in VOLTS], rtol=1e-3)


def test_a_manifest_of_one_column_is_read(tmp_path):
    from mrid.loops.manifest import read_manifest

    (tmp_path / "m.csv").write_text("file\na.csv\nb.csv\n")
    rows = read_manifest(tmp_path / "m.csv")
    assert [r.file.name for r in rows] == ["a.csv", "b.csv"]
