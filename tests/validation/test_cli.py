"""`mrid validate` through click's CliRunner."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from mrid import tables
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


def test_params_file_and_range_error(tmp_path):
    path = tmp_path / "gearbox.csv"
    tables.seed_table("swapped").write(path)
    res = CliRunner().invoke(main, ["validate", str(path), "--scenario", "step", "--json"])
    assert res.exit_code == 0, res.output
    from_file = json.loads(res.output)
    # a table file is SI: validated under the si preset by default
    from mrid.validation import run_scenarios

    direct = run_scenarios(tables.seed_table("swapped"), "step", preset="si").records()
    assert all(r["conventions"]["gearbox_units"] == "rad" for r in direct)
    assert all(r["preset"] == "si" for r in from_file)
    expected = [r["energy_j"] for r in direct]
    assert [r["energy_j"] for r in from_file] == pytest.approx(expected, rel=1e-9)
    # --preset seed on a table: the seed's controller conventions, the table still in rad
    res = CliRunner().invoke(main, ["validate", str(path), "--scenario", "step", "--json", "--preset", "seed"])
    seeded = json.loads(res.output)
    direct = run_scenarios(tables.seed_table("swapped"), "step", preset="seed").records()
    assert all(r["conventions"]["gearbox_units"] == "rad" and r["preset"] == "seed" for r in seeded)
    assert [r["overshoot_deg"] for r in seeded] == pytest.approx([r["overshoot_deg"] for r in direct], rel=1e-9)
    # a table measured only up to 0.5 A does not cover the 1 A of VD/IVD
    t = tables.seed_table("swapped")
    small = tables.ParameterTable("bouc-wen", t.currents[:4],
                                  {k: v[:4] for k, v in t.values.items()}, kind="rotary")
    small_path = tmp_path / "small.csv"
    small.write(small_path)
    res = CliRunner().invoke(main, ["validate", str(small_path), "--scenario", "step"])
    assert res.exit_code == 2
    assert "outside the table's range" in res.output
    res = CliRunner().invoke(main, ["validate", str(small_path), "--scenario", "step", "--clamp"])
    assert res.exit_code == 0, res.output


def test_linear_table_is_refused_naming_the_file(tmp_path):
    t = tables.seed_table("swapped")
    path = tmp_path / "damper.json"
    tables.ParameterTable("bouc-wen", t.currents, t.values, kind="linear").write(path)
    res = CliRunner().invoke(main, ["validate", str(path), "--scenario", "step"])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert line.startswith(f"mrid: error: {path}: the seed's arm needs a rotary gearbox") and "\n" not in line
    assert res.stdout == ""
