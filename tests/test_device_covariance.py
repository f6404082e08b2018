"""The fit's parameter covariance in parameter tables, draws from it, prediction bands."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from mrid.cli import main
from mrid.exceptions import TableError
from mrid.fitting import fit_global, predict
from mrid.loops import LoopRecord, RecordSet, write_loops
from mrid.models import BoucWen
from mrid.tables import ParameterTable, read_table, seed_table

TRUTH = dict(alpha=[150.0, 300.0], c=[0.2, 0.5], A=1.0, beta=3.0e4, gamma=1.0e4)


def _loops(noise=0.02, cycles=3.0, fs=500.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, cycles, 1.0 / fs)
    x = 0.0175 * np.sin(2 * np.pi * t)
    out = []
    for k, (cur, a, c) in enumerate(zip([0.0, 1.0], TRUTH["alpha"], TRUTH["c"], strict=True)):
        load = BoucWen(alpha=a, c=c, A=1.0, beta=TRUTH["beta"], gamma=TRUTH["gamma"]).torque(t, x)
        load = load + rng.normal(0.0, noise * np.max(np.abs(load)), t.size)
        out.append(LoopRecord(t, x, load, cur, test=f"r{k}", frequency=1.0))
    return RecordSet(out)


@pytest.fixture(scope="module")
def fitted():
    return fit_global(_loops(), n_starts=1).table()


def test_the_fit_hands_its_full_covariance_to_the_table(fitted):
    cov = fitted.covariance
    labels = cov["parameters"]
    assert set(labels) == {"alpha[0]", "alpha[1]", "c[0]", "c[1]", "beta", "gamma", "f0"}  # A is the fixed gauge
    m = cov["matrix"]
    np.testing.assert_allclose(m, m.T, rtol=1e-10, atol=0)
    assert np.all(np.linalg.eigvalsh(m) > -1e-12 * np.max(np.abs(m)))
    # its diagonal is the square of the standard errors the table already stores
    for k, label in enumerate(labels):
        name, _, row = label.partition("[")
        se = fitted.stderr[name][int(row[:-1]) if row else 0]
        assert np.sqrt(m[k, k]) == pytest.approx(se, rel=1e-12)


@pytest.mark.parametrize("suffix", [".json", ".csv", ".h5"])
def test_covariance_round_trips_exactly(fitted, tmp_path, suffix):
    back = read_table(fitted.write(tmp_path / f"p{suffix}"))
    assert back.covariance["parameters"] == fitted.covariance["parameters"]
    np.testing.assert_array_equal(back.covariance["matrix"], fitted.covariance["matrix"])
    np.testing.assert_array_equal(back.with_options(method="linear").covariance["matrix"], fitted.covariance["matrix"])


def test_a_table_without_a_fit_has_no_covariance(tmp_path):
    t = seed_table()
    assert t.covariance is None
    assert "covariance" not in json.loads(t.write(tmp_path / "s.json").read_text())
    with pytest.raises(TableError, match="no covariance"):
        t.sample(3)


def test_a_malformed_covariance_is_refused(fitted, tmp_path):
    d = fitted.to_dict()
    d["covariance"]["matrix"] = d["covariance"]["matrix"][:-1]
    with pytest.raises(TableError, match="covariance is 6x7 for 7 parameters"):
        ParameterTable.from_dict(d)
    d = fitted.to_dict()
    d["covariance"]["parameters"][0] = "delta[0]"
    with pytest.raises(TableError, match="covariance label 'delta\\[0\\]'"):
        ParameterTable.from_dict(d)
    d = fitted.to_dict()
    d["covariance"] = [1, 2]
    with pytest.raises(TableError, match="covariance must be an object"):
        ParameterTable.from_dict(d)


def test_draws_follow_the_covariance_and_are_admissible(fitted):
    draws = fitted.sample(3000, seed=7)
    assert len(draws) == 3000
    labels = fitted.covariance["parameters"]

    def vec(t):
        return [t.values[n.partition("[")[0]][int(n.partition("[")[2][:-1]) if "[" in n else 0] for n in labels]

    sample = np.array([vec(t) for t in draws])
    se = np.sqrt(np.diag(fitted.covariance["matrix"]))
    assert np.all(np.abs(sample.mean(axis=0) - vec(fitted)) < 5 * se / np.sqrt(3000))
    np.testing.assert_allclose(sample.std(axis=0, ddof=1), se, rtol=0.08)
    assert all(t.values["A"][0] == 1.0 for t in draws[:10])  # the fixed gauge is not drawn
    # same seed, same draws
    assert fitted.sample(2, seed=7)[1].values["alpha"].tolist() == draws[1].values["alpha"].tolist()


def test_prediction_bands_contain_the_nominal_and_shrink_with_better_data():
    widths = []
    for noise, cycles in ((0.04, 2.0), (0.01, 6.0)):
        recs = _loops(noise=noise, cycles=cycles, seed=3)
        table = fit_global(recs, n_starts=1).table()
        pred = predict(table, recs, samples=200, seed=1)
        assert len(pred.ensembles) == 2 and pred.ensembles[0].shape[0] == 200
        for r, (lo, _mid, hi) in zip(pred.records, pred.bands(), strict=True):
            assert np.all(lo <= hi)
            inside = np.mean((r.predicted >= lo - 1e-12) & (r.predicted <= hi + 1e-12))
            assert inside >= 0.95
        widths.append(np.mean([row["band_width_rms"] for row in pred.summary()]))
    assert widths[1] < 0.5 * widths[0]


def test_cli_predict_samples_writes_bands(fitted, tmp_path):
    params = fitted.write(tmp_path / "p.json")
    loops = tmp_path / "loops.csv"
    write_loops(_loops(seed=5), loops)
    out = tmp_path / "pred.csv"
    res = CliRunner().invoke(main, ["predict", str(params), str(loops), "--samples", "40", "--seed", "2",
                                    "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "prediction band p05-p95 from 40 parameter sets" in res.output
    head = out.read_text().splitlines()[0]
    assert "predicted_p05[N*m]" in head and "predicted_p95[N*m]" in head
    js = CliRunner().invoke(main, ["predict", str(params), str(loops), "--samples", "40", "--seed", "2", "--json"])
    again = CliRunner().invoke(main, ["predict", str(params), str(loops), "--samples", "40", "--seed", "2", "--json"])
    rows = json.loads(js.output)
    assert rows == json.loads(again.output) and rows[0]["band_width_rms"] > 0
    bare = seed_table().write(tmp_path / "seed.json")
    bad = CliRunner().invoke(main, ["predict", str(bare), str(loops), "--samples", "5", "--clamp"])
    assert bad.exit_code == 2
    assert bad.output.strip().splitlines()[-1].startswith("mrid: error:") and "no covariance" in bad.output
