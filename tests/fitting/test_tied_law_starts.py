"""A tied and lawed fit starts from the unconstrained fit mapped in the model's search coordinates.

On the UTFSM damper the free Spencer fit put beta at -0.999 gamma at 0 A (gamma 3.7e10,
beta + gamma 3.7e7); the thesis form (beta = gamma, gamma by an exp law in current) took
gamma as it was, so beta + gamma started 2000 times too large: a yield displacement where z
saturates at once, a start at 28 % NRMSE, and a fit that ended there (27 %, against 4 % free).
"""

import dataclasses

import numpy as np
import pytest
from synthetic_bouc_wen import make_loops

import mrid.fitting.fit as fit_module
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet

CURRENTS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
TIE = {"beta": "gamma"}
LAW = {"gamma": "exp"}


def _gamma(i):
    return 1000.0 + 2000.0 * (1.0 - np.exp(-np.asarray(i) / 0.4))  # [rad^-2]: yield 0.016 rad at 0 A


@pytest.fixture(scope="module")
def tied_lawed_loops():
    """Noise-free Bouc-Wen loops with beta = gamma and gamma(I) an exp law."""
    recs = []
    for k, i in enumerate(CURRENTS):
        (r,), _ = make_loops([i], [500.0 + 300.0 * i], [0.1 + 0.2 * i], beta=_gamma(i), gamma=_gamma(i), noise=0.0)
        recs.append(LoopRecord(r.time, r.displacement, r.load, r.current, test=f"T{k}", frequency=r.frequency))
    return RecordSet(recs)


@pytest.fixture
def degenerate_free_fit(monkeypatch):
    """The unconstrained fit of a tied fit's start as on the UTFSM damper: at the two lowest
    currents beta -> -0.999 gamma with the fitted beta + gamma kept (the shape direction the
    real data left open).  Returns the per-current beta + gamma it reported."""
    real = fit_module.fit_global
    seen = {}

    def free_fit(records, model=None, **kwargs):
        res = real(records, model, **kwargs)
        if kwargs.get("constraints") == {} and kwargs.get("laws") == {}:  # the start's free fit
            bsum = res.values["beta"] + res.values["gamma"]
            gamma = np.where(res.currents <= 0.25, 1000.0 * bsum, res.values["gamma"])
            seen["bsum"] = bsum
            # a result is read-only: the degenerate one is a new result
            return dataclasses.replace(res, values={**res.values, "beta": bsum - gamma, "gamma": gamma})
        return res

    monkeypatch.setattr(fit_module, "fit_global", free_fit)
    return seen


def _start_bsum(res):
    """beta + gamma = 2 gamma(I) of the tied fit's first search start, at each current."""
    start = res.attempts[0]["start"]
    p0, p1, i_s = (start[f"gamma_{s}"] for s in ("p0", "p1", "Is"))
    return 2.0 * (p0 + p1 * (1.0 - np.exp(-res.currents / i_s)))


def test_tie_keeps_the_free_fits_yield_displacement(tied_lawed_loops, degenerate_free_fit):
    res = fit_global(tied_lawed_loops, "bouc-wen", constraints=TIE, laws=LAW, n_starts=1)
    # the start's beta + gamma is the free fit's at every current (within the exp law's reach),
    # not 2 gamma = 2000 (beta + gamma) where the free fit had beta -> -gamma
    np.testing.assert_allclose(_start_bsum(res), degenerate_free_fit["bsum"], rtol=0.05)


def test_tied_lawed_fit_recovers_its_truth_from_a_degenerate_free_fit(tied_lawed_loops, degenerate_free_fit):
    res = fit_global(tied_lawed_loops, "bouc-wen", constraints=TIE, laws=LAW, n_starts=1)
    coefs = res.laws["gamma"]["coefficients"]
    np.testing.assert_allclose([coefs["gamma_p0"], coefs["gamma_p1"], coefs["gamma_Is"]], [1000, 2000, 0.4],
                               rtol=1e-5)
    np.testing.assert_array_equal(res.values["beta"], res.values["gamma"])
    assert res.nrmse < 1e-3


def test_exp_law_start_is_the_free_fits_values_exactly(tied_lawed_loops):
    """Data that obey the tie: the start is the truth (the law fitted in the search coordinates, not
    the exp law's rate current on a grid)."""
    res = fit_global(tied_lawed_loops, "bouc-wen", constraints=TIE, laws=LAW, n_starts=1)
    np.testing.assert_allclose(_start_bsum(res), 2.0 * _gamma(CURRENTS), rtol=1e-4)
    assert res.nrmse < 1e-3
