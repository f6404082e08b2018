"""Which preset is in force: seed for the seed's own Table 1, si for a given table, printed and in JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from mrid import tables
from mrid.cli import main
from mrid.validation import compare_paper, run_scenarios
from mrid.validation.conventions import choose_preset


@pytest.fixture(scope="module")
def fitted_path(tmp_path_factory):
    """A table as `mrid fit` writes one: Table 1's text-order reading, nudged, with fit metadata."""
    t = tables.seed_table("text-order")
    rng = np.random.default_rng(3)
    values = {k: v * (1.0 + 0.01 * rng.standard_normal(v.size)) if k in ("alpha", "c") else v
              for k, v in t.values.items()}
    fitted = tables.ParameterTable("bouc-wen", t.currents, values, kind="rotary", method="pchip",
                                   metadata={"source": "seed_gearbox.h5", "solver": "least_squares"})
    path = tmp_path_factory.mktemp("fit") / "p.json"
    fitted.write(path)
    return path


def run(*args: str):
    res = CliRunner().invoke(main, ["validate", *args])
    assert res.exit_code == 0, res.output
    return res.stdout


def test_choose_preset():
    assert choose_preset(None)[0] == "seed"
    assert choose_preset(tables.seed_table())[0] == "si"
    assert choose_preset(None, "si") == ("si", "given explicitly; the default for the seed's own Table 1 is seed")
    # spelling out the default gives the default's reason, so the output is the same
    assert choose_preset(tables.seed_table(), "si") == choose_preset(tables.seed_table())
    assert choose_preset(None, None)[0] is None
    with pytest.raises(Exception, match="unknown preset 'paper'"):
        choose_preset(None, "paper")


def test_fitted_table_default_equals_preset_si_json(fitted_path):
    default = run(str(fitted_path), "--json")
    explicit = run(str(fitted_path), "--preset", "si", "--json")
    assert default == explicit
    records = json.loads(default)
    assert len(records) == 12
    assert {r["preset"] for r in records} == {"si"}
    assert all("a parameter table is SI" in r["preset_reason"] for r in records)
    assert all(r["conventions"]["pid_units"] == "rad" for r in records)
    # and the API agrees with the CLI (simulate() is SI too)
    direct = run_scenarios(tables.read_table(fitted_path), "all").records()
    assert [r["energy_j"] for r in records] == pytest.approx([r["energy_j"] for r in direct], rel=1e-12)


def test_table_fitted_to_the_bundled_loops_defaults_to_si(tmp_path):
    from mrid.datasets import seed_gearbox_path

    path = tmp_path / "p.json"
    res = CliRunner().invoke(main, ["-q", "fit", str(seed_gearbox_path()), "-o", str(path)])
    assert res.exit_code == 0, res.output
    default = run(str(path), "--scenario", "step", "--json")
    assert default == run(str(path), "--scenario", "step", "--preset", "si", "--json")
    # the bundled loops are Table 1's text-order reading in rad: the same closed loop as Table 1 in SI
    fitted = json.loads(default)
    table1 = run_scenarios(tables.seed_table("text-order"), "step").records()
    assert [r["reach_fraction"] for r in fitted] == pytest.approx([r["reach_fraction"] for r in table1], rel=2e-3)
    assert [r["reached"] for r in fitted] == [False, False, False]


def test_seed_table1_default_equals_preset_seed_json():
    default = run("--scenario", "step", "--json")
    assert default == run("--scenario", "step", "--preset", "seed", "--json")
    records = json.loads(default)
    assert {r["preset"] for r in records} == {"seed"}
    assert "the seed's own Table 1" in records[0]["preset_reason"]


def test_text_output_names_the_preset_and_why(fitted_path):
    out = run(str(fitted_path), "--scenario", "step")
    first = out.splitlines()[0]
    assert first.startswith("preset: si (the default for a given table")
    out = run(str(fitted_path), "--scenario", "step", "--preset", "seed")
    assert out.splitlines()[0] == "preset: seed (given explicitly; the default for a given table is si)"
    out = run("--scenario", "step")
    assert out.splitlines()[0].startswith("preset: seed (the default without a table, for the seed's own Table 1")


def test_compare_paper_grades_claims_only_on_table1(fitted_path):
    out = run(str(fitted_path), "--scenario", "step", "--compare-paper")
    assert "Seed Table 2 vs mrid (preset: si)" in out
    assert "Claims of the seed: not graded" in out and "[holds" not in out and "[fails" not in out
    cmp_fitted = compare_paper(run_scenarios(tables.read_table(fitted_path), "step"))
    assert cmp_fitted.claims == [] and "own gearbox" in cmp_fitted.claims_note
    cmp_seed = compare_paper(run_scenarios(None, "step"))
    assert cmp_seed.preset == "seed" and len(cmp_seed.claims) == 3 and cmp_seed.claims_note == ""


def test_plot_title_names_the_preset(fitted_path, tmp_path):
    from mrid.plotting import plot_scenario

    res = run_scenarios(tables.read_table(fitted_path), "step", record_every=50)
    fig = plot_scenario(res, "step")
    assert fig._suptitle.get_text() == "closed loop (preset: si)"
    run(str(fitted_path), "--scenario", "step", "--plot", str(tmp_path))
    assert (tmp_path / "validate_step.png").stat().st_size > 1000
