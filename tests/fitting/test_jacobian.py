"""The exact variable-projection Jacobian (issue 12): against central differences of the
projected residual, and fits that reach the finite-difference fit's optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops

from mrid.exceptions import InputError
from mrid.fitting import fit_global
from mrid.fitting.jacobian import ProjectedJacobian, projected_jacobian
from mrid.fitting.problem import Layout, VarProProblem, prepare_records
from mrid.fitting.starts import Coordinates
from mrid.models import get_model

CURRENTS = (0.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def loops():
    # z in [rad]: yield displacement sqrt(1/(beta+gamma)) ~ 2.6 mrad, 17 % of the 10 deg stroke
    return make_loops(CURRENTS, alpha=(500.0, 640.0, 800.0), c=(0.1, 0.14, 0.32),
                      beta=1.3e5, gamma=5.0, noise=0.02, seed=7)[0]


def _problem(records, model, fixed=None):
    prepared, currents = prepare_records(records)
    layout = Layout.build(get_model(model), currents.size, None, fixed)
    problem = VarProProblem(layout, prepared)
    return problem, Coordinates(layout, problem.theta_slots, prepared)


def _check(problem, coords, theta, threads=2, step=1e-7):
    u = coords.from_values(theta)
    jac = ProjectedJacobian(problem, coords, threads=threads)(u)
    r0 = problem.residual(coords.to_values(u))
    assert np.linalg.norm(r0) > 1e-3  # a non-zero residual: the Golub-Pereyra term matters
    for i in range(u.size):
        h = step * max(1.0, abs(u[i]))
        up, um = u.copy(), u.copy()
        up[i] += h
        um[i] -= h
        fd = (problem.residual(coords.to_values(up)) - problem.residual(coords.to_values(um))) / (2 * h)
        assert np.linalg.norm(jac[:, i] - fd) <= 1e-6 * np.linalg.norm(fd), coords.names[i]
    return jac


def test_bouc_wen_jacobian_matches_central_differences(loops, monkeypatch):
    import mrid.fitting.jacobian as jacobian

    monkeypatch.setattr(jacobian, "PARALLEL_MIN_SAMPLES", 0)  # these small records too
    problem, coords = _problem(loops, "bouc-wen")
    # away from the optimum (beta 30 % high, gamma large): residual well above the noise
    theta = {("beta", None): 1.7e5, ("gamma", None): 2.0e4}
    serial = _check(problem, coords, theta, threads=1)
    parallel = _check(problem, coords, theta, threads=2)
    np.testing.assert_array_equal(serial, parallel)  # same numbers, whatever the threads
    assert jacobian._POOL is not None and jacobian._POOL._max_workers == 2


def test_jacobian_with_free_gauge_and_fixed_linear_parameter(loops):
    problem, coords = _problem(loops, "bouc-wen", fixed={"A": None, "c": 0.12})
    _check(problem, coords, {("A", None): 1.3, ("beta", None): 1.7e5, ("gamma", None): 2.0e4})


@pytest.mark.parametrize("model", ["dahl", "bingham", "tanh"])
def test_other_models_jacobian_matches_central_differences(loops, model):
    # Dahl: exact tangent kernel; Bingham and tanh: per-record central differences
    problem, coords = _problem(loops, model)
    theta = {s: float(problem.layout.specs[s[0]].default) * 1.7 or 0.3 for s in problem.theta_slots}
    _check(problem, coords, theta)


def test_spencer_jacobian_is_assembled_per_record(loops):
    # per-current parameters: with k1 fixed (no linear parameter coupling the records
    # through the projection) the columns of another current's records are exactly zero
    problem, coords = _problem(loops, "spencer", fixed={"k1": 1.0})
    theta = {s: {"alpha": 2e3, "c0": 0.1, "c1": 1.0, "k0": 1.0, "x0": 0.0, "beta": 1.3e5,
                 "gamma": 5.0}[s[0]] for s in problem.theta_slots}
    u = coords.from_values(theta)
    jac = ProjectedJacobian(problem, coords)(u)
    rows = np.cumsum([0] + [r.n_used for r in problem.records])
    for k, name in enumerate(coords.names):
        if name.startswith(("alpha_", "c0_", "c1_")):
            g = int(name.rsplit("_", 1)[1])
            for j, r in enumerate(problem.records):
                block = jac[rows[j]:rows[j + 1], k]
                assert (np.any(block != 0.0)) == (r.group == g), name


def test_jac_option_is_checked(loops):
    problem, coords = _problem(loops, "bouc-wen")
    assert projected_jacobian(problem, coords, "2-point") == "2-point"
    assert projected_jacobian(problem, coords, "auto") is None  # two coordinates: FD pays
    assert isinstance(projected_jacobian(problem, coords, "exact"), ProjectedJacobian)
    with pytest.raises(InputError, match="solver jac must be"):
        projected_jacobian(problem, coords, "analytic")


@pytest.mark.parametrize(("model", "fixed"), [("bouc-wen", None), ("bouc-wen", {"A": None}),
                                              ("dahl", None)])
def test_exact_and_finite_difference_fits_reach_the_same_optimum(loops, model, fixed):
    exact = fit_global(loops, model, fixed=fixed, solver={"jac": "exact"})
    fd = fit_global(loops, model, fixed=fixed, solver={"jac": "2-point"})
    ce = sum(r.nrmse ** 2 for r in exact.records)
    cf = sum(r.nrmse ** 2 for r in fd.records)
    assert math.isclose(ce, cf, rel_tol=1e-8)
