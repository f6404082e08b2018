"""Honest uncertainty: reported standard errors match the scatter of estimates over noise draws."""

import numpy as np
from synthetic_bouc_wen import make_loops

from mrid.fitting import fit_global


def test_standard_errors_match_the_scatter_over_noise_realisations():
    truth = dict(alpha=[150.0, 300.0], c=[0.2, 0.5], A=1.0, beta=3.0e4, gamma=1.0e4)
    estimates, errors = [], []
    for seed in range(12):
        recs, _ = make_loops([0.0, 1.0], truth["alpha"], truth["c"], beta=truth["beta"], gamma=truth["gamma"],
                             noise=0.02, cycles=3.0, fs=500.0, seed=100 + seed)
        res = fit_global(recs, n_starts=1)
        estimates.append([res.values["alpha"][1], res.values["c"][1], res.values["beta"][0], res.values["gamma"][0]])
        errors.append([res.stderr["alpha"][1], res.stderr["c"][1], res.stderr["beta"][0], res.stderr["gamma"][0]])
    scatter = np.std(estimates, axis=0, ddof=1)
    reported = np.mean(errors, axis=0)
    # 12 draws: the sample std is within a factor ~1.5 of the truth with high probability
    np.testing.assert_array_less(scatter / reported, 1.8)
    np.testing.assert_array_less(reported / scatter, 1.8)
    # and the estimates are unbiased within their errors
    mean = np.mean(estimates, axis=0)
    target = np.array([truth["alpha"][1], truth["c"][1], truth["beta"], truth["gamma"]])
    np.testing.assert_array_less(np.abs(mean - target), 4 * reported / np.sqrt(12) + 1e-3 * np.abs(target))
