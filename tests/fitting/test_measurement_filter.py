"""Loops smoothed on the rig: the model's output goes through the same moving average
(mrid.fitting.measurement_filter)."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from synthetic_bouc_wen import seed_truth_dict

from mrid.cli import main
from mrid.envelope import EnvelopeWarning
from mrid.exceptions import InputError, SegmentationError
from mrid.fitting import fit_global, predict
from mrid.fitting.jacobian import ProjectedJacobian
from mrid.fitting.measurement_filter import (
    MovingAverage,
    centred_moving_average,
    half_width,
    parse_moving_average,
)
from mrid.fitting.problem import Layout, VarProProblem, prepare_records
from mrid.fitting.starts import Coordinates
from mrid.loops import LoopRecord, RecordSet, read_hdf5, write_hdf5
from mrid.models import get_model
from mrid.models._bouc_wen_kernels import z_path

FS = 1000.0  # [Hz]


# ---- the filter ------------------------------------------------------------------------------
@pytest.mark.parametrize("width", [5.0, 6.0, 7.5, 25.0, 50.0])
def test_centred_average_keeps_a_straight_line_and_matches_the_causal_one_shifted(width):
    n = 400
    ramp = 0.3 * np.arange(n) - 7.0
    smooth = centred_moving_average(ramp, width)
    edge = half_width(width)
    np.testing.assert_allclose(smooth[edge:n - edge], ramp[edge:n - edge], rtol=0, atol=1e-9)
    # a causal average of an integer width w is the centred one delayed by (w - 1)/2 samples
    if width == int(width) and int(width) % 2 == 1:
        w = int(width)
        signal = np.sin(np.arange(n) / 9.0) + 0.1 * np.cos(np.arange(n) / 2.3)
        causal = np.convolve(signal, np.ones(w) / w, mode="valid")  # causal[k] ends at sample k + w - 1
        centred = centred_moving_average(signal, width)
        np.testing.assert_allclose(causal, centred[(w - 1) // 2: n - (w - 1) // 2], atol=1e-12)


def test_centred_average_of_a_sine_scales_it_by_the_sinc():
    # a fractional width W [samples] is the exact trapezoid; its response at a low frequency
    # is the continuous average's sinc to O((W w)^4)
    n, width, omega = 2000, 12.5, 2 * np.pi / 400
    s = np.sin(omega * np.arange(n))
    out = centred_moving_average(s, width)
    mid = slice(50, n - 50)
    gain = np.sum(out[mid] * s[mid]) / np.sum(s[mid] * s[mid])
    expected = np.sin(omega * width / 2) / (omega * width / 2)
    assert gain == pytest.approx(expected, abs=2e-5)
    # 2-D input: each column filtered alike
    both = centred_moving_average(np.column_stack([s, 2 * s]), width)
    np.testing.assert_allclose(both[:, 1], 2 * out, atol=1e-12)


def test_width_specs_and_refusals():
    assert parse_moving_average("0.1cycle") == MovingAverage(0.1, "cycle")
    assert parse_moving_average("0.1 cycles") == MovingAverage(0.1, "cycle")
    assert parse_moving_average("25ms") == MovingAverage(0.025, "s")
    assert parse_moving_average("0.025s") == parse_moving_average(0.025) == MovingAverage(0.025, "s")
    assert parse_moving_average("none") is None and parse_moving_average(None) is None
    assert parse_moving_average(0) is None
    assert MovingAverage(0.1, "cycle").seconds(4.0) == pytest.approx(0.025)
    for bad, msg in (("abc", "not a width"), ("-1s", "not a width"), ("2cycle", "wider than a cycle"),
                     (float("nan"), "finite")):
        with pytest.raises(InputError, match=msg):
            parse_moving_average(bad, "--moving-average")
    with pytest.raises(InputError, match="needs the record's frequency"):
        MovingAverage(0.1, "cycle").seconds(None)


# ---- a device measured through a causal moving average of a tenth of its period --------------
def _filtered_loops(frequencies, amplitude=0.15, noise=0.005, seed=3, cycles=4.0):
    """Seed-Table-1 loops (0, 0.5, 1 A) whose displacement and torque both went through a
    causal moving average over a tenth of the period, as the UTFSM author's rig software did."""
    truth = seed_truth_dict()
    pick = slice(0, 7, 3)
    rng = np.random.default_rng(seed)
    records = []
    for f in frequencies:
        t = np.arange(0.0, cycles / f, 1.0 / FS)
        x = amplitude * np.sin(2 * np.pi * f * t)
        v = amplitude * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
        z = z_path(x, truth["A"], truth["beta"], truth["gamma"], 0.0)
        w = round(FS / (10 * f))
        for i, a, c in zip(truth["currents"][pick], truth["alpha"][pick], truth["c"][pick], strict=True):
            load = c * v + a * z
            xm = np.convolve(x, np.ones(w) / w, mode="valid")
            ym = np.convolve(load, np.ones(w) / w, mode="valid")
            ym = ym + rng.normal(0.0, noise * np.max(np.abs(ym)), ym.size)
            tm = t[: xm.size]
            records.append(LoopRecord(tm, xm, ym, float(i), test=f"{f:g}Hz_{i:g}A", frequency=f,
                                      amplitude=amplitude, metadata={"moving_average": f"{w / FS:g}s"}))
    return RecordSet(records), truth


