"""Load offset f0, ties and laws in current inside the fit (issue 11, items 1 and 2)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from synthetic_bouc_wen import make_loops, seed_truth_dict

from mrid.cli import main
from mrid.envelope import EnvelopeWarning
from mrid.exceptions import ExtrapolationError, InputError
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet
from mrid.models import BoucWen
from mrid.models._bouc_wen_kernels import z_path
from mrid.tables import read_table

# a linear MR damper (N, m): yield displacement 1 mm, yield force 300 + 1200*I N, preload 150 N
BETA = GAMMA = 5e5  # [m^-2]: beta + gamma = 1e6, yield displacement 1 mm
PRELOAD = 150.0  # [N]


def _alpha(i):
    return 3e5 + 1.2e6 * np.asarray(i)  # [N/m]


def _c(i):
    return 800.0 + 1500.0 * np.asarray(i)  # [N*s/m]


def _damper_force(t, x, v, current):
    """Exact force of the damper along (t, x): z on a 20x finer linear path (independent of the fit)."""
    tf = np.linspace(t[0], t[-1], 20 * (t.size - 1) + 1)
    z = np.interp(t, tf, z_path(np.interp(tf, t, x), 1.0, BETA, GAMMA, 0.0))
    return _c(current) * v + _alpha(current) * z + PRELOAD


def _sine(amplitude, frequency, cycles=4.0, fs=1000.0):
    t = np.arange(0.0, cycles / frequency, 1.0 / fs)
    w = 2 * np.pi * frequency
    return t, amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)


def _write_rig_csv(path, currents, noise=0.01, seed=5):
    """Loops as a rig's logger writes them: mm, kN, a current column, one test per current."""
    rng = np.random.default_rng(seed)
    rows = ["Time [s],Current [A],Position [mm],Velocity [mm/s],Force [kN],Test"]
    for k, i in enumerate(currents):
        t, x, v = _sine(0.01, 1.0)
        f = _damper_force(t, x, v, i)
        f = f + rng.normal(0.0, noise * np.max(np.abs(f)), f.size)
        rows += [f"{a:.4f},{i:g},{b * 1e3:.6f},{c * 1e3:.5f},{d * 1e-3:.7f},T{k}"
                 for a, b, c, d in zip(t, x, v, f, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.fixture(scope="module")
def damper(tmp_path_factory):
    folder = tmp_path_factory.mktemp("preload")
    loops = _write_rig_csv(folder / "damper.csv", [0.0, 0.25, 0.5, 1.0])
    table = folder / "table.json"
    res = CliRunner().invoke(main, ["fit", str(loops), "--kind", "linear", "-o", str(table), "--json"])
    assert res.exit_code == 0, res.output
    return loops, read_table(table), json.loads(res.output)


def _rmse_over_max(pred, truth):
    return float(np.sqrt(np.mean((pred - truth) ** 2)) / np.max(np.abs(truth)))


def test_default_fit_recovers_the_preload(damper):
    _, table, summary = damper
    f0 = summary["parameters"]["f0"]
    assert f0["value"][0] == pytest.approx(PRELOAD, rel=0.02)
    assert summary["units"]["f0"] == "N"
    assert not [w for w in summary["warnings"] if "systematic" in w], summary["warnings"]


def test_preloaded_damper_predicts_an_unseen_current_faster_and_on_a_random_path(damper):
    _, table, _ = damper
    model = table.model(0.75)  # not fitted: 0, 0.25, 0.5, 1 A
    t, x, v = _sine(0.01, 2.5)  # 2.5x the fitted peak velocity
    truth = _damper_force(t, x, v, 0.75)
    first = t.size // 4  # past the first reversal (z starts at 0 in both)
    with pytest.warns(EnvelopeWarning, match=r"at 0.75 A: .*peak velocity .*\(2.50 x the fitted"):
        predicted = model.force(t, x, v)  # beyond the fitted speed: said, and still accurate here
    assert _rmse_over_max(predicted[first:], truth[first:]) < 0.01
    rng = np.random.default_rng(11)  # a random displacement path: smoothed random walk, 8 mm peak
    t = np.arange(0.0, 6.0, 1e-3)
    x = np.convolve(rng.normal(size=t.size), np.hanning(301), mode="same")
    x = 0.008 * x / np.max(np.abs(x))
    v = np.gradient(x, t)
    truth = _damper_force(t, x, v, 0.75)
    first = 1000
    with pytest.warns(EnvelopeWarning, match=r"\(1.29 x the fitted"):  # its fastest stretch is beyond too
        predicted = model.force(t, x, v)
    assert _rmse_over_max(predicted[first:], truth[first:]) < 0.01


def test_fixing_f0_at_zero_is_the_seed_equation_and_warns_of_the_bias(damper):
    loops, _, _ = damper
    res = CliRunner().invoke(main, ["fit", str(loops), "--kind", "linear", "--fix", "f0=0"])
    assert res.exit_code == 0, res.output
    warnings = res.output.split("[[Warnings]]", 1)[1]
    assert "systematic residual" in warnings
    assert "the model misses an offset (f0 is fixed at 0; free it)" in warnings


def test_offset_recovered_on_rotary_loops_and_absent_from_the_seed_table():
    from mrid.tables import seed_table

    t = seed_truth_dict()
    recs, _ = make_loops(t["currents"][::2], t["alpha"][::2], t["c"][::2], A=t["A"], beta=t["beta"],
                         gamma=t["gamma"], noise=0.005, seed=3)
    shifted = RecordSet([LoopRecord(r.time, r.displacement, r.load - 0.4, r.current, test=r.test,
                                    frequency=r.frequency) for r in recs])
    res = fit_global(shifted)
    assert res.values["f0"][0] == pytest.approx(-0.4, abs=0.01)
    assert res.units["f0"] == "N*m"
    assert np.all(seed_table().values["f0"] == 0.0)


def test_per_current_offset(tmp_path):
    t = seed_truth_dict()
    recs, _ = make_loops(t["currents"][::3], t["alpha"][::3], t["c"][::3], A=t["A"], beta=t["beta"],
                         gamma=t["gamma"], noise=0.0)
    offsets = np.array([0.1, 0.3, -0.2])
    shifted = RecordSet([LoopRecord(r.time, r.displacement, r.load + f, r.current, test=r.test,
                                    frequency=r.frequency) for r, f in zip(recs, offsets, strict=True)])
    shared = fit_global(shifted)
    assert any("the offset differs between records (f0 is shared; --per-record f0 fits a zero per record" in w
               for w in shared.warnings)
    free = fit_global(shifted, per_current=["f0"])
    np.testing.assert_allclose(free.values["f0"], offsets, atol=1e-6)


def test_old_tables_without_an_offset_column_read_as_f0_zero(tmp_path):
    from mrid.tables import seed_table

    d = seed_table().to_dict()
    for row in d["rows"]:
        del row["f0"]
    path = tmp_path / "release1.json"
    path.write_text(json.dumps(d))
    assert np.all(read_table(path).values["f0"] == 0.0)


def test_spencer_declares_its_own_offset():
    from mrid.models import Spencer

    assert Spencer.load_offset == "x0" and "f0" not in Spencer.parameter_names()
    assert BoucWen.load_offset == "f0"


# ---- ties and laws ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def law_data():
    currents = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    alpha = 500.0 + 300.0 * currents + 100.0 * currents**2  # poly2
    c = 0.1 + 0.2 * currents  # linear
    recs, _ = make_loops(currents, alpha, c, beta=3000.0, gamma=3000.0, noise=0.0)  # gamma = beta
    return recs


def test_tie_and_laws_recovered_exactly(law_data, tmp_path):
    res = fit_global(law_data, constraints={"gamma": "beta"}, laws={"alpha": "poly2", "c": "linear"})
    assert res.values["beta"][0] == pytest.approx(3000.0, rel=1e-7)
    np.testing.assert_array_equal(res.values["gamma"], res.values["beta"])
    coefs = res.laws["alpha"]["coefficients"]
    np.testing.assert_allclose([coefs["alpha_I0"], coefs["alpha_I1"], coefs["alpha_I2"]], [500, 300, 100],
                               rtol=1e-7)
    np.testing.assert_allclose(list(res.laws["c"]["coefficients"].values()), [0.1, 0.2], rtol=1e-6)
    assert np.all(np.isfinite(list(res.laws["alpha"]["stderr"].values())))
    assert "alpha_I2" in res.labels  # the coefficients carry the correlations
    assert res.coefficient_units["alpha_I2"] == "N*m/rad/A^2"
    assert "[[Current law]] alpha = alpha_I0 + alpha_I1*I + alpha_I2*I^2" in res.report()
    assert "(tied: gamma = beta)" in res.report()
    table = res.table()
    for suffix in ("json", "csv", "h5"):
        back = read_table(table.write(tmp_path / f"t.{suffix}"))
        assert back.at(0.6)["alpha"] == pytest.approx(500 + 180 + 36, rel=1e-7)  # the law, not pchip
        with pytest.raises(ExtrapolationError, match="outside the table's range"):
            back.at(1.2)
        assert back.at(1.2, out_of_range="extrapolate")["alpha"] == pytest.approx(500 + 360 + 144, rel=1e-7)


def test_saturating_law_on_a_linear_parameter_searches_only_its_rate():
    currents = np.array([0.0, 0.2, 0.4, 0.7, 1.0])
    alpha = 300.0 + 600.0 * (1.0 - np.exp(-currents / 0.3))
    recs, _ = make_loops(currents, alpha, 0.1 + 0 * currents, beta=3000.0, gamma=1000.0, noise=0.0)
    res = fit_global(recs, laws={"alpha": "exp"})
    assert [s[0] for s in res.slots if s[0].startswith("alpha")][0] == "alpha_Is"  # searched first
    coefs = res.laws["alpha"]["coefficients"]
    np.testing.assert_allclose([coefs["alpha_p0"], coefs["alpha_p1"], coefs["alpha_Is"]], [300, 600, 0.3],
                               rtol=1e-6)


def test_cli_constrain_and_law(law_data, tmp_path):
    from mrid.loops import write_loops

    path = tmp_path / "loops.csv"
    write_loops(law_data, path)
    res = CliRunner().invoke(main, ["fit", str(path), "--constrain", "gamma=beta", "--law",
                                    "alpha=poly2,c=linear", "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["constraints"] == {"gamma": "beta"} and s["laws"]["alpha"]["form"] == "poly2"
    assert s["coefficient_units"]["alpha_I1"] == "N*m/rad/A"


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"constraints": {"alpha": "beta"}}, "'alpha' is solved by linear least squares"),
    ({"constraints": {"gamma": "alpha*2"}}, "'alpha' is not a free nonlinear parameter"),
    ({"constraints": {"gamma": "2*(beta"}}, "not a valid expression"),
    ({"laws": {"alpha": "cubic"}}, "unknown law 'cubic'"),
    ({"laws": {"A": "linear"}}, "'A' is fixed"),
    ({"laws": {"alpha": "poly3"}, "per_current": ["nope"]}, "'nope' is not a parameter"),
])
def test_bad_ties_and_laws_are_named(law_data, kwargs, match):
    with pytest.raises(InputError, match=match):
        fit_global(law_data, **kwargs)


