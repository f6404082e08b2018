"""The exact n = 2 Bouc-Wen step and the general-n integrator against Radau references."""

from __future__ import annotations

import numpy as np
import pytest
from _reference import bouc_wen_z_path, bouc_wen_z_time

from mrid.models import BoucWen
from mrid.models._bouc_wen_general import step_z_general
from mrid.models._bouc_wen_kernels import step_z, z_path
from mrid.seed import TABLE1_READINGS


def _sine(amplitude, samples_per_cycle, cycles=0.75):
    """0 -> peak -> trough: loading from z = 0, then a reversal from saturation."""
    n = int(cycles * samples_per_cycle) + 1
    theta = np.arange(n) * 2.0 * np.pi / samples_per_cycle
    return amplitude * np.sin(theta)


def _rel(z, zref):
    return np.max(np.abs(z - zref)) / np.max(np.abs(zref))


# Table 1's (A, gamma) under both readings, beta from 1 to 1e6
CASES = [
    (reading, beta, amplitude)
    for reading in TABLE1_READINGS
    for beta in (1.0, 26882.807, 1e6)
    for amplitude in (0.001, 0.03, 1.0)
]


@pytest.mark.parametrize(("samples_per_cycle", "stride"), [(100, 1), (10_000, 1000)])
@pytest.mark.parametrize(("reading", "beta", "amplitude"), CASES)
def test_exact_step_matches_radau(reading, beta, amplitude, samples_per_cycle, stride):
    A, _, gamma = TABLE1_READINGS[reading]
    x = _sine(amplitude, samples_per_cycle)
    # A reversal from saturation starts next to the unloading branch's unstable fixed
    # point; errors there grow by about (beta + gamma)/(2 gamma).  At rtol 1e-10 Radau
    # itself is off by up to 1e-7 for beta/gamma = 1e6, so use rtol 1e-12 there.
    rtol = 1e-12 if beta / gamma > 1e5 else 1e-10
    idx, zref = bouc_wen_z_path(x, A, beta, gamma, stride=stride, rtol=rtol)
    z = BoucWen(alpha=1.0, c=0.0, A=A, beta=beta, gamma=gamma).z(x)
    assert _rel(z[idx], zref) < 1e-8


@pytest.mark.parametrize("reading", list(TABLE1_READINGS))
def test_time_domain_eq3_matches_path_kernel(reading):
    """Eq. 3 integrated in time (v constant per sample) equals the path-domain step."""
    A, beta, gamma = TABLE1_READINGS[reading]
    t = np.linspace(0.0, 1.25, 126)
    x = 0.05 * np.sin(2 * np.pi * t)
    zref = bouc_wen_z_time(t, x, A, beta, gamma)
    assert _rel(z_path(x, A, beta, gamma, 0.0), zref) < 1e-8


def test_random_walk_reversals_every_few_samples():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(120)) * 2e-3
    A, beta, gamma = TABLE1_READINGS["text-order"]
    idx, zref = bouc_wen_z_path(x, A, beta, gamma)
    assert _rel(z_path(x, A, beta, gamma, 0.0)[idx], zref) < 1e-8


def test_step_z_agrees_with_path():
    rng = np.random.default_rng(4)
    x = np.cumsum(rng.standard_normal(200)) * 5e-3
    A, beta, gamma = TABLE1_READINGS["swapped"]
    zp = z_path(x, A, beta, gamma, 0.0)
    z = 0.0
    for i in range(1, len(x)):
        z = step_z(z, x[i] - x[i - 1], A, beta, gamma)
        assert z == zp[i]


@pytest.mark.parametrize("n", [1.0, 1.5, 3.0])
@pytest.mark.parametrize(("A", "beta", "gamma", "amplitude"), [
    (1.0, 26882.807, 4.9999, 0.03),
    (4.9999, 100.0, 30.0, 0.3),
    (1.0, 0.5, 2.0, 1.0),  # gamma > beta: unloading side without a fixed point
])
def test_general_n_matches_radau(n, A, beta, gamma, amplitude):
    x = _sine(amplitude, 100)
    idx, zref = bouc_wen_z_path(x, A, beta, gamma, n=n, rtol=1e-12)
    z = BoucWen(alpha=1.0, A=A, beta=beta, gamma=gamma, n=n).z(x)
    assert _rel(z[idx], zref) < 1e-8


@pytest.mark.parametrize(("A", "beta", "gamma"), [
    (4.9999, 26882.807, 1.0), (1.0, 1e6, 4.9999), (1.0, 1.0, 0.5),
])
def test_general_integrator_at_n2_matches_exact_step(A, beta, gamma):
    rng = np.random.default_rng(5)
    x = np.concatenate([_sine(0.2, 200), np.cumsum(rng.standard_normal(200)) * 3e-3])
    ze = z_path(x, A, beta, gamma, 0.0)
    zg = np.empty_like(x)
    z = 0.0
    zg[0] = z
    for i in range(1, len(x)):
        z = step_z_general(z, x[i] - x[i - 1], A, beta, gamma, 2.0, 1e-12)
        zg[i] = z
    assert _rel(zg, ze) < 1e-9


def test_accuracy_does_not_depend_on_sampling_rate():
    """Subsampling a path keeps z at the common samples (z is a function of the path)."""
    A, beta, gamma = TABLE1_READINGS["text-order"]
    fine = _sine(0.5, 10_000)
    coarse = np.ascontiguousarray(fine[::100])
    zf = z_path(fine, A, beta, gamma, 0.0)[::100]
    # the coarse path cuts the peaks: compare only before the first peak
    zc = z_path(coarse, A, beta, gamma, 0.0)
    assert np.allclose(zc[:25], zf[:25], rtol=0, atol=1e-12 * np.abs(zf).max())


@pytest.mark.parametrize("reading", list(TABLE1_READINGS))
def test_time_domain_per_sample_at_10000_samples_per_cycle(reading):
    """Eq. 3 in time, one Radau solve per sample, across the reversal at the first peak."""
    A, beta, gamma = TABLE1_READINGS[reading]
    spc = 10_000
    x = _sine(0.03, spc, cycles=0.3)
    t = np.arange(len(x)) / spc  # 1 Hz
    i0, i1 = 2_300, 2_800  # the peak (reversal from saturation) is at sample 2500
    # state at the window's start: one Radau solve along the monotone path from 0
    _, zstart = bouc_wen_z_path(x[: i0 + 1], A, beta, gamma, stride=i0)
    zref = bouc_wen_z_time(t[i0:i1], x[i0:i1], A, beta, gamma, z0=zstart[-1])
    z = z_path(x, A, beta, gamma, 0.0)[i0:i1]
    assert _rel(z, zref) < 1e-8
