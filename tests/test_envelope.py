"""Operating envelope: stored with the table (exact round trips, old files), flags inside and outside."""

import json
import math
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from mrid.cli import main
from mrid.envelope import ENVELOPE_COLUMNS, EnvelopeWarning, envelope_at, envelope_excess, envelope_from_records
from mrid.exceptions import TableError
from mrid.fitting import fit_global, predict
from mrid.loops import LoopRecord, RecordSet, write_loops
from mrid.models import get_model
from mrid.tables import ParameterTable, read_table

DAMPER = {"alpha": (2.0e5, 1.2e6), "c": (1500.0, 9000.0)}  # N/m, N*s/m at 0 and 1 A


def _sine(amplitude, frequency, current, cycles=4.0, fs=2000.0, test=None, noise=0.01, seed=0):
    """A linear damper's force under a sine stroke [m, Hz], made with the Bouc-Wen model (1 % noise)."""
    t = np.arange(0.0, cycles / frequency, 1.0 / fs)
    x = amplitude * np.sin(2 * np.pi * frequency * t)
    v = amplitude * 2 * np.pi * frequency * np.cos(2 * np.pi * frequency * t)
    k = current
    params = {"alpha": DAMPER["alpha"][0] + k * (DAMPER["alpha"][1] - DAMPER["alpha"][0]),
              "c": DAMPER["c"][0] + k * (DAMPER["c"][1] - DAMPER["c"][0]), "beta": 3e5, "gamma": 3e5}
    f = np.asarray(get_model("bouc-wen")(**params).torque(t, x, velocity=v))
    f = f + np.random.default_rng(seed).normal(0, noise * np.abs(f).max(), f.size)
    return LoopRecord(t, x, f, current, kind="linear", velocity=v, test=test or f"{amplitude * 1e3:g}mm{current:g}A",
                      frequency=frequency)


@pytest.fixture(scope="module")
def fitted():
    records = RecordSet([_sine(a, 1.0, i, seed=s) for s, (a, i) in
                         enumerate([(0.010, 0.0), (0.005, 0.0), (0.010, 1.0), (0.005, 1.0)])])
    return records, fit_global(records, "bouc-wen").table()


def test_table_records_what_the_fit_saw(fitted):
    records, table = fitted
    env = table.envelope
    assert set(env) == set(ENVELOPE_COLUMNS)
    np.testing.assert_allclose(env["envelope_displacement_max"], 0.010, rtol=1e-6)
    np.testing.assert_allclose(env["envelope_displacement_min"], -0.010, rtol=1e-6)
    np.testing.assert_allclose(env["envelope_velocity_peak"], 0.010 * 2 * np.pi, rtol=1e-9)
    np.testing.assert_allclose(env["envelope_frequency_min"], 1.0, rtol=1e-3)
    np.testing.assert_allclose(env["envelope_frequency_max"], 1.0, rtol=1e-3)
    units = table.to_dict()["units"]
    assert units["envelope_displacement_min"] == "m" and units["envelope_velocity_peak"] == "m/s"
    assert units["envelope_frequency_max"] == "Hz"


@pytest.mark.parametrize("suffix", [".json", ".csv", ".h5"])
def test_envelope_round_trips_exactly(fitted, tmp_path, suffix):
    _, table = fitted
    back = read_table(table.write(tmp_path / f"t{suffix}"))
    for name in ENVELOPE_COLUMNS:
        np.testing.assert_array_equal(back.envelope[name], table.envelope[name])
    if suffix == ".csv":
        head = [line for line in (tmp_path / "t.csv").read_text().splitlines() if not line.startswith("#")][0]
        assert "envelope_velocity_peak[m/s]" in head and "envelope_frequency_min[Hz]" in head


def test_a_table_without_an_envelope_still_reads_and_never_warns(fitted, tmp_path):
    _, table = fitted
    d = table.to_dict()
    for row in d["rows"]:
        for name in ENVELOPE_COLUMNS:
            del row[name]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(d))
    old = read_table(path)
    assert old.envelope is None
    assert old.envelope_excess(0.5, np.array([-1.0, 1.0]), np.array([100.0]), 50.0) == []
    d["rows"][0]["envelope_velocity_peak"] = 0.1  # a partial envelope is refused, by name
    for row in d["rows"][1:]:
        row["envelope_velocity_peak"] = 0.1
    with pytest.raises(TableError, match="envelope needs .*missing envelope_displacement_min"):
        ParameterTable.from_dict(d)


