"""A published model written by hand as a parameter table is scored like for like (issue 23, item 8).

``mrid predict`` scores a table on the windows and processing a fit is scored on: the same
burn-in, the same ends cut by the rig's moving average, the model's output smoothed by the
moving average each record declares.  So a table typed from a paper and mrid's own fit
meet the same samples: here the fit's own values, typed as a minimal JSON table, give the
fit's per-record scores to the last digits.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from mrid import load_utfsm
from mrid.cli import main
from mrid.fitting import fit_global, predict
from mrid.loops import RecordSet, write_loops
from mrid.tables import read_table

TESTS = ("10mm1Hz0A", "10mm1Hz1A", "5mm3Hz0A", "5mm3Hz1A")


@pytest.fixture(scope="module")
def utfsm_part():
    """Four UTFSM tests (two excitations at 0 and 1 A), each declaring the author's moving average."""
    records = load_utfsm()
    return RecordSet([r for r in records if r.test in TESTS], records.metadata)


def _typed_table(fit, path):
    """The fit's values as a user types a paper's table: model, kind, one row per current, SI."""
    rows = [{"current": float(i), **{n: float(v[g]) for n, v in fit.values.items()}}
            for g, i in enumerate(fit.currents)]
    path.write_text(json.dumps({"format": "mrid-parameter-table", "format_version": 1, "model": fit.model,
                                "kind": fit.kind, "interpolation": "linear", "rows": rows}))
    return path


def test_a_typed_table_meets_the_fits_own_samples(utfsm_part, tmp_path):
    assert all(r.metadata.get("moving_average") for r in utfsm_part)  # the rig's filter, declared
    fit = fit_global(utfsm_part, "bouc-wen", per_record="none", n_starts=1)
    table = read_table(_typed_table(fit, tmp_path / "paper.json"))
    scored = predict(table, utfsm_part)
    for own, typed in zip(fit.records, scored.records, strict=True):
        assert typed.test == own.test
        np.testing.assert_array_equal(typed.mask, own.mask)  # the same window
        assert typed.rmse_over_max == pytest.approx(own.rmse_over_max, rel=1e-9)
        assert typed.nrmse == pytest.approx(own.nrmse, rel=1e-9)
    # unfiltered, the same model scores worse: the processing is part of the score
    raw = predict(table, utfsm_part, moving_average=None)
    assert np.mean([r.rmse_over_max for r in raw.records]) > 1.2 * np.mean([r.rmse_over_max for r in scored.records])


def test_a_typed_table_with_laws_in_current(utfsm_part, tmp_path):
    fit = fit_global(utfsm_part, "bouc-wen", per_record="none", n_starts=1)
    paper = json.loads(_typed_table(fit, tmp_path / "p.json").read_text())
    # alpha as a straight line in current through the two fitted values: exact at both rows
    a0, a1 = fit.values["alpha"]
    paper["laws"] = {"alpha": {"form": "linear", "coefficients": {"I0": a0, "I1": a1 - a0}}}
    (tmp_path / "law.json").write_text(json.dumps(paper))
    loops = tmp_path / "loops.h5"
    write_loops(utfsm_part, loops)
    res = CliRunner().invoke(main, ["-q", "predict", str(tmp_path / "law.json"), str(loops), "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["test"]: r for r in json.loads(res.output)}
    for own in fit.records:
        assert rows[own.test]["rmse_over_max"] == pytest.approx(own.rmse_over_max, rel=1e-6)
