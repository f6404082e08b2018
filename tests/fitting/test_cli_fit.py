"""mrid fit / predict / table through click's CliRunner."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from synthetic_bouc_wen import make_loops, seed_truth_dict

from mrid.cli import main
from mrid.loops import write_loops


@pytest.fixture(scope="module")
def loops_csv(tmp_path_factory):
    t = seed_truth_dict()
    recs, _ = make_loops(t["currents"][::2], t["alpha"][::2], t["c"][::2], A=t["A"], beta=t["beta"],
                         gamma=t["gamma"], seed=31)
    path = tmp_path_factory.mktemp("cli") / "loops.csv"
    write_loops(recs, path)
    return path


@pytest.fixture(scope="module")
def params_json(loops_csv):
    out = loops_csv.parent / "params.json"
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_fit_writes_a_table_with_rows(params_json):
    d = json.loads(params_json.read_text())
    assert d["model"] == "bouc-wen" and len(d["rows"]) == 4
    assert set(d["rows"][0]) >= {"current", "alpha", "c", "A", "beta", "gamma"}
    assert d["metadata"]["source_checksum"].startswith("sha256:")
    assert d["units"]["alpha"] == "N*m/rad"


def test_fit_json_summary(loops_csv):
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--json"])
    assert res.exit_code == 0
    s = json.loads(res.output)
    assert s["success"] and s["nrmse"] < 0.006 and len(s["records"]) == 4


def test_predict_json_and_csv(params_json, loops_csv, tmp_path):
    out = tmp_path / "pred.csv"
    res = CliRunner().invoke(main, ["predict", str(params_json), str(loops_csv), "--json", "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert {"current", "test", "rmse", "nrmse"} <= set(rows[0])
    assert all(r["nrmse"] < 0.006 for r in rows)
    header = out.read_text().splitlines()[0]
    assert "predicted[N*m]" in header and "time[s]" in header


def test_table_at_currents(params_json):
    res = CliRunner().invoke(main, ["table", str(params_json), "--current", "0.3", "--current", "0.6", "--json"])
    assert res.exit_code == 0
    rows = json.loads(res.output)
    assert [r["current"] for r in rows] == [0.3, 0.6]
    d = json.loads(params_json.read_text())
    a = [r["alpha"] for r in d["rows"]]
    assert min(a) < rows[0]["alpha"] < max(a)


def test_table_refuses_extrapolation_with_exit_2(params_json):
    res = CliRunner().invoke(main, ["table", str(params_json), "--current", "1.5"])
    assert res.exit_code == 2
    assert "1.5 A is outside the table's range" in res.output
    assert "Traceback" not in res.output
    ok = CliRunner().invoke(main, ["table", str(params_json), "--current", "1.5", "--clamp", "--json"])
    assert ok.exit_code == 0


def test_unknown_model_exit_2_and_output_untouched(loops_csv, tmp_path):
    out = tmp_path / "p.json"
    out.write_text("keep me")
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--model", "nope", "-o", str(out)])
    assert res.exit_code == 2
    assert res.output.strip().splitlines()[-1].startswith("mrid: error: unknown model 'nope'")
    assert out.read_text() == "keep me"
    assert list(tmp_path.iterdir()) == [out]


def test_non_converging_fit_exit_1_no_table(loops_csv, tmp_path, monkeypatch):
    import mrid.fitting.fit as fit_module

    monkeypatch.setitem(fit_module.DEFAULT_SOLVER, "max_nfev", 2)
    out = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--starts", "1", "-o", str(out)])
    assert res.exit_code == 1
    assert "did not converge" in res.output and "--max-nfev N" in res.output
    assert not out.exists()


def test_predict_with_a_table_from_another_version(params_json, loops_csv, tmp_path):
    d = json.loads(params_json.read_text())
    d["format_version"] = 7
    bad = tmp_path / "future.json"
    bad.write_text(json.dumps(d))
    res = CliRunner().invoke(main, ["predict", str(bad), str(loops_csv)])
    assert res.exit_code == 2 and "newer than this mrid" in res.output


def test_bad_fix_and_shared_options(loops_csv):
    r1 = CliRunner().invoke(main, ["fit", str(loops_csv), "--fix", "A"])
    assert r1.exit_code == 2 and "NAME=VALUE" in r1.output
    r2 = CliRunner().invoke(main, ["fit", str(loops_csv), "--shared", "A,delta"])
    assert r2.exit_code == 2 and "'delta' is not a parameter" in r2.output


def test_nan_parameter_in_a_table(params_json, loops_csv, tmp_path):
    d = json.loads(params_json.read_text())
    d["rows"][1]["beta"] = None
    bad = tmp_path / "nan.json"
    bad.write_text(json.dumps(d))
    res = CliRunner().invoke(main, ["table", str(bad), "--current", "0.5"])
    assert res.exit_code == 2 and "beta is NaN or missing in row 1" in res.output
    assert np.isfinite(json.loads(params_json.read_text())["rows"][1]["beta"])


def test_record_without_a_full_cycle_after_burn_in_exit_2(tmp_path):
    # 1.5 cycles: the 0.75-cycle burn-in leaves 0.75 cycle, which no longer passes for a loop
    t = np.arange(0.0, 1.5, 1e-3)
    path = tmp_path / "short.csv"
    path.write_text("time,current,displacement,torque\n"
                    + "".join(f"{ti},0,{0.1 * np.sin(2 * np.pi * ti)},{np.cos(2 * np.pi * ti)}\n" for ti in t))
    out = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["fit", str(path), "-o", str(out)])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert line.startswith("mrid: error: ") and "no full cycle left after the burn-in" in line
    assert str(path) in line and "\n" not in line
    assert not out.exists()


def test_inadmissible_fitted_parameters_exit_1_no_table(loops_csv, tmp_path, monkeypatch):
    # safety net: were a fit to land on c < 0, that is a failed computation, not a table
    import mrid.fitting.result as result_module

    build = result_module.FitResult.build.__func__

    def negative_c(cls, **kwargs):
        res = build(cls, **kwargs)
        res.values["c"] = -res.values["c"]
        return res

    monkeypatch.setattr(result_module.FitResult, "build", classmethod(negative_c))
    out = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "-o", str(out)])
    assert res.exit_code == 1, res.output
    line = res.stderr.strip()
    assert line.startswith("mrid: error: model 'bouc-wen': the fit gives no admissible model (BoucWen: parameter 'c'")
    assert "\n" not in line and not out.exists()


@pytest.mark.parametrize(("fix", "message"), [
    ("A=nan", "fixed: BoucWen: parameter 'A' must be finite, got nan"),
    ("beta=-1e30", "fixed: BoucWen: parameter 'beta' = -1e+30 is outside its bounds [-1e+15, 1e+15] [rad^-n]"),
])
def test_fixed_value_outside_the_bounds_exit_2(loops_csv, fix, message):
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--fix", fix])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip() == f"mrid: error: {message}"


def test_non_finite_model_output_at_the_end_is_a_fit_error(loops_csv, monkeypatch):
    import mrid.fitting.problem as problem_module

    def not_finite(self, theta):
        raise FloatingPointError("model output is not finite")

    monkeypatch.setattr(problem_module.VarProProblem, "predictions", not_finite)
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--starts", "1"])
    assert res.exit_code == 1, res.output
    assert res.stderr.strip().startswith("mrid: error: model 'bouc-wen': the model output is not finite")


def test_figure_folder_under_a_file_fails_before_the_fit(loops_csv, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "-o", str(out), "--figures", str(blocker / "figs")])
    assert res.exit_code == 2, res.output
    expected = f"mrid: error: {blocker / 'figs'}: the figure folder cannot be created ({blocker} is a file)"
    assert res.stderr.strip() == expected
    assert not out.exists()


def test_predict_outside_the_table_names_file_and_record(params_json, loops_csv, tmp_path):
    import pandas as pd

    df = pd.read_csv(loops_csv)
    col = next(c for c in df.columns if c.startswith("current"))
    df[col] = df[col] * 2.0  # the top current now lies beyond the table
    hot = tmp_path / "hot.csv"
    df.to_csv(hot, index=False)
    out = tmp_path / "pred.csv"
    res = CliRunner().invoke(main, ["predict", str(params_json), str(hot), "-o", str(out)])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert line.startswith(f"mrid: error: {hot}: record '") and "is outside the table's range" in line
    assert not out.exists()


def test_max_nfev_option_reaches_the_solver(loops_csv):
    res = CliRunner().invoke(main, ["fit", str(loops_csv), "--starts", "1", "--max-nfev", "2"])
    assert res.exit_code == 1 and "number of function evaluations > 2" in res.output
