"""A fit with more freedom never ends above its own special case (issue 23, item 5).

Dahl's sigma per current contains sigma shared.  On a damper whose Dahl variable
saturates within 50 um (sigma = 20 000 1/m), the per-current fit started at the
model's default sigma (100 1/m) at every current, with no grid over it: it ended at
17 % NRMSE against the shared fit's 0.96 %, and ``n_starts=10`` changed nothing.
"""

import numpy as np
import pytest
from click.testing import CliRunner

import mrid.fitting.fit as fit_module
from mrid.cli import main
from mrid.exceptions import InputError
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet, write_loops
from mrid.models import Dahl

SIGMA = 2e4  # [1/m]: the Dahl variable saturates within 1/sigma = 50 um
CURRENTS = (0.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def stiff_dahl():
    """Dahl loops (N, m) at three currents and three sine excitations, 1 % noise."""
    rng = np.random.default_rng(1)
    records = []
    for g, current in enumerate(CURRENTS):
        for letter, (amp, freq) in zip("abc", ((0.005, 2.0), (0.01, 1.0), (0.002, 4.0)), strict=True):
            t = np.arange(0.0, 4.0 / freq, 1.0 / 500.0)
            w = 2 * np.pi * freq
            x, v = amp * np.sin(w * t), amp * w * np.cos(w * t)
            f = Dahl(k=2000.0, c=600.0 + 900.0 * current, f_d=250.0 + 700.0 * current, f0=0.0,
                     sigma=SIGMA).torque(t, x, velocity=v)
            f = f + rng.normal(0.0, 0.01 * np.ptp(f), f.size)
            records.append(LoopRecord(t, x, f, current, velocity=v, test=f"{letter}{g}", kind="linear",
                                      frequency=freq))
    return RecordSet(records)


@pytest.fixture(scope="module")
def shared_fit(stiff_dahl):
    return fit_global(stiff_dahl, "dahl")


def test_sigma_per_current_never_ends_above_sigma_shared(stiff_dahl, shared_fit):
    per_current = fit_global(stiff_dahl, "dahl", per_current=["sigma"])
    assert shared_fit.nrmse < 0.0097  # the noise
    assert per_current.nrmse <= shared_fit.nrmse * (1 + 1e-9)  # it was 0.17 before nested starts
    np.testing.assert_allclose(per_current.values["sigma"], SIGMA, rtol=0.01)


def test_a_law_on_a_shared_parameter_starts_from_it_shared(stiff_dahl, shared_fit):
    lawed = fit_global(stiff_dahl, "dahl", laws={"sigma": "linear"})
    assert lawed.nrmse <= shared_fit.nrmse * (1 + 1e-9)
    coefs = lawed.laws["sigma"]["coefficients"]
    assert coefs["sigma_I0"] == pytest.approx(SIGMA, rel=0.02) and abs(coefs["sigma_I1"]) < 0.02 * SIGMA


def test_per_current_starts_cross_decades_at_every_current(stiff_dahl):
    from mrid.fitting.problem import Layout, prepare_records
    from mrid.fitting.starts import Coordinates, candidate_starts

    prepared, currents = prepare_records(stiff_dahl)
    layout = Layout.build(Dahl, currents.size, None, None, per_current=["sigma"])
    coords = Coordinates(layout, layout.theta_slots(), prepared, currents)
    grid = candidate_starts(coords, prepared)
    assert len(grid) == 5  # the decades of sigma, the same at every current
    assert all(np.ptp(u) == 0 for u in grid) and len({float(u[0]) for u in grid}) == 5


def test_a_fit_that_would_end_above_keeps_the_special_case_and_warns(stiff_dahl, shared_fit, monkeypatch):
    real = fit_module._multi_start

    def lost(sketch, coords, grid, n_starts, solver, currents, model, say, rtol=1e-6, also=()):
        if not also:
            return real(sketch, coords, grid, n_starts, solver, currents, model, say, rtol)
        # the per-current fit's searches end at the default start, above the shared optimum
        res, u = fit_module._local_fit(sketch, coords, grid[0], {**solver, "max_nfev": 3})
        return sketch.cost(coords.to_values(u)), u, res, []

    monkeypatch.setattr(fit_module, "_multi_start", lost)
    fit = fit_global(stiff_dahl, "dahl", per_current=["sigma"], n_starts=1)
    assert fit.nrmse == pytest.approx(shared_fit.nrmse, rel=1e-6)
    assert any("the search ended above the fit with sigma shared across currents" in w for w in fit.warnings)


def test_a_start_is_given_by_name(stiff_dahl):
    fit = fit_global(stiff_dahl, "dahl", starts={"sigma": SIGMA}, n_starts=1)
    assert fit.values["sigma"][0] == pytest.approx(SIGMA, rel=0.01)
    assert fit.attempts[0]["start"]["sigma"] == SIGMA
    with pytest.raises(InputError, match="start: 'c' is solved by linear least squares"):
        fit_global(stiff_dahl, "dahl", starts={"c": 1.0})
    with pytest.raises(InputError, match="start: 'sigmaa' is not a parameter of model 'dahl'"):
        fit_global(stiff_dahl, "dahl", starts={"sigmaa": 1.0})


def test_cli_start_and_starts(stiff_dahl, tmp_path):
    loops = tmp_path / "dahl.h5"
    write_loops(stiff_dahl, loops)
    runner = CliRunner()
    res = runner.invoke(main, ["-q", "fit", str(loops), "--model", "dahl", "--start", "sigma=2e4", "--json"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(main, ["-q", "fit", str(loops), "--model", "dahl", "--start", "sigma"])
    assert res.exit_code == 2 and "mrid: error:" in res.output and "--start" in res.output
    res = runner.invoke(main, ["-q", "fit", str(loops), "--model", "dahl", "--start", "k=1"])
    assert res.exit_code == 2 and "start: 'k' is solved by linear least squares" in res.output


def test_more_starts_than_given_add_the_models_grid(stiff_dahl):
    # one start given, at a poor sigma: with one search the fit keeps to it; asking for more
    # searches than starts were given adds the model's grid (the decades of sigma)
    given = fit_global(stiff_dahl, "dahl", starts={"sigma": 50.0}, n_starts=1)
    more = fit_global(stiff_dahl, "dahl", starts={"sigma": 50.0}, n_starts=3)
    assert given.nrmse > 0.1  # sigma = 50 1/m: a local optimum far from 20 000
    assert more.nrmse < 0.0097 and more.values["sigma"][0] == pytest.approx(SIGMA, rel=0.01)
