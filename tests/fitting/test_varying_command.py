"""Fits from tests whose command varies within a record (issue 20): Spencer et al.'s own
identification (random displacement, a random switching voltage through a first-order filter).

The data are made by mrid's device (the model's compiled step with the filter state), which
is first checked against an independent reference (scipy's Radau on the continuous
equations, the filter included), so the fit is not judged on its own kernel alone.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from spencer1997_synthetic import FS, V_MAX, random_displacement, spencer_reference, switching_command

from mrid.envelope import EnvelopeWarning
from mrid.fitting import fit_global, predict
from mrid.loops import LoopRecord
from mrid.models import SPENCER_1997_SI, spencer_1997_params
from mrid.tables import ParameterTable

ETA = SPENCER_1997_SI["eta"]


def _published(eta: float | None = ETA) -> ParameterTable:
    """Spencer et al. (1997)'s Table 1 as an mrid table: rows at 0 and 2.25 V, linear laws exact."""
    u = np.array([0.0, V_MAX])
    rows = [spencer_1997_params(v) for v in u]
    values = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return ParameterTable("spencer", u, values, kind="linear", method="linear",
                          command_filter=None if eta is None else {"eta": eta})


def _record(n: int, seed: int, noise: float = 0.01, table: ParameterTable | None = None) -> tuple[LoopRecord, float]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    x = random_displacement(n, rng)
    cmd = switching_command(n, rng)
    f = (table or _published()).simulate(t, x, cmd, envelope=False)
    sigma = noise * float(np.std(f))
    rec = LoopRecord(time=t, displacement=x, load=f + sigma * rng.standard_normal(n), current=float(np.median(cmd)),
                     kind="linear", test=f"random{seed}", current_trace=cmd, varying_command=True)
    return rec, sigma


def test_the_device_with_its_filter_matches_an_independent_reference():
    rng = np.random.default_rng(1)
    n = 300
    t = np.arange(n) / FS
    x, cmd = random_displacement(n, rng), switching_command(n, rng)
    ref = spencer_reference(t, x, cmd)
    sim = _published().simulate(t, x, cmd, envelope=False)
    assert np.max(np.abs(sim - ref)) <= 2e-4 * np.ptp(ref)
    # without the filter the same command misses by far: the filter is part of the device
    assert np.max(np.abs(_published(None).simulate(t, x, cmd, envelope=False) - ref)) > 0.01 * np.ptp(ref)


@pytest.fixture(scope="module")
def spencer_fit():
    rec, sigma = _record(9000, 5)
    return fit_global([rec], "spencer"), rec, sigma


@pytest.mark.slow
def test_spencer_1997_is_recovered_from_a_random_switching_test(spencer_fit):
    result, rec, sigma = spencer_fit
    p = SPENCER_1997_SI
    coef = {k: v for law in result.laws.values() for k, v in law["coefficients"].items()}
    err = {k: v for law in result.laws.values() for k, v in law["stderr"].items()}
    A = p["A"]  # the fit's gauge is A = 1: alpha scales by A, beta and gamma by A too (z -> z*A)
    truth = {"alpha_I0": p["alpha_a"] * A, "alpha_I1": p["alpha_b"] * A, "c0_I0": p["c0a"], "c0_I1": p["c0b"],
             "c1_I0": p["c1a"], "c1_I1": p["c1b"]}
    for name, value in truth.items():
        assert abs(coef[name] - value) <= 4.0 * err[name] + 1e-3 * abs(value), name  # within the fit's own errors
    for name in ("alpha_I0", "alpha_I1", "c0_I0", "c0_I1", "c1_I0"):
        assert coef[name] == pytest.approx(truth[name], rel=0.03), name
    assert result.options["eta"] == pytest.approx(ETA, rel=0.03)
    shared = {n: float(result.values[n][0]) for n in ("beta", "gamma", "k0")}
    assert shared["beta"] == pytest.approx(p["beta"] * A, rel=0.03)
    assert shared["gamma"] == pytest.approx(p["gamma"] * A, rel=0.03)
    assert shared["k0"] == pytest.approx(p["k0"], rel=0.1)
    offset = float(result.values["k1"][0] * result.values["x0"][0])  # k1*x0 is the offset the data fix
    assert offset == pytest.approx(p["k1"] * p["x0"], rel=0.03)
    # the fit reaches the noise floor
    assert result.records[0].rmse <= 1.02 * sigma


