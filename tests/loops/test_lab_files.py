"""Loop files written the way lab software and rigs write them (issue 10).

One set of loops with a known C_eq is written by these tests in every layout a lab
exports (header styles, separators, decimal commas, extra channels, a measured
current, one file per current, a folder, BOM + CRLF, mm and kN, offsets); each must
give the damping table of the canonical CSV within 1 % at every setpoint, with one
record per setpoint.  Then every refusal: unmappable and ambiguous headers, a
current that wanders, mixed kinds and disagreeing units across files.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mrid.cli import main
from mrid.energy import damping_table
from mrid.exceptions import LoopFormatError
from mrid.loops import read_loops, write_csv, write_hdf5

pytestmark = pytest.mark.usefixtures("text_parser")  # numpy and pandas parsers (conftest)

FREQ, AMP = 2.0, 0.2          # [Hz], [rad]
FS = 400.0                     # [Hz]
CURRENTS = (0.0, 0.5, 1.0)     # [A]
SAMPLES = int(5.5 * FS / FREQ)  # 5.5 cycles per setpoint


def c_of(current: float) -> float:
    """Viscous coefficient of the test device [N*m*s/rad]: its exact C_eq (seed Eq. 1)."""
    return 1.0 + 2.0 * current


def frame(*, linear: bool = False) -> pd.DataFrame:
    """The loops in SI, one continuous log: time [s], current [A], displacement, load."""
    parts = []
    for k, cur in enumerate(CURRENTS):
        t = (k * SAMPLES + np.arange(SAMPLES)) / FS
        x = AMP * np.sin(2 * np.pi * FREQ * t)
        v = AMP * 2 * np.pi * FREQ * np.cos(2 * np.pi * FREQ * t)
        scale = 1e-2 if linear else 1.0  # a linear damper: 2 mm stroke ... in m, load in N
        c = c_of(cur) * (1e4 if linear else 1.0)
        parts.append(pd.DataFrame({"time": t, "current": cur, "displacement": x * scale,
                                   "load": c * v * scale}))
    return pd.concat(parts, ignore_index=True)


def ceqs(records) -> dict[float, float]:
    table = damping_table(records)
    assert len(table) == len(CURRENTS), [r.test for r in table.rows]
    return {round(r.current, 2): r.ceq for r in table.rows}


@pytest.fixture(scope="module")
def canonical(tmp_path_factory):
    """The canonical CSV (``name[unit]`` headers, SI) and its damping table."""
    path = tmp_path_factory.mktemp("canonical") / "loops.csv"
    df = frame().rename(columns={"time": "time[s]", "current": "current[A]",
                                 "displacement": "displacement[rad]", "load": "torque[N*m]"})
    df.to_csv(path, index=False)
    table = ceqs(read_loops(path))
    for cur, ceq in table.items():  # the known answer first
        assert ceq == pytest.approx(c_of(cur), rel=2e-3)
    return table


def assert_same_table(records, canonical, scale: float = 1.0) -> None:
    got = ceqs(records)
    assert sorted(got) == sorted(canonical)
    for cur, ceq in got.items():
        assert ceq / scale == pytest.approx(canonical[cur], rel=0.01), cur


def _rotary_deg(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    out["displacement"] = np.degrees(out["displacement"])
    return out


def test_parentheses_units_degrees_and_newton_metres(tmp_path, canonical):
    df = _rotary_deg(frame())
    df.columns = ["Time (s)", "Current (A)", "Angle (deg)", "Torque (N·m)"]
    path = tmp_path / "rig.csv"
    df.to_csv(path, index=False, encoding="utf-8")
    assert_same_table(read_loops(path), canonical)


def test_suffix_units(tmp_path, canonical):
    df = _rotary_deg(frame())
    df["current"] = df["current"] * 1e3
    df.columns = ["time_s", "current_mA", "angle_deg", "torque_Nm"]
    path = tmp_path / "rig.csv"
    df.to_csv(path, index=False)
    rs = read_loops(path)
    assert [r.test for r in rs] == ["0A", "0.5A", "1A"]
    assert_same_table(rs, canonical)


def test_semicolon_and_decimal_comma(tmp_path, canonical):
    df = _rotary_deg(frame())
    df.columns = ["Time [s]", "Coil current [A]", "theta [deg]", "Moment [Nm]"]
    path = tmp_path / "excel.csv"
    df.to_csv(path, index=False, sep=";", decimal=",")
    assert ";" in path.read_text().splitlines()[1] and "," in path.read_text().splitlines()[3]
    assert_same_table(read_loops(path), canonical)
    assert_same_table(read_loops(path, sep=";", decimal=","), canonical)


def test_tab_separated(tmp_path, canonical):
    df = frame()
    df.columns = ["t", "I", "x", "T"]
    path = tmp_path / "rig.tsv"
    df.to_csv(path, index=False, sep="\t")
    assert_same_table(read_loops(path), canonical)


def test_whitespace_separated_with_comments_and_quotes(tmp_path, canonical):
    df = frame()
    path = tmp_path / "rig.dat"
    body = df.to_csv(index=False, sep=" ", header=False)
    path.write_text("# exported by RigLab 3.2\n# operator: test\ntime current angle torque\n"
                    + body.replace("\n", "\n# marker\n", 1))
    assert_same_table(read_loops(path), canonical)
    quoted = tmp_path / "quoted.csv"
    df.rename(columns={"displacement": "position [rad]", "load": "torque [N*m]"}).to_csv(
        quoted, index=False, quoting=1)  # csv.QUOTE_ALL
    assert_same_table(read_loops(quoted), canonical)


def test_extra_channels_and_index_column_are_ignored_and_listed(tmp_path, canonical, caplog):
    df = frame()
    df.columns = ["time[s]", "current[A]", "displacement[rad]", "torque[N*m]"]
    df.insert(2, "temperature[degC]", 40.0)
    df["coil voltage[V]"] = 12.0
    path = tmp_path / "pandas.csv"
    df.to_csv(path)  # with pandas' unnamed index column
    with caplog.at_level(logging.INFO, logger="mrid"):
        rs = read_loops(path)
    assert_same_table(rs, canonical)
    listed = [r.message for r in caplog.records if "ignored column" in r.message]
    assert len(listed) == 1 and "'temperature[degC]' (column 4)" in listed[0] \
        and "'coil voltage[V]'" in listed[0] and "column 1" in listed[0]


def _measured(df: pd.DataFrame, seed: int = 3) -> pd.DataFrame:
    """2 mA noise and a slow 1 mA drift on the current, as a rig logs it."""
    out = df.copy()
    rng = np.random.default_rng(seed)
    n = len(out)
    out["current"] = out["current"] + rng.normal(0, 2e-3, n) + np.linspace(0, 1e-3, n)
    return out


def test_measured_current_gives_one_record_per_setpoint(tmp_path, canonical, caplog):
    df = _measured(frame())
    path = tmp_path / "log.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    with caplog.at_level(logging.WARNING, logger="mrid"):
        rs = read_loops(path)
    assert not caplog.records  # 2 mA noise is well inside the 20 mA default tolerance
    assert len(rs) == 3 and [r.n_samples for r in rs] == [SAMPLES] * 3
    for r, cur in zip(rs, CURRENTS, strict=True):
        assert r.current == pytest.approx(cur, abs=1.5e-3)
        assert r.current == float(np.median(r.current_trace))
        assert np.std(r.current_trace) == pytest.approx(2e-3, rel=0.15)  # the raw trace is kept
    assert_same_table(rs, canonical)


def test_measured_current_spread_beyond_tolerance_is_a_warning(tmp_path, caplog):
    df = frame()
    df["current"] = df["current"] + np.random.default_rng(1).normal(0, 3e-3, len(df))
    path = tmp_path / "noisy.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    with caplog.at_level(logging.WARNING, logger="mrid"):
        rs = read_loops(path, current_tolerance=0.012)
    assert len(rs) == 3
    spread = [r.message for r in caplog.records if "varies by" in r.message]
    assert len(spread) == 3 and "tolerance 0.012 A" in spread[0] and "lines 2-" in spread[0]


def test_current_that_wanders_between_setpoints_is_a_varying_command(tmp_path):
    df = frame()
    df["current"] = np.linspace(0, 1, len(df))  # a ramp, no plateau
    path = tmp_path / "ramp.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    # issue 20: a command that varies within a test is one record followed sample by sample ...
    (record,) = read_loops(path)
    assert record.varying_command
    np.testing.assert_allclose(record.command, df["current"].to_numpy())
    # ... and refused as setpoints only when setpoints are asked for
    with pytest.raises(LoopFormatError, match=r"ramp\.csv: the current wanders between setpoints"):
        read_loops(path, command="setpoints")


def test_one_file_per_current_together_glob_and_cli(tmp_path, canonical):
    df = frame()
    paths = []
    for cur, part in df.groupby("current"):
        p = tmp_path / f"run_{cur:g}A.csv"
        part.rename(columns={"load": "torque"}).to_csv(p, index=False)
        paths.append(p)
    assert_same_table(read_loops(paths), canonical)
    assert_same_table(read_loops(str(tmp_path / "run_*.csv")), canonical)
    res = CliRunner().invoke(main, ["ceq", *map(str, paths), "--json"])
    assert res.exit_code == 0, res.output
    got = {round(r["current"], 2): r["ceq"] for r in __import__("json").loads(res.stdout)}
    assert got == pytest.approx(canonical, rel=0.01)


def test_files_without_current_column(tmp_path, canonical):
    df = frame()
    folder = tmp_path / "by_name"
    folder.mkdir()
    for cur, part in df.groupby("current"):
        part.drop(columns="current").rename(columns={"load": "torque"}).to_csv(
            folder / f"test_{cur:g}A.csv", index=False)
    by_name = read_loops(folder, pattern=r"test_(?P<current>[0-9.]+)A\.csv")
    assert_same_table(by_name, canonical)
    one = folder / "test_0.5A.csv"
    rs = read_loops(one, current=0.5)
    assert len(rs) == 1 and rs[0].current == 0.5
    # a current from the file name or --current is no measurement: no current_trace is made up
    assert all(r.current_trace is None for r in (*by_name, *rs))
    with pytest.raises(LoopFormatError, match="missing column current; give --current"):
        read_loops(one)
    with pytest.raises(LoopFormatError, match="applies to one file"):
        read_loops([one, folder / "test_1A.csv"], current=0.5)


def test_folder_of_headed_files(tmp_path, canonical):
    df = frame()
    folder = tmp_path / "runs"
    folder.mkdir()
    (folder / "README.md").write_text("rig notes\n")
    for k, (_, part) in enumerate(df.groupby("current")):
        sep = "\t" if k == 1 else ","
        part.rename(columns={"time": "Time (s)", "load": "Torque (Nm)"}).to_csv(
            folder / f"part{k}.{'tsv' if k == 1 else 'csv'}", index=False, sep=sep)
    rs = read_loops(folder)
    assert [r.test for r in rs] == ["part0", "part1", "part2"]
    assert_same_table(rs, canonical)


def test_bom_and_crlf(tmp_path, canonical):
    df = frame().rename(columns={"time": "Time[s]", "load": "Torque[N*m]"})
    text = df.to_csv(index=False, lineterminator="\r\n")
    path = tmp_path / "windows.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert_same_table(read_loops(path), canonical)


def test_linear_damper_in_mm_and_kn(tmp_path):
    df = frame(linear=True)
    canonical_path = tmp_path / "si.csv"
    df.rename(columns={"displacement": "displacement[m]", "load": "force[N]"}).to_csv(
        canonical_path, index=False)
    reference = ceqs(read_loops(canonical_path))
    for cur, ceq in reference.items():
        assert ceq == pytest.approx(c_of(cur) * 1e4, rel=2e-3)  # [N*s/m]
    rig = df.copy()
    rig["displacement"] *= 1e3
    rig["load"] *= 1e-3
    path = tmp_path / "damper.csv"
    rig.rename(columns={"displacement": "Stroke (mm)", "load": "Force (kN)"}).to_csv(path, index=False)
    rs = read_loops(path)
    assert rs.kind == "linear"
    assert_same_table(rs, reference)


def test_constant_offsets_on_displacement_and_torque(tmp_path, canonical):
    df = frame()
    df["displacement"] += 1.3
    df["load"] -= 7.0
    path = tmp_path / "offsets.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    assert_same_table(read_loops(path), canonical)


def test_columns_and_rename_options(tmp_path, canonical):
    df = frame()
    df.insert(1, "Kanal 2", 0.0)
    df.columns = ["Zeit", "Kanal 2", "Strom", "Weg", "Mz"]
    path = tmp_path / "export.csv"
    df.to_csv(path, index=False)
    rs = read_loops(path, columns="time,skip,current,displacement,torque")
    assert_same_table(rs, canonical)
    rs = read_loops(path, rename=["Zeit=time", "Strom=current[A]", "Weg=angle", "Mz=torque[N*m]"])
    assert_same_table(rs, canonical)
    headerless = tmp_path / "raw.txt"
    df.to_csv(headerless, index=False, header=False, sep=" ")
    assert_same_table(read_loops(headerless, columns="time,skip,current,displacement,torque"),
                      canonical)
    with pytest.raises(LoopFormatError, match="has 5 columns, the columns option gives 4"):
        read_loops(path, columns="time,current,displacement,torque")
    with pytest.raises(LoopFormatError, match="--rename: no column 'strain'"):
        read_loops(path, rename=["strain=torque"])


# --- refusals ---

def _write(tmp_path, name: str, header: str) -> str:
    df = frame()
    if len(header.split(",")) == 5:
        df.insert(3, "copy", df["displacement"])
    path = tmp_path / name
    df.to_csv(path, index=False, header=header.split(","))
    return str(path)


def test_unmappable_header_lists_found_expected_and_the_unit_styles(tmp_path):
    path = _write(tmp_path, "odd.csv", "Zeit (s),Strom (A),Weg (mm),Kraft (N)")
    with pytest.raises(LoopFormatError) as info:
        read_loops(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: line 1: cannot map the header")
    assert "missing column time, current, displacement, torque or force" in msg
    assert "'Zeit (s)' -> ignored" in msg and "expected time, current, displacement" in msg
    assert "name[unit] (time[s]), name (unit) (Time (s)) or name_unit (time_s)" in msg


def test_ambiguous_header_names_both_columns(tmp_path):
    path = _write(tmp_path, "two.csv", "time,current,angle (deg),theta,torque")
    with pytest.raises(LoopFormatError, match=r"ambiguous header: 'angle \(deg\)' \(column 3\) "
                                              r"and 'theta' \(column 4\) both map to displacement"):
        read_loops(path)


@pytest.mark.parametrize(("header_a", "header_b", "match"), [
    ("time,current,angle,torque", "time,current,position,force",
     r"b\.csv: mixed kinds across files: .*a\.csv is rotary \(torque\), .*b\.csv is linear \(force\)"),
    ("time,current,angle[deg],torque", "time,current,angle,torque",
     r"b\.csv: units disagree across files: displacement is in 'rad' here but in 'deg' in .*a\.csv"),
], ids=["kinds", "units"])
def test_files_read_together_must_agree(tmp_path, header_a, header_b, match):
    a = _write(tmp_path, "a.csv", header_a)
    b = _write(tmp_path, "b.csv", header_b)
    with pytest.raises(LoopFormatError, match=match):
        read_loops([a, b])


def test_degrees_and_the_degree_sign_agree(tmp_path):
    a = _write(tmp_path, "a.csv", "time,current,angle[deg],torque")
    c = _write(tmp_path, "c.csv", "time,current,angle[°],torque")
    assert len(read_loops([a, c])) == 6  # deg and ° agree


def test_cli_refusals_are_one_line(tmp_path):
    path = _write(tmp_path, "odd.csv", "Zeit,Strom,Weg,Kraft")
    res = CliRunner().invoke(main, ["ceq", path])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mrid: error: {path}: line 1: cannot map")
    res = CliRunner().invoke(main, ["ceq", str(tmp_path / "nothing_*.csv")])
    assert res.exit_code == 2 and "no file matches this pattern" in res.stderr


def test_write_csv_keeps_the_measured_current(tmp_path):
    df = _measured(frame())
    path = tmp_path / "log.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    rs = read_loops(path)
    back_path = tmp_path / "back.csv"
    write_csv(rs, back_path)
    write_hdf5(rs, tmp_path / "back.h5")
    for back in (read_loops(back_path), read_loops(tmp_path / "back.h5")):
        for a, b in zip(rs, back, strict=True):
            assert a.test == b.test and a.current == b.current
            assert np.array_equal(a.current_trace, b.current_trace)


def test_nominal_test_groups_records_of_one_condition(tmp_path):
    """Five tests at one nominal frequency are one series, whatever their estimated frequency."""
    parts = []
    for k, cur in enumerate((0.0, 0.25, 0.5, 0.75, 1.0)):
        f = FREQ * (1 + (k - 2) * 1.5e-4)  # the rig's 1.9994 ... 2.0006 Hz
        t = np.arange(SAMPLES) / FS
        x = AMP * np.sin(2 * np.pi * f * t)
        v = AMP * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
        parts.append(pd.DataFrame({"test": f"r{k}", "time": t, "current": cur,
                                   "displacement": x, "torque": c_of(cur) * v}))
    path = tmp_path / "runs.csv"
    pd.concat(parts).to_csv(path, index=False)
    table = damping_table(read_loops(path))
    assert len({r.measured_frequency for r in table.rows}) == 5  # still reported per record
    groups = table.groups()
    assert list(groups) == ["2 Hz, 0.2 rad"] and len(groups["2 Hz, 0.2 rad"]) == 5
    assert all(math.isclose(r.ceq, c_of(r.current), rel_tol=0.01) for r in table.rows)


def _bouc_wen_log(tmp_path, measured: bool):
    """A Bouc-Wen device (n = 2) logged continuously over three setpoints, the current
    clean or measured (2 mA noise, 1 mA drift)."""
    from mrid.models._bouc_wen_kernels import z_path

    fs, f, amp = 250.0, 1.0, 0.3
    t = np.arange(int(4.5 * fs / f)) / fs
    x = amp * np.sin(2 * np.pi * f * t)
    v = np.gradient(x, t)
    z = z_path(x, 1.0, 20.0, 10.0, 0.0)
    rng = np.random.default_rng(11)
    parts = []
    for k, cur in enumerate(CURRENTS):
        alpha, c = 2.0 + 4.0 * cur, 0.3 + 0.4 * cur
        torque = c * v + alpha * z + rng.normal(0, 0.02, t.size)
        parts.append(pd.DataFrame({"time[s]": t + k * t.size / fs, "current[A]": cur,
                                   "angle[rad]": x, "torque[N*m]": torque}))
    df = pd.concat(parts, ignore_index=True)
    if measured:
        df["current[A]"] = _measured(df.rename(columns={"current[A]": "current"}))["current"]
    path = tmp_path / ("measured.csv" if measured else "clean.csv")
    df.to_csv(path, index=False)
    return path


def test_fit_on_measured_current_matches_the_clean_fit(tmp_path):
    import json

    fits = {}
    for measured in (False, True):
        path = _bouc_wen_log(tmp_path, measured)
        res = CliRunner().invoke(main, ["-q", "fit", str(path), "--json", "--starts", "2"])
        assert res.exit_code == 0, res.output
        fits[measured] = json.loads(res.stdout)
    clean, noisy = fits[False], fits[True]
    assert clean["nrmse"] < 0.05
    assert noisy["nrmse"] == pytest.approx(clean["nrmse"], rel=0.02)
    assert len(noisy["records"]) == len(clean["records"]) == 3


def test_cli_loop_options_reach_the_reader(tmp_path, canonical, caplog):
    df = frame()
    df.insert(1, "Temp", 25.0)
    df.columns = ["Zeit", "Temp", "Strom", "Weg", "Mz"]
    path = tmp_path / "export.txt"
    df.to_csv(path, index=False, sep="\t", decimal=",")
    runner = CliRunner()
    with caplog.at_level(logging.INFO, logger="mrid"):
        res = runner.invoke(main, ["-v", "ceq", str(path), "--json", "--sep", "tab", "--decimal",
                                   ",", "--rename", "Zeit=time", "--rename", "Strom=current",
                                   "--rename", "Weg=angle[rad]", "--rename", "Mz=T (N*m)",
                                   "--current-tolerance", "0.05"])
    assert res.exit_code == 0, res.output
    got = {round(r["current"], 2): r["ceq"] for r in __import__("json").loads(res.stdout)}
    assert got == pytest.approx(canonical, rel=0.01)
    assert "ignored column(s) 'Temp' (column 2)" in caplog.text
    res = runner.invoke(main, ["ceq", str(path), "--columns", "time,skip,current,displacement"])
    assert res.exit_code == 2 and "has 5 columns, the columns option gives 4" in res.stderr


def test_folder_of_device_runs_each_with_every_current(tmp_path, canonical):
    """One file per run, each run through every setpoint: records per (run, setpoint)."""
    folder = tmp_path / "runs"
    folder.mkdir()
    for run in ("monday", "tuesday"):
        frame().rename(columns={"load": "torque"}).to_csv(folder / f"{run}.csv", index=False)
    rs = read_loops(folder)
    assert [r.test for r in rs] == [f"{run}@{cur}" for run in ("monday", "tuesday")
                                    for cur in ("0A", "0.5A", "1A")]
    table = damping_table(rs)
    assert sorted(table.groups()) == ["monday", "tuesday"]  # one series per run
    for row in table.rows:
        assert row.ceq == pytest.approx(canonical[round(row.current, 2)], rel=0.01)


def test_hdf5_and_text_files_together(tmp_path, canonical):
    df = _rotary_deg(frame())
    first = tmp_path / "first.csv"
    df[df["current"] < 0.75].rename(columns={"displacement": "angle[deg]", "load": "torque"}).to_csv(
        first, index=False)
    last = read_loops(first)  # the same loops at 1 A, stored in SI by mrid
    write_hdf5([r.with_(current=1.0, test="1A") for r in last if r.current == 0.5],
               tmp_path / "last.h5")
    rs = read_loops([first, tmp_path / "last.h5"])
    assert [r.test for r in rs] == ["0A", "0.5A", "1A"]
    assert damping_table(rs).rows[-1].ceq == pytest.approx(canonical[0.5], rel=0.01)


def test_current_drifting_within_a_record_is_a_warning(tmp_path, caplog):
    df = frame()
    per_record = np.tile(np.linspace(0.0, 0.014, SAMPLES), len(CURRENTS))  # 14 mA of 20 mA
    df["current"] = df["current"] + per_record
    path = tmp_path / "drift.csv"
    df.rename(columns={"load": "torque"}).to_csv(path, index=False)
    with caplog.at_level(logging.WARNING, logger="mrid"):
        rs = read_loops(path)
    assert len(rs) == 3
    drifts = [r.message for r in caplog.records if "drifts" in r.message]
    assert len(drifts) == 3 and "drift.csv: lines 2-" in drifts[0]
    assert "tolerance 0.0203 A" in drifts[0]  # 2 % of the 1.014 A range
    assert rs[1].current == pytest.approx(0.507, abs=1e-3)  # the median of the record
