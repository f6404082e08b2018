"""FitResult.invariants: any n, the full covariance (delta method), negative beta."""

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops

from mrid.fitting import fit_global
from mrid.models import BoucWen


def _analytic_yield_torque_stderr(res, g):
    """Delta method by hand: T_y = alpha*(A/(beta+gamma))**(1/n), every free value's covariance."""
    v = {k: float(a[g]) for k, a in res.values.items()}
    bsum = v["beta"] + v["gamma"]
    ty = v["alpha"] * (v["A"] / bsum) ** (1 / v["n"])
    d = {"alpha": ty / v["alpha"], "beta": -ty / (v["n"] * bsum), "gamma": -ty / (v["n"] * bsum),
         "n": -ty * np.log(v["A"] / bsum) / v["n"] ** 2}
    grad = np.array([d.get(name, 0.0) if group in (None, g) else 0.0 for name, group in res.slots])
    return ty, float(np.sqrt(grad @ res.covariance @ grad)), float(np.sqrt(grad**2 @ np.diag(res.covariance)))


def test_free_n_invariants_use_the_exponent_and_the_correlations():
    recs, _ = make_loops([0.0, 1.0], [100.0, 250.0], [0.1, 0.2], beta=4000.0, gamma=2000.0, seed=8)
    res = fit_global(recs, fixed={"n": None})
    assert "n" not in res.fixed
    assert res.values["n"][0] == pytest.approx(2.0, rel=0.05)
    inv = res.invariants()
    for g in range(2):
        ty, se, se_uncorrelated = _analytic_yield_torque_stderr(res, g)
        assert inv["yield_torque"]["value"][g] == pytest.approx(ty, rel=1e-12)
        assert inv["yield_torque"]["stderr"][g] == pytest.approx(se, rel=1e-3)
        # beta, gamma and n are strongly correlated: neglecting it would overstate the error
        assert se < 0.5 * se_uncorrelated
    model = BoucWen(**{k: float(a[1]) for k, a in res.values.items()})
    assert inv["pre_yield_stiffness"]["value"][1] == pytest.approx(model.invariants()["pre_yield_stiffness"])


def test_negative_beta_gives_a_negative_shape_ratio():
    beta, gamma = -300.0, 1000.0
    recs, _ = make_loops([0.0, 1.0], [100.0, 250.0], [0.1, 0.2], beta=beta, gamma=gamma, seed=9)
    res = fit_global(recs)
    shape = res.invariants()["shape_ratio"]
    assert np.all(shape["value"] < 0)
    np.testing.assert_allclose(shape["value"], gamma / beta, rtol=0.05)
    assert np.all(np.isfinite(shape["stderr"])) and np.all(shape["stderr"] > 0)
    assert BoucWen(beta=beta, gamma=gamma).invariants()["shape_ratio"] == pytest.approx(gamma / beta)
    assert BoucWen(beta=0.0, gamma=gamma).invariants()["shape_ratio"] == np.inf
