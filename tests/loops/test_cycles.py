"""Cycle segmentation: non-integer samples per cycle, noise, offsets, ramps, encoders."""

from __future__ import annotations

import numpy as np
import pytest

from mrid.exceptions import SegmentationError
from mrid.loops import LoopRecord, estimate_frequency, segment_cycles


def sine_record(*, f=1.37, fs=1000.3, amp=0.2, duration=6.3, offset=0.0, phase=0.7,
                noise=0.0, ramp=0.0, quantum=0.0, seed=0, **kw):
    t = np.arange(0.0, duration, 1.0 / fs)
    env = np.ones_like(t)
    if ramp:
        env = np.clip(t / ramp, 0, 1) * np.clip((t[-1] - t) / ramp, 0, 1)
    x = amp * env * np.sin(2 * np.pi * f * t + phase)
    rng = np.random.default_rng(seed)
    x = x + offset + noise * amp * rng.normal(size=t.size)
    if quantum:
        x = np.round(x / quantum) * quantum
    v = np.gradient(x, t)
    return LoopRecord(time=t, displacement=x, load=2.0 * v, current=0.3, test="r", **kw)


def test_non_integer_samples_per_cycle():
    seg = segment_cycles(sine_record())
    assert seg.frequency_source == "estimated"
    assert seg.frequency == pytest.approx(1.37, rel=1e-7)
    assert len(seg.cycles) == 7 and len(seg.steady) == 6
    assert not seg.cycles[0].steady and "transient" in seg.cycles[0].reason
    assert seg.amplitude == pytest.approx(0.2, rel=1e-8)
    exc = seg.exclusions
    assert "incomplete" in exc[0] and "transient" in exc[1] and "incomplete" in exc[-1]
    # boundaries lie on the mean level, between samples
    t0 = seg.boundary_time
    np.testing.assert_allclose(np.diff(t0), 1 / 1.37, rtol=1e-7)
    assert seg.report().startswith("record 'r'")


def test_fft_estimate():
    r = sine_record(f=3.21, noise=0.05)
    assert estimate_frequency(r.time, r.displacement) == pytest.approx(3.21, rel=2e-3)


@pytest.mark.parametrize("kw", [
    {"noise": 0.05}, {"noise": 0.2}, {"offset": 5.0}, {"quantum": 0.2 / 200}, {"noise": 0.02, "quantum": 1e-3,
                                                                "offset": -0.3}])
def test_robust_to_noise_offset_quantisation(kw):
    seg = segment_cycles(sine_record(**kw))
    assert len(seg.cycles) == 7 and len(seg.steady) == 6
    assert seg.frequency == pytest.approx(1.37, rel=2e-3)
    if "offset" in kw:
        assert seg.level == pytest.approx(kw["offset"], abs=0.01)


def test_ramp_in_and_out_excluded():
    seg = segment_cycles(sine_record(ramp=1.6, duration=8.0))
    reasons = [c.reason for c in seg.cycles]
    assert any("ramp" in r for r in reasons)
    assert all(c.amplitude > 0.9 * 0.2 for c in seg.steady)
    assert len(seg.steady) >= 4


def test_whole_cycles_from_zero_phase():
    # 5 cycles sampled from t = 0 to 5 - dt: the record's ends are boundaries
    t = np.arange(5000) / 1000
    r = LoopRecord(time=t, displacement=np.sin(2 * np.pi * t), load=np.cos(2 * np.pi * t),
                   current=0.0)
    seg = segment_cycles(r)
    assert len(seg.cycles) == 5 and len(seg.steady) == 4
    assert seg.boundary_time[0] == pytest.approx(0.0, abs=1e-3)
    assert seg.boundary_time[-1] == pytest.approx(5.0, abs=1e-3)


def test_given_frequency_is_used():
    seg = segment_cycles(sine_record(frequency=1.37))
    assert seg.frequency_source == "given" and seg.frequency == 1.37


def test_shorter_than_one_cycle():
    with pytest.raises(SegmentationError, match="r: shorter than one full cycle"):
        segment_cycles(sine_record(duration=0.6))


def test_only_the_transient_cycle():
    with pytest.raises(SegmentationError, match="no steady cycle"):
        segment_cycles(sine_record(duration=1.9))


def test_zero_amplitude():
    t = np.arange(100) / 100.0
    r = LoopRecord(time=t, displacement=np.full(100, 0.3), load=t, current=0.0, test="flat")
    with pytest.raises(SegmentationError, match="flat: zero displacement amplitude"):
        segment_cycles(r)
