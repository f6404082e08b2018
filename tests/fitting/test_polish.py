"""The Gauss-Newton polish with Jacobian reuse (issue 25): the optimum of the trust-region
search, a certificate, bounds held, and a hand-over where Gauss-Newton is poor."""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares
from synthetic_bouc_wen import make_spencer_loops

import mrid.fitting.fit as fit_module
from mrid.fitting import fit_global
from mrid.fitting.polish import gauss_newton_polish

T = np.linspace(0.0, 4.0, 400)


def _problem(noise=0.02, seed=0):
    """y = a exp(-b t) cos(w t) + noise: residual and exact Jacobian in (a, b, w)."""
    y = 2.0 * np.exp(-0.7 * T) * np.cos(3.0 * T) + np.random.default_rng(seed).normal(0, noise, T.size)

    def residual(u):
        a, b, w = u
        return y - a * np.exp(-b * T) * np.cos(w * T)

    def jacobian(u):
        a, b, w = u
        e, c, s = np.exp(-b * T), np.cos(w * T), np.sin(w * T)
        return -np.column_stack([e * c, -a * T * e * c, -a * T * e * s])

    return residual, jacobian


def test_polish_reaches_the_trust_region_optimum_and_certifies_it():
    residual, jacobian = _problem()
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    u0 = np.array([1.8, 0.6, 3.05])  # in the basin, as a sketch's optimum is
    out = gauss_newton_polish(residual, jacobian, u0, lo, hi, ftol=1e-12)
    ref = least_squares(residual, u0, jac=jacobian, ftol=1e-15, xtol=1e-15, gtol=1e-15)
    assert out.certified and out.message.startswith("certified")
    assert math.isclose(out.cost, 2 * ref.cost, rel_tol=1e-10)
    np.testing.assert_allclose(out.u, ref.x, rtol=1e-6)
    # the Jacobian is reused: fewer Jacobians than residuals
    assert out.n_jacobians < out.n_residuals


def test_polish_holds_a_coordinate_on_its_bound():
    residual, jacobian = _problem()
    lo, hi = np.array([-np.inf, 0.8, -np.inf]), np.full(3, np.inf)  # the free optimum has b ~ 0.7
    u0 = np.array([1.8, 0.9, 3.05])
    out = gauss_newton_polish(residual, jacobian, u0, lo, hi, ftol=1e-12)
    ref = least_squares(residual, u0, jac=jacobian, bounds=(lo, hi), ftol=1e-15, xtol=1e-15, gtol=1e-15)
    assert out.certified
    assert out.u[1] == pytest.approx(0.8, abs=0)
    assert math.isclose(out.cost, 2 * ref.cost, rel_tol=1e-9)


def test_polish_hands_over_when_no_step_lowers_the_cost():
    residual, jacobian = _problem()
    u0 = np.array([1.8, 0.6, 3.05])
    out = gauss_newton_polish(residual, lambda u: -jacobian(u), u0, np.full(3, -np.inf),
                              np.full(3, np.inf))  # a Jacobian of the wrong sign: uphill steps
    assert not out.certified
    np.testing.assert_array_equal(out.u, u0)


def test_spencer_fit_polish_matches_the_trust_region_polish(monkeypatch):
    recs = make_spencer_loops()
    polished = fit_global(recs, "spencer", n_starts=1)  # two currents: k0, x0 barely determined,
    # Gauss-Newton poor there, so the polish hands over to the trust-region search
    monkeypatch.setattr(fit_module, "_polish", lambda p, c, u, s: fit_module._local_fit(p, c, u, s))
    trust = fit_global(recs, "spencer", n_starts=1)
    cost = [sum(r.nrmse ** 2 for r in f.records) for f in (polished, trust)]
    assert cost[0] <= cost[1] * (1 + 1e-8)
