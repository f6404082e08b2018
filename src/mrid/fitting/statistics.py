"""Fit statistics in lmfit's definitions: ndata, nvarys, nfree, chisqr, redchi, aic, bic."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

#: chisqr is kept above this times ndata before its logarithm (lmfit's floor)
CHISQR_FLOOR = 1e-250


@dataclass(frozen=True)
class FitStatistics:
    """The statistics people compare least-squares fits by (lmfit's ``MinimizerResult``).

    Attributes
    ----------
    ndata : int
        Samples in the residual (past each record's burn-in) [1].
    nvarys : int
        Free values of the fit: nonlinear search values and the linear coefficients
        that variable projection solves exactly [1].
    nfree : int
        ``ndata - nvarys`` [1].
    chisqr : float
        Sum of the squared residuals, each record's divided by the peak-to-peak of its
        measured load (so records of different load weigh alike) [1].
    redchi : float
        ``chisqr / max(1, nfree)`` [1].
    aic, bic : float
        Akaike and Bayesian information criteria of the Gaussian likelihood of those
        residuals: ``ndata ln(chisqr/ndata) + 2 nvarys`` and
        ``ndata ln(chisqr/ndata) + nvarys ln(ndata)`` [1].

    Notes
    -----
    As in lmfit (``lmfit/minimizer.py``, ``MinimizerResult._calculate_statistics``),
    samples are treated as independent; densely sampled, filtered loops are not, so AIC
    and BIC penalise parameters too little: read them beside a cross-validated error.
    Criteria compare models only on the same samples (e.g. a
    :func:`mrid.fitting.predict` of the full-rate records, whatever each fit's
    decimation).
    """

    ndata: int
    nvarys: int
    nfree: int
    chisqr: float
    redchi: float
    aic: float
    bic: float

    @classmethod
    def of(cls, record_fits: Sequence[Any], nvarys: int) -> FitStatistics:
        """The statistics of per-record matches (:class:`~mrid.fitting.result.RecordFit`)
        of a fit with ``nvarys`` free values."""
        counts = [int(r.mask.sum()) for r in record_fits]
        ndata = sum(counts)
        if ndata == 0:
            nan = math.nan
            return cls(0, nvarys, -nvarys, nan, nan, nan, nan)
        # n_r NRMSE_r^2 is record r's sum of squared residuals over its peak-to-peak squared
        chisqr = sum(n * r.nrmse ** 2 for n, r in zip(counts, record_fits, strict=True))
        nfree = ndata - nvarys
        neg2_log_likelihood = ndata * math.log(max(chisqr, CHISQR_FLOOR * ndata) / ndata)
        return cls(ndata, nvarys, nfree, chisqr, chisqr / max(1, nfree),
                   neg2_log_likelihood + 2 * nvarys, neg2_log_likelihood + math.log(ndata) * nvarys)

    def to_dict(self) -> dict[str, float | int]:
        """The seven statistics by name."""
        return {"ndata": self.ndata, "nvarys": self.nvarys, "nfree": self.nfree, "chisqr": self.chisqr,
                "redchi": self.redchi, "aic": self.aic, "bic": self.bic}