def test_cli_bad_constraint_is_one_line(law_data, tmp_path):
    from mrid.loops import write_loops

    path = tmp_path / "loops.csv"
    write_loops(law_data, path)
    res = CliRunner().invoke(main, ["fit", str(path), "--constrain", "gamma"])
    assert res.exit_code == 2 and "is not NAME=EXPRESSION" in res.output


def test_report_lists_the_offset_warning_at_the_top(damper, tmp_path):
    loops, _, _ = damper
    out = tmp_path / "report.html"
    res = CliRunner().invoke(main, ["report", str(loops), "--kind", "linear", "--fix", "f0=0", "-o", str(out)])
    assert res.exit_code == 0, res.output
    html = out.read_text(encoding="utf-8")
    top = html.index("warning(s) about the fit")
    assert html.index('<section id="overview">') < top < html.index('<section id="summary">')  # at the top
    assert "systematic residual" in html[top:top + 2000]


def test_saturating_law_on_a_nonlinear_parameter_recovered_exactly():
    currents = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    recs = []
    for k, i in enumerate(currents):  # gamma(I) = 1000 + 2000*(1 - exp(-I/0.4)), beta shared
        gamma = 1000.0 + 2000.0 * (1.0 - np.exp(-i / 0.4))
        (r,), _ = make_loops([i], [500.0 + 300.0 * i], [0.1 + 0.2 * i], beta=3000.0, gamma=gamma, noise=0.0)
        recs.append(LoopRecord(r.time, r.displacement, r.load, r.current, test=f"T{k}", frequency=r.frequency))
    res = fit_global(RecordSet(recs), laws={"gamma": "exp"})
    coefs = res.laws["gamma"]["coefficients"]
    np.testing.assert_allclose([coefs["gamma_p0"], coefs["gamma_p1"], coefs["gamma_Is"]], [1000, 2000, 0.4],
                               rtol=1e-6)
    assert res.values["beta"][0] == pytest.approx(3000.0, rel=1e-7)
    assert res.warnings == ()


def test_model_defaults_apply_where_they_can_and_yield_to_the_user(law_data, monkeypatch):
    """A model's default ties and laws apply to a plain fit, are dropped where they cannot
    (a fixed parameter, too few currents for the law) and give way to given ones."""
    monkeypatch.setattr(BoucWen, "default_constraints", {"gamma": "beta"})
    monkeypatch.setattr(BoucWen, "default_laws", {"alpha": "poly2"})
    plain = fit_global(law_data)
    assert plain.options["constraints"] == {"gamma": "beta"} and plain.options["laws"] == {"alpha": "poly2"}
    np.testing.assert_allclose(list(plain.laws["alpha"]["coefficients"].values()), [500, 300, 100], rtol=1e-6)
    two = fit_global(RecordSet([r for r in law_data if r.current in (0.0, 1.0)]))
    assert two.options["laws"] == {} and two.options["constraints"] == {"gamma": "beta"}
    held = fit_global(law_data, fixed={"gamma": 3000.0})
    assert held.options["constraints"] == {} and held.values["beta"][0] == pytest.approx(3000.0, rel=1e-6)
    none = fit_global(law_data, constraints={}, laws={})
    assert none.options["constraints"] == {} and none.options["laws"] == {}
