"""The real UTFSM MR damper (force [N], displacement [m]): the test that matters.

The thesis that recorded these tests reached a mean RMSE/max|F| of about 0.10 with a
Spencer-type model fitted to all tests at once (datasets/mr_damper_utfsm/README.md).
"""

import numpy as np
import pytest

from mrid.datasets import load_utfsm
from mrid.envelope import EnvelopeWarning
from mrid.fitting import fit_global, predict


@pytest.fixture(scope="module")
def utfsm():
    return load_utfsm()


def _mean_rmse_over_max(result):
    return float(np.mean([r.rmse_over_max for r in result.records]))


def test_bouc_wen_fits_all_thirty_tests(utfsm):
    res = fit_global(utfsm)
    assert res.kind == "linear" and res.currents.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert len(res.records) == 30
    # with the author's moving average applied to the model too (the records declare it): about
    # 0.075; the seed's model driven without it could not follow the rounded corners (0.11)
    assert res.options["moving_average"] == "auto" and _mean_rmse_over_max(res) < 0.085
    assert max(r.nrmse for r in res.records) < 0.11
    # damping grows with current, as an MR damper's must
    assert np.all(np.diff(res.values["alpha"]) > 0) and np.all(np.diff(res.values["c"]) > 0)


def test_spencer_beats_the_thesis_on_held_out_tests(utfsm):
    """Fit Spencer on three excitations at 0 and 1 A, score it on two it has not seen."""
    ends = [r for r in utfsm if r.current in (0.0, 1.0)]
    train = utfsm.select(tests=[r.test for r in ends if r.test.startswith(("10mm1Hz", "5mm3Hz", "25mm0x25Hz"))])
    held = utfsm.select(tests=[r.test for r in ends if r.test.startswith(("2mm5Hz", "25mm0x5Hz"))])
    res = fit_global(train, "spencer", samples_per_cycle=100, n_starts=1)
    bw = fit_global(train, "bouc-wen", samples_per_cycle=100)
    assert _mean_rmse_over_max(res) < _mean_rmse_over_max(bw) < 0.08  # Spencer's extra dashpot helps
    with pytest.warns(EnvelopeWarning) as caught:  # 5 Hz was never fitted: one warning per such record
        scored = predict(res.table(method="linear"), held)
    assert [str(w.message).split(":")[0] for w in caught] == ["record '2mm5Hz0A' at 0 A", "record '2mm5Hz1A' at 1 A"]
    assert scored.in_envelope == [True, True, False, False]  # 25mm0x5Hz inside, 2mm5Hz outside
    held_out = float(np.mean([r.rmse_over_max for r in scored.records]))
    # the same fit with the model's output left unfiltered predicts the unseen tests worse (0.062 against 0.083)
    plain = fit_global(train, "spencer", samples_per_cycle=100, n_starts=1, moving_average=None)
    with pytest.warns(EnvelopeWarning):
        unfiltered = predict(plain.table(method="linear"), held, moving_average=None)
    assert held_out < 0.07 < 0.075 < float(np.mean([r.rmse_over_max for r in unfiltered.records]))


def test_default_spencer_beats_the_thesis_on_its_unseen_126_mm_s_tests(utfsm):
    """The thesis' test set (5 mm @ 4 Hz, 10 mm @ 2 Hz, never fitted): RMSE/max|F| 0.072 and 0.081."""
    from mrid.datasets import load_utfsm_fast

    fast = load_utfsm_fast()
    assert len(fast) == 10 and all(r.metadata["moving_average"] in ("0.025s", "0.05s") for r in fast)
    fit = fit_global(utfsm, "spencer", samples_per_cycle=100, n_starts=1)  # the default form, as CV ran it
    with pytest.warns(EnvelopeWarning):  # 1.3x the fastest fitted velocity
        scored = predict(fit.table(), fast)
    assert not any(scored.in_envelope)
    mean = {t: float(np.mean([r.rmse_over_max for r in scored.records if r.test.startswith(t)]))
            for t in ("10mm2Hz", "5mm4Hz")}
    assert mean["10mm2Hz"] < 0.072 and mean["5mm4Hz"] < 0.081  # measured 0.0555 and 0.0691