def test_flags_on_inputs_inside_and_outside(fitted):
    records, table = fitted
    inside = _sine(0.009, 1.05, 0.5, test="inside", seed=7)        # smaller stroke, same speed range
    edge = _sine(0.0105, 1.0, 0.5, test="edge", seed=8)            # +5 %: inside the 10 % margin
    fast = _sine(0.010, 1.5, 1.0, test="fast", seed=9)             # 1.5 x the peak velocity and frequency
    long_stroke = _sine(0.013, 0.8, 0.0, test="long", seed=10)     # 30 % beyond the stroke, same velocity
    with pytest.warns(EnvelopeWarning) as caught:
        result = predict(table, RecordSet([inside, edge, fast, long_stroke]))
    assert result.in_envelope == [True, True, False, False]
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2  # one line per record outside
    assert "record 'fast' at 1 A" in messages[0] and "peak velocity" in messages[0] and "1.50 x" in messages[0]
    assert "frequency 1.5 Hz" in messages[0]
    assert "record 'long' at 0 A" in messages[1] and "displacement -0.013 to 0.013 m" in messages[1]
    assert "peak velocity" not in messages[1]
    assert [r["in_envelope"] for r in result.summary()] == [True, True, False, False]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert predict(table, RecordSet([records[0]])).in_envelope == [True]  # the fitted data: silent


def test_envelope_between_currents_is_the_union_of_the_neighbours():
    currents = np.array([0.0, 1.0])
    env = {"envelope_displacement_min": np.array([-0.01, -0.02]), "envelope_displacement_max": [0.01, 0.02],
           "envelope_velocity_peak": [0.1, 0.05], "envelope_frequency_min": [1.0, math.nan],
           "envelope_frequency_max": [2.0, math.nan]}
    mid = envelope_at(env, currents, 0.5)
    assert mid["envelope_displacement_min"] == -0.02 and mid["envelope_velocity_peak"] == 0.1
    assert envelope_at(env, currents, 1.0)["envelope_velocity_peak"] == 0.05
    assert envelope_at(env, currents, 3.0)["envelope_displacement_max"] == 0.02  # beyond: the end row
    assert math.isnan(envelope_at(env, currents, 1.0)["envelope_frequency_min"])
    # no frequency on record, or a non-periodic input: the frequency is not checked
    assert envelope_excess(envelope_at(env, currents, 1.0), np.array([0.0, 0.01]), None, 9.0) == []
    assert envelope_excess(envelope_at(env, currents, 0.0), np.array([0.0, 0.01]), None, None) == []
    # 10 % of the width: 0.002 beyond [-0.01, 0.01] is the limit
    row = envelope_at(env, currents, 0.0)
    assert envelope_excess(row, np.array([-0.0119, 0.0119]), np.array([0.109]), 2.19) == []
    assert len(envelope_excess(row, np.array([-0.0121, 0.0]), np.array([0.111]), 0.9)) == 3


def test_envelope_from_records_estimates_a_missing_frequency():
    r = _sine(0.01, 2.0, 0.0)
    env = envelope_from_records([r.with_(frequency=None)], np.array([0.0]))
    assert env["envelope_frequency_min"][0] == pytest.approx(2.0, rel=1e-3)


