"""The fit's uncertainty in the closed loop: simulate_ensemble and `mrid validate --samples`."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mrid.cli import main
from mrid.exceptions import InputError, TableError
from mrid.fitting import fit_global
from mrid.tables import seed_table
from mrid.validation import simulate, simulate_ensemble
from mrid.validation.ensemble import METRICS, PERCENTILES, percentile_key

# The ensembles run fitted tables under the seed preset, whose PID error in degrees drives
# the arm faster than the synthetic loops went: the envelope warning is due and is tested
# in tests/test_envelope.py, not here.
pytestmark = pytest.mark.filterwarnings("ignore::mrid.envelope.EnvelopeWarning")


def _synthetic():
    """The fitting tests' synthetic-loop helpers (tests/fitting is not a package)."""
    path = Path(__file__).resolve().parents[1] / "fitting" / "synthetic_bouc_wen.py"
    spec = importlib.util.spec_from_file_location("synthetic_bouc_wen_for_ensembles", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_HELPERS = _synthetic()
make_loops, seed_truth_dict = _HELPERS.make_loops, _HELPERS.seed_truth_dict

#: the seed preset's controller units (as `validate --preset seed` uses them with a table):
#: under them the seed-like gearbox reaches its target and PID+IVD settles
SEED_UNITS = {"pid_units": "deg", "fc_units": "deg"}


def _fitted(cycles: float, noise: float, seed: int = 0):
    """A table fitted to synthetic loops of the seed's gearbox at 0 and 1 A."""
    truth = seed_truth_dict()
    records, _ = make_loops([0.0, 1.0], truth["alpha"][[0, -1]], truth["c"][[0, -1]], A=truth["A"],
                            beta=truth["beta"], gamma=truth["gamma"], cycles=cycles, noise=noise, fs=500.0,
                            seed=seed)
    return fit_global(records, n_starts=1).table()


@pytest.fixture(scope="module")
def sparse():
    """2 cycles with 5 % noise."""
    return _fitted(2.0, 0.05)


@pytest.fixture(scope="module")
def rich():
    """8 cycles with 1 % noise: more and cleaner data."""
    return _fitted(8.0, 0.01)


@pytest.fixture(scope="module")
def ensemble(sparse):
    return simulate_ensemble(sparse, "step", "PID+IVD", samples=200, seed=1, **SEED_UNITS)


@pytest.fixture(scope="module")
def params_file(sparse, tmp_path_factory):
    return str(sparse.write(tmp_path_factory.mktemp("ens") / "p.json"))


def _width(ens, metric):
    pct = ens.percentiles()
    return pct[percentile_key(metric, 95)] - pct[percentile_key(metric, 5)]


def test_the_band_contains_the_nominal_value_and_shrinks_as_the_data_grow(ensemble, rich):
    better = simulate_ensemble(rich, "step", "PID+IVD", samples=200, seed=1, **SEED_UNITS)
    for ens in (ensemble, better):
        pct = ens.percentiles()
        for metric in ("overshoot_deg", "settling_s", "energy_j", "rms_error_deg"):
            lo, mid, hi = (pct[percentile_key(metric, q)] for q in PERCENTILES)
            assert lo <= ens.nominal[metric] <= hi, metric
            assert lo <= mid <= hi
    for metric in ("overshoot_deg", "energy_j", "rms_error_deg"):
        assert 0.0 < _width(better, metric) < 0.3 * _width(ensemble, metric), metric
    # four times the cycles at a fifth of the noise: the fit's spread, and the loop's, fall
    assert _width(better, "overshoot_deg") > 0.0


def test_the_nominal_and_every_sample_are_the_validator_s_own_runs(sparse, ensemble):
    m = simulate(sparse, "step", "PID+IVD", **SEED_UNITS).metrics
    assert ensemble.nominal["overshoot_deg"] == m.overshoot_deg
    assert ensemble.nominal["energy_j"] == m.motor_energy
    assert ensemble.nominal["settling_s"] == m.settling_s
    df = ensemble.to_pandas()
    assert len(df) == 200 and list(df["sample"]) == list(range(200)) and (df["status"] == "ok").all()
    for k in (0, 57, 199):  # the k-th row is the k-th drawn table's own closed loop
        mk = simulate(ensemble.draws[k], "step", "PID+IVD", **SEED_UNITS).metrics
        assert df["overshoot_deg"][k] == mk.overshoot_deg and df["energy_j"][k] == mk.motor_energy
    # the draws differ: the spread is real, not one table repeated
    assert df["energy_j"].std() > 0.0
    # the drawn parameters sit beside the metrics (for sensitivities)
    assert df["alpha[1]"][57] == ensemble.draws[57].values["alpha"][1]
    assert df["beta"][3] == ensemble.draws[3].values["beta"][0]
    assert df["alpha[1]"].std() > 0.0


def test_percentiles_are_over_the_samples_that_have_the_metric(sparse):
    pid = simulate_ensemble(sparse, "step", "PID", samples=30, seed=2, **SEED_UNITS)
    assert pid.counts() == {"samples": 30, "reached_samples": 30, "settled_samples": 0, "diverged_samples": 0}
    assert np.isnan(pid.percentiles()["settling_s_p50"])  # PID alone never settles in 5 s
    assert pid.to_dict()["settling_s_p05"] is None
    ivd = simulate_ensemble(sparse, "step", "PID+IVD", samples=60, seed=2, **SEED_UNITS)
    settling = ivd.to_pandas()["settling_s"].to_numpy()
    finite = settling[np.isfinite(settling)]
    assert ivd.counts()["settled_samples"] == finite.size > 0
    assert ivd.percentiles()["settling_s_p95"] == pytest.approx(np.percentile(finite, 95), rel=0, abs=0)


def test_the_same_seed_gives_identical_percentiles(sparse, ensemble):
    again = simulate_ensemble(sparse, "step", "PID+IVD", samples=200, seed=1, **SEED_UNITS)
    assert again.to_dict() == ensemble.to_dict()  # NaN-safe: percentiles, counts, nominal
    other = simulate_ensemble(sparse, "step", "PID+IVD", samples=200, seed=2, **SEED_UNITS)
    assert other.percentiles() != ensemble.percentiles()


def test_summary_report_and_json(ensemble):
    d = ensemble.to_dict()
    json.dumps(d, allow_nan=False)
    for metric in METRICS:
        assert metric in d and all(percentile_key(metric, q) in d for q in PERCENTILES)
    assert (d["samples"], d["seed"], d["scenario"], d["mode"]) == (200, 1, "step", "PID+IVD")
    text = ensemble.report()
    assert "200 parameter sets" in text and "p05" in text and "settled" in text
    assert f"{ensemble.nominal['overshoot_deg']:.3f}" in text


def test_bad_samples_and_a_table_without_covariance_are_refused(sparse):
    with pytest.raises(TableError, match="no covariance"):
        simulate_ensemble(seed_table(), "step", "PID+IVD", samples=10)
    with pytest.raises(InputError, match="samples must be a whole number >= 1"):
        simulate_ensemble(sparse, "step", "PID+IVD", samples=0)
    with pytest.raises(InputError, match="needs a fitted parameter table"):
        simulate_ensemble(None, "step", "PID+IVD", samples=3)


def test_the_figure_draws_the_position_band(ensemble, tmp_path):
    band = ensemble.position_band(traces=20, record_every=50)
    assert np.all(band["p05"] <= band["p50"]) and np.all(band["p50"] <= band["p95"])
    assert np.max(band["p95"] - band["p05"]) > 0.0
    late = band["time"] > 0.2  # once moving, the nominal run lies in (or at) the band of the draws
    inside = (band["nominal"][late] >= band["p05"][late] - 1e-4) & (band["nominal"][late] <= band["p95"][late] + 1e-4)
    assert inside.mean() > 0.9
    path = tmp_path / "ens.png"
    assert ensemble.plot(path, traces=10) is None
    assert path.stat().st_size > 5000


# --- mrid validate --samples -------------------------------------------------------------

def test_cli_json_has_the_percentile_keys_and_repeats_with_the_seed(params_file):
    # the seed preset's controller units (deg) whatever the default: the arm reaches its target
    args = ["validate", params_file, "--preset", "seed", "--scenario", "step", "--samples", "25", "--seed", "4",
            "--json"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output

    def no_nan(x):
        raise ValueError(f"{x} in the JSON")

    records = json.loads(res.stdout, parse_constant=no_nan)
    assert [r["mode"] for r in records] == ["PID", "PID+VD", "PID+IVD"]
    for rec in records:
        for metric in METRICS:
            for q in PERCENTILES:
                key = percentile_key(metric, q)
                assert key in rec and (rec[key] is None or isinstance(rec[key], float)), key
        assert rec["samples"] == 25 and rec["seed"] == 4
        assert rec["overshoot_deg_p05"] <= rec["overshoot_deg_p95"]
    assert records[0]["settled_samples"] == 0 and records[0]["settling_s_p50"] is None  # PID: not settled
    assert CliRunner().invoke(main, args).stdout == res.stdout


def test_cli_text_prints_the_ensemble_table_and_figures(params_file, tmp_path):
    res = CliRunner().invoke(main, ["validate", params_file, "--preset", "seed", "--scenario", "step",
                                    "--samples", "8", "--plot", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "Ensemble: 8 parameter sets drawn from the fit's covariance (no seed)" in res.output
    assert "8/8 reached" in res.output
    assert (tmp_path / "ensemble_step_PID-IVD.png").stat().st_size > 5000
    assert (tmp_path / "validate_step.png").exists()


def test_cli_samples_without_a_covariance_exit_2_with_one_line(tmp_path):
    path = seed_table().write(tmp_path / "seed.json")
    res = CliRunner().invoke(main, ["validate", str(path), "--samples", "10"])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        f"mrid: error: {path}: --samples: this parameter table has no covariance (it was not written by a fit)"]
    res = CliRunner().invoke(main, ["validate", "--samples", "10"])
    assert res.exit_code == 2
    assert "--samples needs a fitted parameter table" in res.stderr and "Traceback" not in res.output
