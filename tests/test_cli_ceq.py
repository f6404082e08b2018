"""``mrid ceq`` end to end: unseen loops against an independent C_eq, and every bad input."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from mrid.cli import main
from mrid.models._bouc_wen_kernels import z_path

# an MR device mrid has never seen: viscous + Bouc-Wen (n = 2), parameters per current
BW_A, BW_BETA, BW_GAMMA = 1.0, 30.0, 20.0  # [-], [1/rad^2], [1/rad^2]
FREQ, AMP = 1.3, 0.25  # [Hz], [rad]
DEVICE = {0.0: (1.0, 0.2), 0.5: (2.0, 0.35), 1.0: (3.0, 0.5)}  # I [A] -> alpha [N*m], c


def independent_ceq(alpha: float, c: float) -> float:
    """C_eq from the ODE in the phase theta (solve_ivp), no shoelace, no sampling."""
    w = 2 * math.pi * FREQ

    def rhs(theta, y):
        z = y[0]
        xp = AMP * math.cos(theta)  # dx/dtheta
        dz = -BW_GAMMA * abs(xp) * z * abs(z) - BW_BETA * xp * z * z + BW_A * xp
        return [dz, (c * w * xp + alpha * z) * xp]  # dE/dtheta = T dx/dtheta

    sol = solve_ivp(rhs, (0, 8 * math.pi), [0.0, 0.0], rtol=1e-10, atol=1e-12,
                    t_eval=[6 * math.pi, 8 * math.pi], method="LSODA")
    edc = sol.y[1, 1] - sol.y[1, 0]
    return edc / (2 * math.pi ** 2 * FREQ * AMP ** 2)


def write_unseen(path, unit: str) -> None:
    fs = 997.0
    t = np.arange(0.0, 4.6 / FREQ, 1 / fs)
    x = AMP * np.sin(2 * np.pi * FREQ * t + 0.4)
    v = np.gradient(x, t)
    z = z_path(x, BW_A, BW_BETA, BW_GAMMA, 0.0)
    rng = np.random.default_rng(7)
    parts = []
    for cur, (alpha, c) in DEVICE.items():
        torque = c * v + alpha * z
        torque = torque + rng.normal(0, 0.005 * np.abs(torque).max(), t.size)
        parts.append(pd.DataFrame({"time": t, "I": cur, "angle": x, "torque": torque}))
    df = pd.concat(parts)
    if unit == "deg":
        df["angle"] = np.degrees(df["angle"])
    df.rename(columns={"angle": f"angle[{unit}]"}).to_csv(path, index=False)


@pytest.mark.parametrize("unit", ["rad", "deg"])
def test_ceq_on_unseen_loops_within_1_percent(tmp_path, unit):
    path = tmp_path / f"unseen_{unit}.csv"
    write_unseen(path, unit)
    out = tmp_path / "table.json"
    res = CliRunner().invoke(main, ["ceq", str(path), "--json", "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["current"] for r in rows] == [0.0, 0.5, 1.0]
    for row in rows:
        expected = independent_ceq(*DEVICE[row["current"]])
        assert row["ceq"] == pytest.approx(expected, rel=0.01), row
        assert row["amplitude"] == pytest.approx(AMP, rel=1e-3)
        assert row["frequency"] == pytest.approx(FREQ, rel=1e-3)
    saved = json.loads(out.read_text())
    assert saved["units"]["ceq"] == "N*m*s/rad" and len(saved["records"]) == 3


def test_ceq_text_table_outputs_and_plot(tmp_path):
    path = tmp_path / "unseen.csv"
    write_unseen(path, "deg")
    runner = CliRunner()
    for name in ("t.csv", "t.h5"):
        res = runner.invoke(main, ["ceq", str(path), "-o", str(tmp_path / name)])
        assert res.exit_code == 0 and (tmp_path / name).is_file()
    lines = res.stdout.strip().splitlines()
    assert lines[0].split()[:2] == ["test", "current[A]"] and len(lines) == 4
    assert len({len(line) for line in lines}) == 1  # aligned
    with h5py.File(tmp_path / "t.h5") as fh:
        assert fh["damping/ceq"].attrs["units"] == "N*m*s/rad"
    res = runner.invoke(main, ["ceq", str(path), "--plot", str(tmp_path / "fig.png")])
    assert res.exit_code == 0 and (tmp_path / "fig.png").stat().st_size > 1000


def test_ceq_on_bundled_seed_gearbox():
    from mrid.datasets import seed_gearbox_path

    res = CliRunner().invoke(main, ["ceq", str(seed_gearbox_path("csv")), "--json"])
    assert res.exit_code == 0
    rows = json.loads(res.stdout)
    assert len(rows) == 7 and all(r["cycles_used"] == 4 for r in rows)


def test_help_and_version():
    runner = CliRunner()
    res = runner.invoke(main, ["ceq", "-h"])
    assert res.exit_code == 0 and "--pattern" in res.stdout and "--json" in res.stdout
    assert runner.invoke(main, ["--version"]).exit_code == 0


@pytest.mark.parametrize(("args", "message"), [
    (["validate", "--scenario", "zigzag"], "Invalid value for '--scenario': 'zigzag' is not one of"),
    (["predict", "p.json", "l.csv", "--clamp", "--extrapolate"], "give --clamp or --extrapolate, not both"),
    (["table", "p.json"], "Missing option '--current' (see 'mrid table -h')"),
    (["ceq"], "Missing argument 'LOOPS...' (loop files, folders, or --manifest FILE) (see 'mrid ceq -h')"),
    (["fit", "l.csv", "--starts", "0"], "Invalid value for '--starts'"),
    (["--bogus"], "No such option '--bogus'"),
    (["bogus"], "No such command 'bogus'"),
])
def test_usage_errors_are_one_line_exit_2(args, message):
    res = CliRunner().invoke(main, args, prog_name="mrid")
    assert res.exit_code == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrid: error: ") and message in lines[0], res.stderr


def test_cli_choices_match_the_library():
    from mrid import cli
    from mrid.current_laws import METHODS
    from mrid.models.registry import MODELS

    assert cli._LAWS == METHODS
    for command in ("fit", "report"):
        help_text = next(p.help for p in main.commands[command].params if p.name == "model")
        assert all(name in help_text for name in MODELS), help_text


HEAD = "time,current,displacement,torque\n"
GOOD = "".join(f"{i / 100},0,{math.sin(i / 10)},{math.cos(i / 10)}\n" for i in range(200))


def _bad(tmp_path, name, content):
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


BAD_INPUTS = [
    ("missing.csv", None, "no such file"),
    ("empty.csv", "", "empty file"),
    ("unknown.csv", "Zeit,Strom,Winkel,Drehmoment\n0,0,0,0\n",
     "cannot map the header to loop columns: missing column time, current, displacement"),
    ("missing_col.csv", "time,current,torque\n0,0,0\n", "missing column displacement"),
    ("text.csv", HEAD + "0,0,0,0\n0.1,0,zero,1\n", "column 'displacement', line 3: not a number"),
    ("nan.csv", HEAD + "0,0,0,0\n0.1,0,NaN,1\n", "column 'displacement', line 3: missing or NaN"),
    ("inf.csv", HEAD + "0,0,0,0\n0.1,0,0,inf\n", "column 'torque', line 3: infinite"),
    ("backwards.csv", HEAD + "0,0,0,0\n0.2,0,1,1\n0.1,0,2,2\n", "line 4: time is decreasing"),
    ("dup.csv", HEAD + "0,0,0,0\n0.1,0,1,1\n0.1,0,2,2\n", "line 4: time is duplicated"),
    ("short.csv", HEAD + "".join(GOOD.splitlines(True)[:50]), "shorter than one full cycle"),
    ("flat.csv", HEAD + "".join(f"{i / 100},0,0.5,{i}\n" for i in range(50)),
     "zero displacement amplitude"),
    ("mixed.csv", "time,current,displacement[mm],torque\n" + GOOD, "mixed units"),
    ("mega.csv", "time,current,displacement,torque[MN*m]\n" + GOOD, "a capital M reads as mega"),
    ("ragged.csv", "time;current;displacement;torque\n0;0\n1;2;3\n",
     "cannot tell the separator"),
    ("junk.h5", b"\x89HDF\r\n\x1a\n garbage that is not hdf5", "not a readable HDF5"),
]


@pytest.mark.parametrize(("name", "content", "match"), BAD_INPUTS,
                         ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, name, content, match):
    path = tmp_path / name if content is None else _bad(tmp_path, name, content)
    out_new = tmp_path / "new.csv"
    out_old = tmp_path / "old.json"
    out_old.write_text("precious")
    runner = CliRunner()
    for args in (["-o", str(out_new)], ["-o", str(out_old)], ["--json", "--plot",
                                                              str(tmp_path / "f.png")]):
        res = runner.invoke(main, ["ceq", str(path), *args])
        assert res.exit_code == 2, res.output
        assert isinstance(res.exception, SystemExit)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1, res.stderr
        assert lines[0].startswith("mrid: error: ") and match in lines[0]
        assert str(path) in lines[0] and "Traceback" not in res.output
        assert "np.float64" not in lines[0]  # values as numbers, not numpy reprs
        assert res.stdout == ""
    assert not out_new.exists() and not (tmp_path / "f.png").exists()
    assert out_old.read_text() == "precious"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files


def test_bad_output_suffix_and_folder(tmp_path):
    path = _bad(tmp_path, "ok.csv", HEAD + GOOD * 0)
    runner = CliRunner()
    res = runner.invoke(main, ["ceq", str(path), "-o", str(tmp_path / "t.xlsx")])
    assert res.exit_code == 2 and "t.xlsx" in res.stderr and len(res.stderr.splitlines()) == 1
    res = runner.invoke(main, ["ceq", str(path), "-o", str(tmp_path / "no" / "t.csv")])
    assert res.exit_code == 2 and "does not exist" in res.stderr


def test_directory_options_reach_the_importer(tmp_path):
    d = tmp_path / "rig"
    d.mkdir()
    t = np.arange(0, 5, 0.001)
    for cur in ("0p5", "1p0"):
        x = 10 * np.sin(2 * np.pi * t)  # mm
        f = (1 + float(cur.replace("p", "."))) * 100 * np.gradient(x, t)  # N
        np.savetxt(d / f"I{cur}.txt", np.column_stack([t, x, f]))
    res = CliRunner().invoke(main, ["ceq", str(d), "--pattern", r"I(?P<current>[0-9p]+)\.txt",
                                    "--decimal-mark", "p", "--columns", "time,position,force",
                                    "--units", "position=mm", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    # force = k * v with v in mm/s, k in N*s/mm -> C_eq = 1000 k N*s/m
    assert [r["ceq"] for r in rows] == pytest.approx([1.5e5, 2.0e5], rel=1e-4)
    res = CliRunner().invoke(main, ["ceq", str(d), "--columns", "time,position,force"])
    assert res.exit_code == 2 and "current is unknown" in res.stderr


def test_unwritable_output_folder_names_the_target(tmp_path, monkeypatch):
    import mrid._atomic

    def refuse(**kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / ".t.csv.x.tmp"))

    monkeypatch.setattr(mrid._atomic.tempfile, "mkstemp", refuse)
    loops = _bad(tmp_path, "ok.csv", HEAD + GOOD)
    res = CliRunner().invoke(main, ["ceq", str(loops), "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"mrid: error: {tmp_path / 't.csv'}: cannot write into {tmp_path} (Permission denied)"


def test_os_error_while_writing_is_one_line_exit_1(tmp_path, monkeypatch):
    import mrid.energy

    def disk_full(self, path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(mrid.energy.DampingTable, "write", disk_full)
    loops = _bad(tmp_path, "ok.csv", HEAD + GOOD)
    res = CliRunner().invoke(main, ["ceq", str(loops), "-o", str(tmp_path / "t.csv")])
    assert res.exit_code == 1
    assert res.stderr.strip() == f"mrid: error: {tmp_path / 't.csv'}: No space left on device"


@pytest.mark.parametrize("suffix", [".json", ".csv", ".h5"])
def test_a_parameter_table_is_not_loops(tmp_path, suffix):
    from mrid.tables import seed_table

    path = seed_table().write(tmp_path / f"params{suffix}")
    res = CliRunner().invoke(main, ["ceq", str(path)])
    assert res.exit_code == 2
    message = "looks like JSON" if suffix == ".json" else "is a parameter table, not loops"
    assert res.stderr.strip().startswith(f"mrid: error: {path}: {message}")


def test_output_onto_the_input_is_refused(tmp_path):
    loops = _bad(tmp_path, "loops.csv", HEAD + GOOD)
    before = loops.read_text()
    res = CliRunner().invoke(main, ["ceq", str(loops), "-o", str(loops)])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"mrid: error: {loops}: the table output would overwrite the input {loops}"
    assert loops.read_text() == before