def test_predict_json_carries_in_envelope_and_warns_in_one_line(fitted, tmp_path):
    _, table = fitted
    params = table.write(tmp_path / "t.json")
    loops = tmp_path / "loops.csv"
    write_loops(RecordSet([_sine(0.009, 1.0, 0.5, test="inside"), _sine(0.010, 1.5, 1.0, test="fast")]), loops)
    res = CliRunner().invoke(main, ["predict", str(params), str(loops), "--json"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    warned = [x for x in lines if x.startswith("mrid: warning:")]
    assert len(warned) == 1 and "record 'fast' at 1 A: outside the fitted operating envelope" in warned[0]
    body = json.loads("\n".join(x for x in lines if not x.startswith("mrid: warning:")))
    assert [r["in_envelope"] for r in body] == [True, False]


def test_the_validator_warns_once_per_run_beyond_the_fitted_envelope():
    from mrid.datasets import load_seed_gearbox
    from mrid.tables import seed_table
    from mrid.validation import simulate

    table = fit_global(load_seed_gearbox()).table()  # fitted on +/-10 deg (0.349 rad span) at 1 Hz
    with pytest.warns(EnvelopeWarning) as caught:
        simulate(table, "stair", "PID")  # +/-10 deg steps about 0: a span near 40 deg
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith("closed loop stair (PID): outside the fitted operating envelope")
    assert "angle span" in message and "x the fitted 0.3491 rad" in message and "peak velocity" not in message
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(table, "step", "PID")  # a 10 deg step, at most 0.33 rad/s: inside
        simulate(seed_table(), "stair", "PID")  # a published table has no envelope: nothing to say


def test_report_sections_render_the_envelope_and_a_comparison(fitted):
    from mrid.crossval import compare_models
    from mrid.report import comparison_section, envelope_section

    records, table = fitted
    html = envelope_section(table)
    assert html.count("<tr>") == 1 + table.currents.size
    assert "velocity peak [m/s]" in html and "frequency min [Hz]" in html
    assert "no operating envelope" in envelope_section(read_table_without_envelope(table))
    comparison = compare_models(records, ["bouc-wen", "bingham"], by="current", workers=1)
    html = comparison_section(comparison)
    first, second = (r["label"] for r in comparison.rows)
    assert html.count("<tr>") == 3 and html.index(f">{first}</td>") < html.index(f">{second}</td>")


def read_table_without_envelope(table):
    d = table.to_dict()
    for row in d["rows"]:
        for name in ENVELOPE_COLUMNS:
            row.pop(name)
    return ParameterTable.from_dict(d)


def test_a_table_model_warns_beyond_the_envelope_and_is_silent_inside(fitted):
    _, table = fitted
    model = table.model(1.0)
    fitted_input = _sine(0.010, 1.0, 1.0)  # the fitted stroke and speed at 1 A
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.torque(fitted_input.time, fitted_input.displacement, velocity=fitted_input.velocity)
    fast = _sine(0.010, 1.5, 1.0)  # same stroke, 1.5 x the fitted peak velocity
    for evaluate in (model.torque, model.force, model.with_params(c=5000.0).torque):
        with pytest.warns(EnvelopeWarning) as caught:
            evaluate(fast.time, fast.displacement, velocity=fast.velocity)
        assert len(caught) == 1
        message = str(caught[0].message)
        assert message.startswith("bouc-wen model at 1 A: outside the fitted operating envelope")
        assert "peak velocity 0.09425 m/s (1.50 x the fitted 0.06283 m/s)" in message
        assert "\n" not in message and "displacement" not in message and "frequency" not in message
        assert caught[0].filename == __file__  # names the caller's line, not mrid's
    stroke = _sine(0.013, 0.8, 1.0)  # 30 % beyond the fitted stroke at about the fitted speed
    with pytest.warns(EnvelopeWarning, match=r"displacement -0.013 to 0.013 m \(fitted -0.01 to 0.01 m\)"):
        model.torque(stroke.time, stroke.displacement)


def test_models_without_an_envelope_stay_silent(fitted):
    _, table = fitted
    fast = _sine(0.010, 1.5, 1.0)
    direct = get_model("bouc-wen")(**table.at(1.0))
    models = [direct, read_table_without_envelope(table).model(1.0), table.model(1.0, envelope=False),
              direct.with_params(c=5000.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for model in models:
            assert model.envelope is None
            model.torque(fast.time, fast.displacement, velocity=fast.velocity)
    assert table.model(1.0) == direct  # the envelope is not a parameter: equal models


def test_the_envelope_check_runs_in_spencer_torque_too():
    from mrid.envelope import ModelEnvelope

    limits = {"envelope_displacement_min": -0.01, "envelope_displacement_max": 0.01,
              "envelope_velocity_peak": 0.0628, "envelope_frequency_min": 1.0, "envelope_frequency_max": 1.0}
    model = get_model("spencer")().with_envelope(ModelEnvelope(0.5, "linear", limits, "spencer"))
    fast = _sine(0.010, 1.5, 0.5)
    with pytest.warns(EnvelopeWarning, match="spencer model at 0.5 A: .*peak velocity"):
        model.torque(fast.time, fast.displacement, velocity=fast.velocity)


def test_fits_never_evaluate_model_instances(monkeypatch):
    # VarPro calls the classmethods (design): an instance's envelope check costs a fit nothing
    from mrid.models.base import HysteresisModel

    records = RecordSet([_sine(0.010, 1.0, i, seed=k) for k, i in enumerate((0.0, 1.0))])  # made by torque
    calls = []
    monkeypatch.setattr(HysteresisModel, "_check_envelope", lambda self, x, v: calls.append(1))
    fit_global(records, "bouc-wen", n_starts=1).table()
    assert calls == []


def test_the_envelope_figure_draws_every_current_and_the_tests_over_it(fitted):
    from mrid.envelope import tested_inputs
    from mrid.plotting import plot_envelope

    records, table = fitted
    tests = RecordSet([_sine(0.009, 1.05, 0.5, test="inside"), _sine(0.010, 1.5, 1.0, test="fast")])
    inputs = tested_inputs(table, records, kind="fitted") + tested_inputs(table, tests)
    assert [(p.label, p.inside) for p in inputs][-2:] == [("inside", True), ("fast", False)]
    assert all(p.inside for p in inputs[:-2])  # the fitted data lie inside their own envelope
    fig = plot_envelope(table, inputs)
    try:
        velocity, displacement, frequency = fig.axes[:3]
        assert velocity.get_ylabel() == "peak |velocity| [m/s]" and velocity.get_xlabel() == "current [A]"
        assert displacement.get_ylabel() == "displacement [m]"
        assert frequency.get_ylabel() == "excitation frequency [Hz]"
        lines = {line.get_label(): line for line in velocity.get_lines()}
        np.testing.assert_array_equal(lines["fitted, per current"].get_xdata(), table.currents)
        np.testing.assert_allclose(lines["fitted, per current"].get_ydata(), table.envelope["envelope_velocity_peak"])
        np.testing.assert_allclose(lines["test: outside"].get_ydata(), [0.010 * 2 * np.pi * 1.5], rtol=1e-9)
        assert [t.get_text() for t in velocity.texts] == ["fast"]  # named where it leaves
        assert len(displacement.texts) == 0  # its stroke is inside
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_the_report_embeds_the_envelope_figure_with_the_tests(fitted):
    import base64
    import re

    from mrid.report import Report

    records, table = fitted
    fit = fit_global(records, "bouc-wen")
    tests = RecordSet([_sine(0.010, 1.5, 1.0, test="fast")])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        scored = predict(table, tests)
    body = Report.from_results(records, fit, table, tested=scored).section("envelope").body
    images = re.findall(r'<img alt="operating envelope" src="data:image/png;base64,([^"]+)"', body)
    assert len(images) == 1 and base64.b64decode(images[0])[:8] == b"\x89PNG\r\n\x1a\n"
    assert "1 of 5 inputs leave the envelope" in body and "test fast at 1 A" in body
    assert "inputs leave" not in Report.from_results(records, fit, table).section("envelope").body


def _silent(call):
    """Run ``call`` and return the envelope warnings it gave (the suite turns others into errors)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", EnvelopeWarning)
        call()
    return [str(w.message) for w in caught if issubclass(w.category, EnvelopeWarning)]


def test_simulate_warns_once_per_setpoint_beyond_the_envelope(fitted):
    _, table = fitted
    fast = _sine(0.010, 1.5, 1.0)  # the fitted stroke at 1.5 x the fitted peak velocity
    t, x, v = fast.time, fast.displacement, fast.velocity
    with pytest.warns(EnvelopeWarning) as caught:
        table.simulate(t, x, 1.0, velocity=v)
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith("bouc-wen model at 1 A: outside the fitted operating envelope by more than 10%")
    assert "peak velocity 0.09425 m/s (1.50 x the fitted 0.06283 m/s)" in message and "\n" not in message
    assert "displacement" not in message and "frequency" not in message
    assert caught[0].filename == __file__  # names the caller's line, not mrid's
    stair = np.where((t > t[-1] / 3) & (t < 2 * t[-1] / 3), 1.0, 0.0)  # 0, 1, 0 A: three stretches, two setpoints
    messages = _silent(lambda: table.simulate(t, x, stair, velocity=v))
    assert len(messages) == 2
    assert messages[0].startswith("bouc-wen model at 0 A:") and messages[1].startswith("bouc-wen model at 1 A:")


def test_simulate_is_silent_inside_without_an_envelope_and_when_asked(fitted):
    records, table = fitted
    inside = _sine(0.010, 1.0, 1.0)  # the fitted stroke and speed
    t, x, v = inside.time, inside.displacement, inside.velocity
    stair = np.where(t < t[-1] / 2, 0.0, 1.0)
    ramp = np.linspace(0.0, 1.0, t.size)
    for current in (1.0, stair, ramp):
        assert _silent(lambda c=current: table.simulate(t, x, c, velocity=v)) == []
    fast = _sine(0.010, 1.5, 1.0)
    for sim in (lambda: table.simulate(fast.time, fast.displacement, 1.0, velocity=fast.velocity, envelope=False),
                lambda: read_table_without_envelope(table).simulate(fast.time, fast.displacement, 1.0),
                lambda: table.simulate(fast.time, fast.displacement, stair[:fast.time.size], envelope=False)):
        assert _silent(sim) == []
    device = table.device()  # the stepping device never checks (a control loop would repeat it every step)
    assert _silent(lambda: [device.step(xk, 10 * vk, 1.0, 5e-4) for xk, vk in zip(x[:50], v[:50], strict=True)]) == []


def test_simulate_judges_each_setpoint_by_its_own_envelope(fitted):
    _, table = fitted
    env = {k: np.array(c, float) for k, c in table.envelope.items()}
    env["envelope_velocity_peak"] = env["envelope_velocity_peak"] * np.array([1.0, 0.5])  # 1 A fitted at half speed
    narrow = ParameterTable("bouc-wen", table.currents, table.values, kind="linear", envelope=env)
    same = _sine(0.010, 1.0, 1.0)  # the 0 A speed: inside at 0 A, 2 x the 1 A speed
    t = same.time
    stair = np.where(t < t[-1] / 2, 0.0, 1.0)
    messages = _silent(lambda: narrow.simulate(t, same.displacement, stair, velocity=same.velocity))
    assert len(messages) == 1 and messages[0].startswith("bouc-wen model at 1 A:")
    assert "2.00 x the fitted" in messages[0]
    # a continuous current: one line, against the envelope over the range it spans (0 A's speed included)
    assert _silent(lambda: narrow.simulate(t, same.displacement, np.linspace(0.0, 1.0, t.size))) == []
    ramp = np.linspace(0.5, 1.0, t.size)  # between the rows the union: 0 A's speed still counts
    assert _silent(lambda: narrow.simulate(t, same.displacement, ramp, velocity=same.velocity)) == []
    fast = _sine(0.010, 1.5, 1.0)
    ramp = np.linspace(0.2, 0.8, fast.time.size)
    messages = _silent(lambda: narrow.simulate(fast.time, fast.displacement, ramp, velocity=fast.velocity))
    assert len(messages) == 1 and messages[0].startswith("bouc-wen model at 0.2 to 0.8 A:")
    assert "1.50 x the fitted 0.06283 m/s" in messages[0]


def test_mrid_report_draws_tests_given_with_tested(fitted, tmp_path, monkeypatch):
    import mrid.report

    records, _ = fitted
    write_loops(records, tmp_path / "fit.h5")
    write_loops(RecordSet([_sine(0.010, 1.5, 1.0, test="fast")]), tmp_path / "fast.h5")
    seen = {}
    real = mrid.report.build_report

    def spy(recs, *args, tested=None, **kwargs):  # the closed-loop check is not needed here
        seen["tested"] = tested
        return real(recs, *args, tested=tested, **kwargs)

    monkeypatch.setattr(mrid.report, "build_report", spy)
    out = CliRunner().invoke(main, ["-q", "report", str(tmp_path / "fit.h5"), "--tested", str(tmp_path / "fast.h5"),
                                    "-o", str(tmp_path / "r.html")])
    assert out.exit_code == 0, out.output
    assert [r.test for r in seen["tested"]] == ["fast"]
    html = (tmp_path / "r.html").read_text()
    assert "test fast at 1 A" in html and "inputs leave the envelope" in html
    bad = CliRunner().invoke(main, ["report", str(tmp_path / "fit.h5"), "--tested", str(tmp_path / "none.h5"),
                                    "-o", str(tmp_path / "r2.html")])
    assert bad.exit_code == 2 and "none.h5" in bad.output and not (tmp_path / "r2.html").exists()
