"""The local search: scipy.optimize.least_squares called directly, lmfit for another method."""

import math
import subprocess
import sys

import pytest
from synthetic_bouc_wen import make_loops

from mrid.exceptions import FitError
from mrid.fitting import fit_global


@pytest.fixture(scope="module")
def loops():
    recs, _ = make_loops([0.0, 1.0], [40.0, 200.0], [2.0, 6.0], beta=300.0, gamma=400.0, noise=0.02, seed=2)
    return recs


def test_lmfit_method_reaches_the_same_optimum(loops):
    direct = fit_global(loops, "bouc-wen", n_starts=1)
    via_lmfit = fit_global(loops, "bouc-wen", n_starts=1, solver={"method": "leastsq"})
    assert via_lmfit.success and direct.success
    assert math.isclose(via_lmfit.nrmse, direct.nrmse, rel_tol=1e-6)


def test_budget_counts_every_residual_evaluation(loops):
    with pytest.raises(FitError, match=r"did not converge.*number of function evaluations > 3"):
        fit_global(loops, "bouc-wen", n_starts=1, solver={"max_nfev": 3})


def test_a_fit_imports_neither_lmfit_nor_matplotlib(tmp_path):
    code = ("import sys; from mrid.datasets import load_seed_gearbox; from mrid.fitting import fit_global; "
            "fit_global(load_seed_gearbox()); "
            "print(sorted(m for m in ('lmfit', 'matplotlib', 'scipy.stats', 'dask', 'control') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
