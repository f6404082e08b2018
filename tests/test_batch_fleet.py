"""mrid batch in this process: fleet outlier flags, the summary file, resume, options, report --fleet."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from batch_devices import write_fleet
from mrid import batch, fit_many, parallel
from mrid.cli import main
from mrid.exceptions import InputError
from mrid.fleet import MAD_TO_SIGMA, flag_outliers, fleet_position, read_summary, robust_band, write_summary

COL = "yield_torque@0.5A[N*m]"


def _summary(values, status=None):
    status = status or ["ok"] * len(values)
    return pd.DataFrame({"device": [f"d{k}" for k in range(len(values))], "status": status, COL: values})


def test_band_is_median_plus_minus_k_scaled_mad():
    values = [10.0, 10.2, 9.8, 10.1, 9.9, 10.0, 14.0]
    med, low, high = robust_band(values, k=3.5)
    mad = np.median(np.abs(np.array(values) - 10.0))  # 0.1
    assert med == 10.0 and mad == pytest.approx(0.1)
    assert (low, high) == pytest.approx((10.0 - 3.5 * MAD_TO_SIGMA * 0.1, 10.0 + 3.5 * MAD_TO_SIGMA * 0.1))
    flagged = flag_outliers(_summary(values))
    assert flagged["outlier"].tolist() == [False] * 6 + [True]
    assert flagged["outlier_in"].iloc[-1] == COL
    # a wider band (k = 40) keeps the odd unit in: the flag follows k, not a fixed threshold
    assert not flag_outliers(_summary(values), k=40)["outlier"].any()


def test_error_rows_and_small_fleets_are_never_flagged():
    s = _summary([10.0, 10.1, 99.0, np.nan], status=["ok", "ok", "ok", "error"])
    assert flag_outliers(s)["outlier"].tolist() == [False, False, True, False]  # median 10.1, MAD 0.1
    s = _summary([10.0, 10.1, 9.9, 10.0, 50.0, np.nan], status=["ok"] * 5 + ["error"])
    assert flag_outliers(s)["outlier"].tolist() == [False] * 4 + [True, False]
    assert not flag_outliers(_summary([1.0, 100.0]))["outlier"].any()  # 2 devices: no band
    with pytest.raises(InputError, match="outlier-k must be positive"):
        flag_outliers(_summary([1.0, 2.0, 3.0]), k=0)


def test_summary_round_trip_with_units_in_the_header(tmp_path):
    s = flag_outliers(_summary([10.0, 10.1, 9.9, 10.0, 50.0]).assign(error=["", "", "", "", "a, b"]))
    path = write_summary(s, tmp_path / "summary.csv", k=3.5)
    assert path.read_text().startswith("device,")  # a plain table: pandas.read_csv and spreadsheets open it
    assert pd.read_csv(path)["outlier_k[-]"].tolist() == [3.5] * 5  # the rule, in a column
    back = read_summary(path)
    assert list(back.columns) == list(s.columns) and back[COL].tolist() == s[COL].tolist()
    assert back["error"].tolist() == ["", "", "", "", "a, b"] and back["outlier"].tolist() == s["outlier"].tolist()
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="x.csv: not a batch summary"):
        read_summary(tmp_path / "x.csv")


def test_fleet_position_of_one_device():
    s = _summary([10.0, 10.2, 9.8, 10.1, 9.9])
    pos = fleet_position(s, {COL: 10.6, "other@1A[-]": 3.0})
    assert pos["quantity"].tolist() == [COL]
    row = pos.iloc[0]
    assert row["median"] == 10.0 and row["robust_z"] == pytest.approx(0.6 / (MAD_TO_SIGMA * 0.1))  # 4.05 > 3.5
    assert row["outlier"] and row["n_fleet"] == 5
    assert not fleet_position(s, {COL: 10.5}).iloc[0]["outlier"]  # z = 3.37
    within = fleet_position(s, {COL: 10.0}, device="d0")  # left out of its own band
    assert within.iloc[0]["n_fleet"] == 4 and not within.iloc[0]["outlier"]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return write_fleet(tmp_path_factory.mktemp("fleet"), 4, odd=3)


def test_resume_after_an_interrupted_batch(fleet, tmp_path):
    out = tmp_path / "out"
    calls = []

    def interrupt_after_two(message):
        calls.append(message)
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit_many(fleet, out_dir=out, n_starts=1, progress=interrupt_after_two)
    assert sorted(p.stem for p in out.glob("*.json")) == ["unit00", "unit01"]
    assert not (out / "summary.csv").exists()  # never half-written
    first = json.loads((out / "unit00.json").read_text())
    summary = fit_many(fleet, out_dir=out, n_starts=1)
    assert summary["reused"].tolist() == [True, True, False, False]
    assert (summary["status"] == "ok").all() and summary["device"].tolist() == [p.stem for p in fleet]
    assert json.loads((out / "unit00.json").read_text()) == first  # not rewritten
    assert read_summary(out / "summary.csv")["fit_time[s]"].tolist() == pytest.approx(summary["fit_time[s]"])
    # other bytes, other options, or --force: fitted again
    fleet[0].write_bytes(fleet[0].read_bytes().replace(b"run0", b"runA"))
    again = fit_many(fleet, out_dir=out, n_starts=1)
    assert again["reused"].tolist() == [False, True, True, True]
    assert not fit_many(fleet, out_dir=out, n_starts=2)["reused"].any()
    assert not fit_many(fleet, out_dir=out, n_starts=2, force=True)["reused"].any()


def test_cli_batch_in_process_text_plot_and_exit_0(fleet, tmp_path):
    out = tmp_path / "o"
    res = CliRunner().invoke(main, ["batch", *map(str, fleet), "-o", str(out), "--workers", "1",
                                    "--starts", "1", "--plot", str(out / "fleet.png")])
    assert res.exit_code == 0, res.output
    assert "4 of 4 ok, 1 outlier(s)" in res.stdout and "unit03" in res.stdout
    assert (out / "fleet.png").stat().st_size > 10_000
    table = json.loads((out / "unit01.json").read_text())
    assert table["metadata"]["batch"]["source_checksum"] == batch.source_checksum(fleet[1])


def test_cli_batch_without_dask_runs_serially_and_says_how(fleet, tmp_path, monkeypatch):
    for module in (batch, parallel):  # batch re-exports parallel's name
        monkeypatch.setattr(module, "dask_available", lambda: False)
    res = CliRunner().invoke(main, ["batch", str(fleet[0]), str(fleet[1]), "-o", str(tmp_path / "o"),
                                    "--starts", "1"])
    assert res.exit_code == 0, res.output
    assert "pip install 'mrid[dask]'" in res.stderr
    res = CliRunner().invoke(main, ["batch", str(fleet[0]), "-o", str(tmp_path / "o"), "--scheduler", "tcp://x:1"])
    assert res.exit_code == 2 and "needs dask.distributed" in res.stderr


@pytest.mark.parametrize(("extra", "message"), [
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give --workers or --scheduler, not both"),
    (["--model", "nope"], "nope"),
    (["MISSING.csv"], "MISSING.csv: no such file or directory"),
    (["--outlier-k", "0"], "--outlier-k"),
    (["--plot", "fig.txt"], "fig.txt: the figure must end in"),
])
def test_cli_batch_bad_options_exit_2(fleet, tmp_path, extra, message):
    res = CliRunner().invoke(main, ["batch", str(fleet[0]), "-o", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("mrid: error:") and message in res.stderr and "Traceback" not in res.output


def test_two_devices_of_one_name_are_refused(fleet, tmp_path):
    twin = tmp_path / "other" / fleet[0].name
    twin.parent.mkdir()
    twin.write_bytes(fleet[0].read_bytes())
    with pytest.raises(InputError, match="are both device 'unit00'"):
        fit_many([fleet[0], twin])
    with pytest.raises(InputError, match="unknown fit option.*n_start"):
        fit_many(fleet, n_start=1)


def test_report_section_places_the_device_in_its_fleet(fleet, tmp_path):
    from mrid import fit_global, read_loops
    from mrid.fleet import fleet_section

    summary = fit_many(fleet, out_dir=tmp_path / "o", n_starts=1)
    assert summary["outlier"].tolist() == [False, False, False, True]  # unit03 has 1.6x the alpha
    fit = fit_global(read_loops(fleet[3]), n_starts=1)
    section = fleet_section(read_summary(tmp_path / "o" / "summary.csv"), fit)
    assert section.key == "fleet" and "Against 3 other ok devices" in section.body  # itself left out
    assert section.body.count(">outlier<") == 6  # yield torque and pre-yield stiffness at 3 currents
    assert section.body.count(">within<") == 3  # the shape ratio, shared by all units


def test_report_refuses_a_file_that_is_not_a_summary_before_fitting(fleet, tmp_path):
    bogus = tmp_path / "s.csv"
    bogus.write_text("time[s],torque[N*m]\n0,1\n")
    res = CliRunner().invoke(main, ["report", str(fleet[0]), "--fleet", str(bogus), "-o", str(tmp_path / "r.html")])
    assert res.exit_code == 2 and "s.csv: not a batch summary" in res.stderr
    assert not (tmp_path / "r.html").exists()


def test_cli_batch_of_rig_folders_with_the_loop_options(tmp_path):
    """Devices as folders of headerless rig files (angle in deg, names like 0x5A.txt), read with the loop options."""
    from batch_devices import unit_records

    devices = []
    for k in range(2):
        folder = tmp_path / f"damper{k}"
        folder.mkdir()
        for r in unit_records(seed=k):
            rows = np.column_stack([r.time, np.degrees(r.displacement), r.load])
            np.savetxt(folder / f"{r.current:g}A.txt".replace(".", "x", 1).replace("xtxt", ".txt"), rows,
                       fmt="%.6f")
        (folder / "README").write_text("rig export, columns t x[deg] T\n")
        devices.append(folder)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["batch", *map(str, devices), "-o", str(out), "--workers", "1", "--starts", "1",
                                    "--pattern", r"(?P<current>[0-9x]+)A\.txt", "--decimal-mark", "x",
                                    "--columns", "time,displacement,torque", "--units", "displacement=deg",
                                    "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["device"] for r in rows] == ["damper0", "damper1"]
    assert all(r["n_records"] == 3 and r["nrmse[-]"] < 0.02 for r in rows)
    table = json.loads((out / "damper0.json").read_text())
    assert [row["current"] for row in table["rows"]] == [0.0, 0.5, 1.0]


def test_invariant_cells_take_the_units_the_model_declares():
    import mrid
    from mrid.fleet import invariant_cells

    cells = invariant_cells(mrid.fit_global(mrid.load_seed_gearbox()))
    assert "pre_yield_stiffness@0A[N*m/rad]" in cells and "yield_torque@1A[N*m]" in cells
    assert "shape_ratio@0.5A[-]" in cells
