"""A fit result is immutable all the way down and carries lmfit's fit statistics."""

import pickle

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops

from mrid.fitting import fit_global, predict


def _loops():
    return make_loops([0.0, 1.0], [100.0, 250.0], [0.1, 0.2], beta=4000.0, gamma=1000.0, seed=5, cycles=3.0,
                      fs=400.0)[0]


@pytest.fixture(scope="module")
def result():
    return fit_global(_loops(), n_starts=1)


def test_no_container_of_a_result_can_be_changed(result):
    with pytest.raises(ValueError, match="read-only"):
        result.values["alpha"][0] = 99.0
    with pytest.raises(ValueError, match="read-only"):
        result.records[0].predicted[:] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        result.covariance[0, 0] = 0.0
    with pytest.raises(AttributeError):
        result.records.clear()
    with pytest.raises(TypeError, match="does not support item assignment"):
        result.options["burn_in"] = 0.0
    with pytest.raises(TypeError, match="does not support item assignment"):
        result.attempts[0]["cost"] = 0.0
    with pytest.raises(TypeError, match="does not support item assignment"):
        result.invariant_values["yield_torque"]["value"] = None
    with pytest.raises(AttributeError, match="cannot assign"):
        result.model = "tanh"


def test_a_pickled_result_comes_back_frozen_and_equal(result):
    """Dask ships results between processes: the copy is as read-only as the original."""
    back = pickle.loads(pickle.dumps(result))
    np.testing.assert_array_equal(back.values["alpha"], result.values["alpha"])
    assert back.report() == result.report()
    with pytest.raises(ValueError, match="read-only"):
        back.values["alpha"][0] = 99.0
    with pytest.raises(TypeError, match="does not support item assignment"):
        back.fixed["A"] = 2.0


def test_statistics_follow_lmfits_definitions(result):
    """chisqr from the residual arrays themselves; aic, bic, redchi as lmfit's MinimizerResult."""
    resid = np.concatenate([((r.measured - r.predicted) / np.ptp(r.measured[r.mask]))[r.mask]
                            for r in result.records])
    n, k = resid.size, len(result.labels)
    assert (result.ndata, result.nvarys, result.nfree) == (n, k, n - k)
    assert k == 7  # alpha, c at 2 currents; beta, gamma, f0 shared
    assert result.chisqr == pytest.approx(float(resid @ resid), rel=1e-12)
    assert result.redchi == pytest.approx(result.chisqr / (n - k), rel=1e-12)
    assert result.aic == pytest.approx(n * np.log(result.chisqr / n) + 2 * k, rel=1e-12)
    assert result.bic == pytest.approx(n * np.log(result.chisqr / n) + np.log(n) * k, rel=1e-12)
    d = result.to_dict()
    assert {key: d[key] for key in ("ndata", "nvarys", "nfree")} == {"ndata": n, "nvarys": k, "nfree": n - k}
    assert d["aic"] == pytest.approx(result.aic)
    text = result.report()
    assert f"# data points      = {n}" in text and f"Akaike info crit   = {result.aic:.6g}" in text


def test_a_prediction_of_the_fitted_records_has_the_fits_statistics(result):
    stats = predict(result.table(), _loops()).statistics(result.nvarys)
    assert stats.ndata == result.ndata
    assert stats.aic == pytest.approx(result.aic, rel=1e-9) and stats.bic == pytest.approx(result.bic, rel=1e-9)
