"""Random admissible Bouc-Wen parameters (n in [1, 10], beta + gamma >= 0): no failure (issue 15).

The probe that found the beta = -gamma division by zero drew 27 000 sets; 400 here
(a third with beta = -gamma exactly) keep the cost to seconds while covering every
branch of the general-n integrator.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrid.models import get_model

BW = get_model("bouc-wen")
T = np.linspace(0.0, 2.0, 801)
X = 0.1 * np.sin(2 * np.pi * T)  # [rad]


def _draw(rng: np.random.Generator) -> dict[str, float]:
    n = float(rng.choice([rng.uniform(1.0, 10.0), 2.0, float(rng.integers(1, 11))]))
    A = float(10 ** rng.uniform(-2, 2))
    # saturation near the path's amplitude: (A / (beta + gamma))^(1/n) ~ 0.05 .. 1 rad
    b = A / float(10 ** rng.uniform(-1.3, 0)) ** n
    gamma = float(b * rng.uniform(0.0, 1.0))
    branch = rng.integers(4)
    beta = -gamma if branch == 0 else (gamma if branch == 1 else float(b * rng.uniform(-1.0, 1.0)))
    beta = max(beta, -gamma)
    return {"alpha": float(10 ** rng.uniform(0, 3)), "c": float(rng.uniform(0, 1)), "A": A,
            "beta": beta, "gamma": gamma, "n": n}


def test_random_admissible_parameters_evaluate_finite_and_bounded():
    rng = np.random.default_rng(15)
    for k in range(400):
        p = _draw(rng) if k % 3 else dict(_draw(rng), beta=-1.0)  # ensure beta = -gamma often
        if k % 3 == 0:
            p["gamma"] = 1.0
        m = BW(**p)
        z = m.z(X)
        torque = m.torque(T, X)
        assert np.all(np.isfinite(torque)), p
        b_load = p["beta"] + p["gamma"]
        bound = (p["A"] / b_load) ** (1 / p["n"]) if b_load > 0 else p["A"] * 2 * np.max(np.abs(X))
        assert np.max(np.abs(z)) <= bound * (1 + 1e-9) + 1e-15, p


@pytest.mark.parametrize("n", [1.0, 1.5, 2.0, 3.0, 7.25, 10.0])
def test_beta_minus_gamma_loading_is_linear(n):
    """beta = -gamma: dz/dx = A exactly while sign(dx)*z >= 0, so z = A*x on the first quarter cycle."""
    m = BW(alpha=1.0, c=0.0, A=2.5, beta=-40.0, gamma=40.0, n=n)
    quarter = T <= 0.25
    np.testing.assert_allclose(m.z(X)[quarter], 2.5 * X[quarter], rtol=1e-12, atol=1e-15)
    # unloading (w = -z < 0): dw/dxi = A + 2*gamma*|w|^n > A, so z falls faster than A*dx
    z = m.z(X)
    half = (T > 0.25) & (T <= 0.5)
    assert np.all(z[half] <= 2.5 * X[half] + 1e-12)
    assert np.all(np.isfinite(z))


def test_beta_minus_gamma_general_n_matches_exact_n2_kernel():
    """n -> 2 through the general integrator agrees with the exact n = 2 Riccati step."""
    exact = BW(alpha=1.0, c=0.0, A=1.0, beta=-30.0, gamma=30.0, n=2.0).z(X)
    general = BW(alpha=1.0, c=0.0, A=1.0, beta=-30.0, gamma=30.0, n=2.0 + 1e-9).z(X)
    np.testing.assert_allclose(general, exact, rtol=1e-6, atol=1e-9)
