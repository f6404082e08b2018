"""Exact design sensitivities (issue 12) against central differences of the design.

The tangent kernels differentiate the discrete solution the models evaluate, so their
derivatives must agree with central differences of ``design`` to the differences'
own accuracy (1e-6 relative asked; the exact steps reach ~1e-9).  The adaptive
integrators (Spencer, general-n Bouc-Wen) are compared at tight tolerances, where the
step sizes the error control picks no longer move the differences.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrid.exceptions import IntegrationWarning
from mrid.models import BoucWen, Dahl, Spencer
from mrid.models._bouc_wen_general import _dopri, torque_path_general_into
from mrid.models._sensitivities import spencer_sensitivities

T = np.linspace(0.0, 2.0, 801)
X = 0.01 * np.sin(2 * np.pi * T) + 0.002 * np.sin(6 * np.pi * T + 0.3)  # minor loops too
V = np.gradient(X, T)


def _central(design, nl, name, rel):
    h = rel * abs(nl[name])
    op, bp = design({**nl, name: nl[name] + h})
    om, bm = design({**nl, name: nl[name] - h})
    return (np.asarray(op) - np.asarray(om)) / (2 * h), (bp - bm) / (2 * h)


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize(("cls", "nl"), [
    (BoucWen, {"A": 1.0, "beta": 2e4, "gamma": 5e3, "n": 2.0}),
    (BoucWen, {"A": 1.0, "beta": -3.9e4, "gamma": 4e4, "n": 2.0}),  # beta < 0 (UTFSM-like)
    (BoucWen, {"A": 2.5, "beta": 1e3, "gamma": 3e3, "n": 2.0}),  # gamma > beta: tan branch
    (Dahl, {"sigma": 300.0}),
])
def test_exact_step_sensitivities_match_central_differences(cls, nl):
    wrt = tuple(k for k in nl if k != "n")
    offset, basis, d_off, d_bas = cls.design_sensitivities(T, X, V, wrt, **nl)
    o_ref, b_ref = cls.design(T, X, V, **nl)
    np.testing.assert_array_equal(offset, o_ref)
    # the same exact path: stepped sample by sample by the tangent kernel (numba), run by
    # run by Bouc-Wen's design (numpy, _bouc_wen_runs), so equal to rounding
    np.testing.assert_allclose(basis, b_ref, rtol=1e-12, atol=1e-12 * np.abs(b_ref).max())
    for j, name in enumerate(wrt):
        fo, fb = _central(lambda p: cls.design(T, X, V, **p), nl, name, 1e-6)
        assert np.all(d_off[:, j] == 0.0)
        assert _rel(d_bas[:, :, j], fb) < 1e-6, name
        assert np.max(np.abs(d_bas[:, :, j])) > 0.0


SPENCER_CASES = [
    # the UTFSM fit's neighbourhood (beta < 0, k0 ~ 0) and Spencer's Table 1 with n free
    {"alpha": 2e6, "c0": 5000.0, "c1": 8e4, "k0": 100.0, "x0": -1e-3, "A": 1.0,
     "beta": -3.9e8, "gamma": 4.0e8, "n": 2.0},
    {"alpha": 2e4, "c0": 2000.0, "c1": 3e4, "k0": 4000.0, "x0": 0.1, "A": 300.0,
     "beta": 3.6e6, "gamma": 3.6e6, "n": 2.3},
]


@pytest.mark.parametrize("p", SPENCER_CASES)
def test_spencer_sensitivities_match_central_differences(p):
    wrt = ("alpha", "c0", "c1", "k0", "x0", "A", "beta", "gamma", "n")
    tol = 1e-12
    offset, basis, d_off, d_bas, floor = spencer_sensitivities(T, X, V, X[0], 0.0, p, wrt, tol)
    assert floor == 0
    for j, name in enumerate(wrt):
        def design(q):
            o, b, *_ = spencer_sensitivities(T, X, V, X[0], 0.0, q, (), tol)
            return o, b
        fo, fb = _central(design, p, name, 1e-6 if name in ("beta", "gamma") else 1e-4)
        if name == "x0":
            np.testing.assert_array_equal(d_bas[:, 0, j], -1.0)
            continue
        # beta, gamma: the difference of two ~4e8 values sets the scale; step kept small
        assert _rel(d_off[:, j], fo) < 1e-6, name


def test_spencer_model_hook_is_its_design():
    p = SPENCER_CASES[1]
    offset, basis, d_off, d_bas = Spencer.design_sensitivities(T, X, V, ("alpha", "x0"), **p)
    o_ref, b_ref = Spencer.design(T, X, V, **p)
    np.testing.assert_array_equal(offset, o_ref)
    np.testing.assert_array_equal(basis, b_ref)
    assert d_off.shape == (T.size, 2) and d_bas.shape == (T.size, 1, 2)


GENERAL_N_CASES = [
    ({"A": 1.0, "beta": 2e4, "gamma": 5e3, "n": 1.5}, 0.0),  # unloading in r (beta > gamma)
    ({"A": 1.0, "beta": 5e7, "gamma": 7e7, "n": 3.0}, 0.0),  # beta - gamma < 0: w integrated
    ({"A": 1.0, "beta": -3e4, "gamma": 4e4, "n": 1.7}, 0.0),  # beta < 0, beta + gamma > 0
    ({"A": 2.0, "beta": 2e6, "gamma": 2e6, "n": 2.5}, 0.0),  # beta - gamma = 0 (series length)
    ({"A": 1.3, "beta": 1e3, "gamma": 3e3, "n": 1.2}, 5e-3),  # z0 above w*: the bound is |z0|
    ({"A": 1.0, "beta": 5e3, "gamma": 4.9e3, "n": 1.5}, 0.0),  # small beta - gamma > 0: series length
]


@pytest.mark.parametrize(("nl", "z0"), GENERAL_N_CASES)
def test_general_n_sensitivities_match_central_differences(nl, z0):
    wrt = ("A", "beta", "gamma", "n")
    offset, basis, d_off, d_bas = BoucWen.design_sensitivities(T, X, V, wrt, state0=(z0,), **nl)
    o_ref, b_ref = BoucWen.design(T, X, V, state0=(z0,), **nl)
    np.testing.assert_array_equal(offset, o_ref)
    np.testing.assert_array_equal(basis, b_ref)  # the same operations as the forward kernel
    assert np.ptp(basis[:, 1]) > 0.0
    for j, name in enumerate(wrt):
        _, fb = _central(lambda p: BoucWen.design(T, X, V, state0=(z0,), **p), nl, name, 1e-6)
        assert np.all(d_off[:, j] == 0.0)
        assert _rel(d_bas[:, :, j], fb) < 1e-6, name
        assert np.max(np.abs(d_bas[:, 1, j])) > 0.0
        assert np.all(d_bas[:, [0, 2], j] == 0.0)


def test_n_sensitivity_at_n_2_matches_central_differences():
    # the design steps n = 2 exactly, and n = 2 +- h with the general kernel
    nl = {"A": 1.0, "beta": 2e4, "gamma": 5e3, "n": 2.0}
    _, basis, _, d_bas = BoucWen.design_sensitivities(T, X, V, ("gamma", "n"), **nl)
    np.testing.assert_allclose(basis, BoucWen.design(T, X, V, **nl)[1], rtol=1e-12, atol=1e-15)
    for j, name in enumerate(("gamma", "n")):
        _, fb = _central(lambda p: BoucWen.design(T, X, V, **p), nl, name, 1e-6)
        assert _rel(d_bas[:, :, j], fb) < 1e-6, name


def test_general_n_sensitivities_refuse_unknown_parameters():
    with pytest.raises(NotImplementedError, match="alpha"):
        BoucWen.design_sensitivities(T, X, V, ("beta", "alpha"), beta=1e4, gamma=1e3, n=1.5)


def test_general_n_sensitivities_warn_on_floor_or_cap(monkeypatch):
    import mrid.models._bouc_wen_general_tangent as tangent

    def flagged(out, dout, *args):
        out.fill(0.0)
        dout.fill(0.0)
        return 2

    monkeypatch.setattr(tangent, "z_path_general_tangent_into", flagged)
    with pytest.warns(IntegrationWarning, match=r"n = 1.5.*floor or iteration cap at 2 of 801"):
        BoucWen.design_sensitivities(T, X, V, ("beta",), beta=1e4, gamma=1e3, n=1.5)


def test_general_n_integrator_reports_floor_and_cap(monkeypatch):
    out = np.empty_like(X)
    assert torque_path_general_into(out, X, V, 1.0, 0.0, 1.0, 2e4, 5e3, 1.5, 0.0, 1e-12, False) == 0
    # a tolerance of 1e-300 cannot be met: steps shrink to the floor, and the cap ends the piece
    _, status = _dopri(3, -1e-3, 0.0, 1e-2, 1e-2, 1e-300, 1e-300, 0.0, 0.0, 1.5, 1.0, 2.5e4, 1.5e4)
    assert status & 1 and status & 2
    _, status = _dopri(3, -1e-3, 0.0, 1e-2, 1e-2, 1e-10, 1e-12, 0.0, 0.0, 1.5, 1.0, 2.5e4, 1.5e4)
    assert status == 0
    # the model turns a non-zero count into a warning
    import mrid.models._bouc_wen_general as general

    def flagged(out, *args):  # a finite path with 3 flagged steps (a NaN path is refused, tests/hostile)
        out.fill(0.0)
        return 3

    monkeypatch.setattr(general, "torque_path_general_into", flagged)
    with pytest.warns(IntegrationWarning, match=r"n = 1.5.*floor or iteration cap at 3 of 801"):
        BoucWen(alpha=1.0, c=0.0, beta=2e4, gamma=5e3, n=1.5).torque(T, X, V)