@pytest.mark.slow
def test_the_fitted_device_predicts_an_unseen_random_test_at_the_noise_floor(spencer_fit):
    result, _, _ = spencer_fit
    table = result.table()
    assert table.command_filter == pytest.approx(ETA, rel=0.03)
    unseen, sigma = _record(6000, 11)
    with warnings.catch_warnings():  # its peak stroke is 25 % beyond the training test's: said, not tested here
        warnings.simplefilter("ignore", EnvelopeWarning)
        fitted = predict(table, [unseen]).records[0].rmse
    truth = predict(_published(), [unseen]).records[0].rmse
    assert fitted <= 1.05 * truth
    assert truth <= 1.05 * sigma  # the published model itself sits at the noise


def test_bouc_wen_laws_in_the_command_stay_linear_and_exact():
    # Bouc-Wen with alpha, c linear in the command: variable projection solves them exactly
    rng = np.random.default_rng(3)
    n = 6000
    t = np.arange(n) / 1000.0
    x = random_displacement(n, rng, fs=1000.0, band=8.0, rms=0.05)
    cmd = switching_command(n, rng, fs=1000.0, hold=(0.05, 0.3)) / V_MAX  # 0-1 A
    values = {"alpha": [2.0, 6.0], "c": [0.5, 1.5], "A": [1.0, 1.0], "beta": [30.0, 30.0], "gamma": [10.0, 10.0],
              "n": [2.0, 2.0], "f0": [0.1, 0.1]}
    truth = ParameterTable("bouc-wen", [0.0, 1.0], values, method="linear", command_filter={"eta": 50.0})
    f = truth.simulate(t, x, cmd, envelope=False)
    sigma = 0.005 * float(np.std(f))
    rec = LoopRecord(time=t, displacement=x, load=f + sigma * rng.standard_normal(n), current=0.5,
                     current_trace=cmd, varying_command=True, test="random")
    result = fit_global([rec])
    coef = {k: v for law in result.laws.values() for k, v in law["coefficients"].items()}
    assert coef["alpha_I0"] == pytest.approx(2.0, rel=0.02)
    assert coef["alpha_I0"] + coef["alpha_I1"] == pytest.approx(6.0, rel=0.02)
    assert coef["c_I1"] == pytest.approx(1.0, rel=0.05)
    assert result.options["eta"] == pytest.approx(50.0, rel=0.05)
    assert result.records[0].rmse <= 1.03 * sigma
    table = result.table()
    # the table evaluates the laws exactly, its rows span the commands seen, it clamps beyond them
    assert table.out_of_range == "clamp"
    assert table.at(0.5)["alpha"] == pytest.approx(coef["alpha_I0"] + 0.5 * coef["alpha_I1"], rel=1e-12)


def test_a_fit_without_the_filter_is_available_and_worse():
    rec, sigma = _record(3000, 7)
    with_none = fit_global([rec], "spencer", command_filter="none")
    assert "eta" not in with_none.labels
    assert with_none.records[0].rmse > 2.0 * sigma  # the lag of the command is real


def test_the_published_table_written_by_hand_scores_in_one_command(tmp_path):
    from pathlib import Path

    from click.testing import CliRunner

    from mrid.cli import main
    from mrid.loops.csv_io import write_csv

    example = Path(__file__).resolve().parents[2] / "docs" / "examples" / "spencer1997.json"
    rec, sigma = _record(3000, 13)
    write_csv([rec], tmp_path / "test.csv")
    res = CliRunner().invoke(main, ["predict", str(example), str(tmp_path / "test.csv"), "--json"])
    assert res.exit_code == 0, res.output
    import json

    (row,) = json.loads(res.stdout)
    assert row["rmse"] <= 1.05 * sigma  # the published device is the one that made the data