@pytest.fixture(scope="module")
def filtered():
    return _filtered_loops((0.5, 1.0))


def test_the_filtered_model_fits_to_the_noise_and_predicts_a_faster_test(filtered):
    train, truth = filtered
    fast, _ = _filtered_loops((3.0,), seed=9)  # 3x the velocity, its own filter width (33 ms)
    with_filter = fit_global(train, "bouc-wen")  # "auto": the records declare their filter
    without = fit_global(train, "bouc-wen", moving_average=None)
    assert with_filter.options["moving_average"] == "auto"
    # the noise is 0.5 % of max|load|, NRMSE 0.0025; the unfiltered model misses the rounded corners
    assert with_filter.nrmse < 0.003 and without.nrmse > 0.006
    # the device itself comes back: the shape and the damping within 3 % (a sine through
    # the filter is the sine x sinc(0.1 pi) = 0.984, the same for every test)
    ratio = with_filter.values["gamma"][0] / with_filter.values["beta"][0]
    assert ratio == pytest.approx(truth["gamma"] / truth["beta"], rel=0.05, abs=2e-4)
    np.testing.assert_allclose(with_filter.values["c"], truth["c"][0:7:3], rtol=0.03)
    with pytest.warns(EnvelopeWarning, match="peak velocity"):  # 3x the fitted velocity: said, not refused
        good = predict(with_filter.table(), fast)
        bad = predict(without.table(), fast, moving_average=None)
    assert max(r.rmse_over_max for r in good.records) < 0.012
    assert min(r.rmse_over_max for r in bad.records) > 1.5 * max(r.rmse_over_max for r in good.records)


def test_residual_span_leaves_out_the_filter_tail_and_decimation_keeps_it(filtered):
    train, _ = filtered
    prepared, _ = prepare_records(train)
    r = prepared[0]
    assert r.smoothing == pytest.approx(200.0)  # 0.2 s at 1 kHz (0.5 Hz record)
    assert r.stop == r.time.size - half_width(200.0) and r.first >= half_width(200.0)
    assert r.n_used == r.stop - r.first == int(r.mask.sum())
    coarse = r.decimated(4)
    assert coarse.smoothing == pytest.approx(50.0)
    assert coarse.stop == coarse.time.size - half_width(50.0)
    assert coarse.weight == pytest.approx(1.0 / (r.ptp * np.sqrt(coarse.n_used)))
    none, _ = prepare_records(train, moving_average="none")
    assert none[0].smoothing == 0.0 and none[0].stop is None and none[0].n_used == none[0].time.size - none[0].first
    spec, _ = prepare_records(train, moving_average="0.05cycle")
    assert spec[0].smoothing == pytest.approx(100.0)  # a given width wins over the metadata
    with pytest.raises(SegmentationError, match="moving average's ends"):  # wider than the record
        prepare_records(train, moving_average="20s")


def test_exact_jacobian_of_the_filtered_residual_matches_central_differences(filtered):
    train, _ = filtered
    prepared, currents = prepare_records(train)
    layout = Layout.build(get_model("bouc-wen"), currents.size, None, None)
    problem = VarProProblem(layout, prepared)
    coords = Coordinates(layout, problem.theta_slots, prepared)
    u = coords.from_values({("beta", None): 1.7e5, ("gamma", None): 2.0e4})
    jac = ProjectedJacobian(problem, coords, threads=1)(u)
    for i in range(u.size):
        h = 1e-7 * max(1.0, abs(u[i]))
        up, um = u.copy(), u.copy()
        up[i] += h
        um[i] -= h
        fd = (problem.residual(coords.to_values(up)) - problem.residual(coords.to_values(um))) / (2 * h)
        assert np.linalg.norm(jac[:, i] - fd) <= 1e-6 * np.linalg.norm(fd), coords.names[i]


def test_the_declared_filter_travels_in_hdf5_and_the_command_line_sets_or_drops_it(filtered, tmp_path):
    train, _ = filtered
    path = tmp_path / "loops.h5"
    write_hdf5(train, path)
    back = read_hdf5(path)
    assert [r.metadata["moving_average"] for r in back] == [r.metadata["moving_average"] for r in train]
    plain = RecordSet([r.with_(metadata={}) for r in train])
    bare = tmp_path / "bare.h5"
    write_hdf5(plain, bare)
    runner = CliRunner()
    declared = runner.invoke(main, ["-q", "fit", str(path), "--json"])
    given = runner.invoke(main, ["-q", "fit", str(bare), "--moving-average", "0.1cycle", "--json"])
    dropped = runner.invoke(main, ["-q", "fit", str(path), "--moving-average", "none", "--json"])
    for res in (declared, given, dropped):
        assert res.exit_code == 0, res.output
    import json

    nrmse = [json.loads(res.output)["nrmse"] for res in (declared, given, dropped)]
    assert nrmse[0] == pytest.approx(nrmse[1], rel=1e-6) and nrmse[2] > 2 * nrmse[0]
    res = runner.invoke(main, ["-q", "fit", str(bare), "--moving-average", "abc"])
    assert res.exit_code == 2
    assert "mrid: error: Invalid value for '--moving-average': 'abc' is not a width" in res.output
    assert "Traceback" not in res.output
