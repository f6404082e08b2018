"""`mrid validate` through click's CliRunner."""

from __future__ import annotations

import json

from click.testing import CliRunner

from mrid.cli import main


def test_json_records():
    res = CliRunner().invoke(main, ["validate", "--scenario", "step", "--json"])
    assert res.exit_code == 0, res.output
    records = json.loads(res.output)
    assert [r["mode"] for r in records] == ["PID", "PID+VD", "PID+IVD"]
    for r in records:
        assert {"scenario", "mode", "overshoot_deg", "settling_s", "energy_j"} <= set(r)
        assert r["scenario"] == "step"


def test_compare_paper_all():
    res = CliRunner().invoke(main, ["validate", "--scenario", "all", "--compare-paper"])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "Seed Table 2 vs mrid (preset: seed)" in out
    for scen in ("step", "pick-and-place", "stair", "disturbance"):
        assert scen in out
    assert "4.581" in out and "0.663" in out and "2.145" in out
    assert "reduction" in out and "Claims of the seed" in out


def test_compare_paper_json_has_paper_values():
    res = CliRunner().invoke(main, ["validate", "--scenario", "stair", "--json", "--compare-paper"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output)[0]
    assert rec["paper_overshoot_deg"] == 9.64 and rec["paper_settling_s"] == 1.392


def test_unknown_scenario_and_preset_exit_2():
    res = CliRunner().invoke(main, ["validate", "--scenario", "zigzag"])
    assert res.exit_code == 2
    res = CliRunner().invoke(main, ["validate", "--preset", "paper"])
    assert res.exit_code == 2


def test_missing_params_file_exit_2(tmp_path):
    res = CliRunner().invoke(main, ["validate", str(tmp_path / "nope.csv")])
    assert res.exit_code == 2


def test_plot_dir(tmp_path):
    res = CliRunner().invoke(main, ["validate", "--scenario", "step", "--plot", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "validate_step.png").stat().st_size > 1000
