"""The numpy run-by-run Bouc-Wen path (n = 2) against the analytic solution and the
stepped numba kernel; and a fit of the quick-start data that imports neither numba
nor pandas (issue 12)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrid.models import BoucWen, bouc_wen
from mrid.models._bouc_wen_kernels import z_path_into
from mrid.models._bouc_wen_runs import monotone_runs, z_path

SEED_CSV = Path(__file__).resolve().parents[2] / "src" / "mrid" / "data" / "seed_gearbox.csv"


def _stepped(x, A, beta, gamma, z0=0.0):
    out = np.empty_like(x)
    z_path_into(out, x, A, beta, gamma, z0)
    return out


def test_one_loading_run_is_the_tanh_solution():
    x = np.linspace(0.0, 0.02, 501)
    A, b = 1.0, 4e4  # beta + gamma
    z = z_path(x, A, 3e4, 1e4, 0.0)
    k = np.sqrt(A * b)
    np.testing.assert_allclose(z, np.tanh(k * x) / k * A, rtol=1e-14, atol=1e-18)


def test_runs_split_at_reversals_and_zero_steps_join_the_run_before():
    x = np.array([0.0, 0.0, 1.0, 2.0, 2.0, 1.0, 1.0, 3.0])
    start, sign = monotone_runs(x)
    assert start.tolist() == [1, 4, 6]
    assert sign.tolist() == [1.0, -1.0, 1.0]
    assert monotone_runs(np.zeros(5))[0].size == 0
    np.testing.assert_array_equal(z_path(np.full(5, 0.3), 1.0, 1e3, 1e3, 0.01), np.full(5, 0.01))


def _battery(seed=1, count=600):
    rng = np.random.default_rng(seed)
    for trial in range(count):
        n = int(rng.integers(2, 2000))
        t = np.linspace(0.0, 1.0, n)
        kind = trial % 4
        if kind == 0:
            x = rng.uniform(0.01, 1) * np.sin(2 * np.pi * rng.uniform(1, 20) * t)
        elif kind == 1:
            x = np.cumsum(rng.normal(size=n)) * rng.uniform(1e-4, 1e-1)
        elif kind == 2:  # a quantised encoder: runs of zero steps
            x = np.round(rng.uniform(0.01, 1) * np.sin(2 * np.pi * rng.uniform(1, 20) * t), 3)
        else:
            x = rng.uniform(0.01, 1) * np.sin(6 * np.pi * t) + 0.01 * rng.normal(size=n)
        A = float(rng.choice([1.0, rng.uniform(0.1, 10.0)]))
        b_load = 10 ** rng.uniform(-2, 6)
        # gamma/(beta + gamma) from beta ~ -gamma (the UTFSM damper) through the tan branch
        ratio = float(rng.choice([rng.uniform(0.05, 0.95), 0.5, 1.0, rng.uniform(1.0, 5.0)]))
        gamma = ratio * b_load
        beta = b_load - gamma
        zmax = np.sqrt(A / b_load)
        z0 = float(rng.uniform(-0.5, 0.5) * zmax) if trial % 3 == 0 else 0.0
        yield x, A, beta, gamma, z0, zmax


def test_agrees_with_the_stepped_kernel_to_rounding():
    worst = 0.0
    for x, A, beta, gamma, z0, zmax in _battery():
        got = z_path(x, A, beta, gamma, z0)
        assert got is not None  # gamma > 0 here: no run diverges
        ref = _stepped(x, A, beta, gamma, z0)
        worst = max(worst, float(np.max(np.abs(got - ref))) / zmax)
    assert worst < 1e-11, worst


def test_gamma_zero_stays_on_the_unstable_fixed_point_like_the_stepped_kernel():
    # saturated z is the fixed point in floating point: both kernels keep it there
    x = 0.2 * np.sin(2 * np.pi * np.linspace(0.0, 3.0, 3001))
    got = z_path(x, 1.0, 1e5, 0.0, 0.0)
    np.testing.assert_allclose(got, _stepped(x, 1.0, 1e5, 0.0, 0.0), rtol=0, atol=1e-13 * np.sqrt(1e-5))


def test_a_diverging_run_is_left_to_the_stepped_kernel():
    # gamma < 0 (outside BoucWen's bounds, so only a direct call gets here): unloading
    # starts beyond the unstable fixed point and z diverges
    x = 0.1 * np.sin(2 * np.pi * np.linspace(0.0, 2.0, 2001))
    assert z_path(x, 1.0, 3e3, -1e3, 0.0) is None
    assert z_path(x, 1.0, 3e3, 1e3, 0.0) is not None


def test_boucwen_torque_uses_the_run_path(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")
    t = np.linspace(0.0, 2.0, 2001)
    x = 0.05 * np.sin(2 * np.pi * t)
    v = np.gradient(x, t)
    m = BoucWen(alpha=500.0, c=0.1, A=1.0, beta=1.3e5, gamma=5.0, f0=0.2)
    expected = 0.1 * v + 500.0 * z_path(x, 1.0, 1.3e5, 5.0, 0.0) + 0.2
    np.testing.assert_array_equal(m.torque(t, x, v), expected)


def test_quick_start_fit_imports_neither_numba_nor_pandas(tmp_path):
    code = (
        "import sys\n"
        "from mrid.cli import main\n"
        f"sys.argv = ['mrid', 'fit', {str(SEED_CSV)!r}, '-o', {str(tmp_path / 'p.json')!r}]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print(sorted(m for m in ('numba', 'pandas', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "p.json").is_file()


@pytest.mark.parametrize("gamma", [5.0, 2e4])
def test_fit_on_the_run_path_recovers_known_parameters(gamma):
    from mrid.fitting import fit_global
    from mrid.loops import LoopRecord, RecordSet

    t = np.linspace(0.0, 4.0, 4001)
    x = 0.1 * np.sin(2 * np.pi * t)
    v = 0.2 * np.pi * np.cos(2 * np.pi * t)
    truth = {"A": 1.0, "beta": 2e3, "gamma": gamma}
    recs = []
    for k, (alpha, c) in enumerate([(40.0, 0.5), (60.0, 0.8)]):
        load = BoucWen(alpha=alpha, c=c, f0=0.0, **truth).torque(t, x, v)
        recs.append(LoopRecord(current=0.5 * k, time=t, displacement=x, load=load, velocity=v,
                               test=f"r{k}", kind="rotary"))
    fit = fit_global(RecordSet(recs), fixed={"f0": 0.0})
    assert fit.values["beta"][0] == pytest.approx(truth["beta"], rel=1e-6)
    assert fit.values["gamma"][0] == pytest.approx(gamma, rel=1e-6)


def test_z_paths_over_many_sets_equals_one_at_a_time():
    from mrid.models._bouc_wen_runs import z_paths

    x = 0.1 * np.sin(2 * np.pi * np.linspace(0.0, 3.0, 901)) + 0.02 * np.sin(2 * np.pi * 7.1 * np.linspace(0, 3, 901))
    b_sum = np.repeat(np.geomspace(1.0, 1e6, 9), 5)
    ratio = np.tile([0.1, 0.5, 0.9, 2.0, 5.0], 9)  # tanh and tan unloading branches
    A = np.where(np.arange(45) % 2, 1.0, 2.5)
    gamma = ratio * b_sum
    beta = b_sum - gamma
    Z = z_paths(x, A, beta, gamma)
    for k in range(45):
        ref = z_path(x, A[k], beta[k], gamma[k], 0.0)
        np.testing.assert_allclose(Z[k], ref, rtol=0, atol=1e-13 * np.sqrt(A[k] / b_sum[k]))
    assert np.isnan(z_paths(x, [1.0], [3e3], [-1e3])[:, 1:]).all()  # diverges: NaN after the first move


def test_design_many_equals_design_and_walls_inadmissible_sets(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")  # the stacked passes are numpy's
    t = np.linspace(0.0, 2.0, 801)
    x = 0.05 * np.sin(2 * np.pi * t)
    v = np.gradient(x, t)
    points = [{"beta": 2e4, "gamma": 5e3}, {"beta": -3e3, "gamma": 4e3},
              {"beta": -5e3, "gamma": 1e3},  # beta + gamma < 0: inadmissible
              {"beta": 2e2, "gamma": 1e2, "n": 1.5}]  # general n: the per-set path
    many = BoucWen.design_many(t, x, v, points)
    assert many[2] is None
    for p, got in zip(points, many, strict=True):
        if got is None:
            continue
        offset, basis = BoucWen.design(t, x, v, **p)
        np.testing.assert_array_equal(got[0], offset)
        np.testing.assert_allclose(got[1], basis, rtol=1e-13, atol=1e-13 * np.abs(basis).max())


def test_problem_costs_at_many_points_equal_cost_point_by_point(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")  # the stacked passes are numpy's
    from mrid.fitting.problem import Layout, VarProProblem, prepare_records
    from mrid.fitting.starts import Coordinates, candidate_starts
    from mrid.loops import read_loops

    prepared, currents = prepare_records(read_loops(SEED_CSV), samples_per_cycle=50)
    layout = Layout.build(BoucWen, currents.size, None, None)
    problem = VarProProblem(layout, prepared)
    coords = Coordinates(layout, problem.theta_slots, prepared, currents)
    thetas = [coords.to_values(u) for u in candidate_starts(coords, prepared)]
    assert len(thetas) > 50
    together = problem.costs(thetas)
    one_by_one = np.array([problem.cost(th) for th in thetas])
    np.testing.assert_allclose(together, one_by_one, rtol=1e-9)
    assert np.argmin(together) == np.argmin(one_by_one)


def test_design_records_equals_design_record_by_record(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")  # the stacked passes are numpy's
    rng = np.random.default_rng(5)
    records, params = [], []
    for _ in range(6):
        t = np.linspace(0.0, 1.0, int(rng.integers(50, 700)))
        x = rng.uniform(0.01, 0.1) * np.sin(2 * np.pi * rng.uniform(1, 4) * t)
        records.append((t, x, np.gradient(x, t)))
        params.append({"A": 1.0, "beta": 2e4, "gamma": 5e3, "n": 2.0})
    params[1] = {"A": 1.0, "beta": -3e3, "gamma": 4e3, "n": 2.0}  # another shape: its own pass
    params[2] = {"A": 1.0, "beta": 2e2, "gamma": 1e2, "n": 1.5}  # general n: one by one
    params[3] = {"A": 1.0, "beta": -5e3, "gamma": 1e3, "n": 2.0}  # inadmissible: None
    records[4] = (records[4][0][:1], records[4][1][:1], records[4][2][:1])  # one sample, no move
    got = BoucWen.design_records(records, params)
    assert got[3] is None
    for (t, x, v), p, g in zip(records, params, got, strict=True):
        if g is None:
            continue
        offset, basis = BoucWen.design(t, x, v, **p)
        np.testing.assert_array_equal(g[0], offset)
        np.testing.assert_array_equal(g[1], basis)
