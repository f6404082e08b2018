"""Figures: every function returns a figure (or saves one atomically), every axis names its unit."""

from __future__ import annotations

import re
import subprocess
import sys

import matplotlib
import numpy as np
import pytest

import mrid
from mrid import plotting

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture(scope="module")
def seed():
    rs = mrid.load_seed_gearbox()
    return rs, mrid.damping_table(rs), mrid.fit_global(rs)


@pytest.fixture(scope="module")
def scenarios(seed):
    from mrid.validation import run_scenarios

    # the seed preset reads the rad-fitted table's displacement in deg: beyond its fitted envelope
    with pytest.warns(mrid.EnvelopeWarning):
        return run_scenarios(seed[2].table(), ["step", "disturbance"], preset="seed", record_every=20)


def _check_units(fig):
    visible = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    assert visible
    for ax in visible:
        for label in (ax.get_ylabel(), ax.get_xlabel()):
            if label:
                assert UNIT.search(label), f"axis label without a unit: {label!r}"
        assert ax.get_ylabel(), "every panel has a y label"
    plt.close(fig)


def test_import_mrid_does_not_import_matplotlib():
    code = "import mrid, mrid.plotting, mrid.report, sys; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name", ["plot_fit", "plot_velocity_loops", "plot_parameters", "plot_residuals"])
def test_fit_figures_return_a_labelled_figure(seed, name):
    fig = getattr(plotting, name)(seed[2])
    assert isinstance(fig, matplotlib.figure.Figure)
    _check_units(fig)


def test_damping_figure_has_loops_edc_and_ceq(seed):
    fig = plotting.plot_damping(seed[1])
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert "torque [N*m]" in ylabels and "EDC [J]" in ylabels and "C_eq [N*m*s/rad]" in ylabels
    # the C_eq panel carries error bars at every current
    ceq_ax = next(ax for ax in fig.axes if ax.get_ylabel().startswith("C_eq"))
    assert len(ceq_ax.lines[0].get_xdata()) == 7
    _check_units(fig)


def test_parameters_draw_the_law_through_the_points(seed):
    table = seed[2].table()
    fig = plotting.plot_parameters(table, names=["alpha"])
    ax = fig.axes[0]
    law = ax.lines[0]
    x, y = law.get_xdata(), law.get_ydata()
    np.testing.assert_allclose(np.interp(table.currents, x, y), table.values["alpha"], rtol=1e-3)
    assert ax.get_ylabel() == "alpha [N*m/rad]"
    _check_units(fig)


def test_velocity_loops_of_raw_linear_records():
    rs = mrid.load_utfsm().select(tests=["10mm1Hz0A"])
    fig = plotting.plot_velocity_loops(rs)
    assert fig.axes[0].get_xlabel() == "velocity [m/s]"
    assert fig.axes[0].get_ylabel() == "force [N]"
    _check_units(fig)


def test_closed_loop_figure(scenarios):
    fig = plotting.plot_closed_loop(scenarios)
    assert sum(ax.get_visible() for ax in fig.axes) == 4
    assert {ax.get_ylabel() for ax in fig.axes} == {"arm position [deg]", "coil current [A]"}
    _check_units(fig)


@pytest.mark.parametrize("suffix", [".png", ".svg", ".pdf"])
def test_saving_is_atomic_and_closes(tmp_path, seed, suffix):
    before = len(plt.get_fignums())
    target = tmp_path / f"params{suffix}"
    assert plotting.plot_parameters(seed[2], target) is None
    assert target.stat().st_size > 1000
    assert [p.name for p in tmp_path.iterdir()] == [target.name]  # no temporary left
    assert len(plt.get_fignums()) == before


def test_cli_fit_figures_and_predict_plot(tmp_path, seed):
    from click.testing import CliRunner

    from mrid.cli import main
    from mrid.datasets import seed_gearbox_path

    runner = CliRunner()
    res = runner.invoke(main, ["-q", "fit", str(seed_gearbox_path()), "--figures", str(tmp_path / "figs"),
                               "-o", str(tmp_path / "p.json")])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "fit_loops.png", "fit_parameters.png", "fit_residuals.png", "fit_velocity_loops.png"]
    res = runner.invoke(main, ["predict", str(tmp_path / "p.json"), str(seed_gearbox_path()),
                               "--plot", str(tmp_path / "pred.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "pred.png").read_bytes()[:4] == b"\x89PNG"
    res = runner.invoke(main, ["predict", str(tmp_path / "p.json"), str(seed_gearbox_path()),
                               "--plot", str(tmp_path / "pred.txt")])
    assert res.exit_code == 2 and "must end in" in res.output
