"""The two exact n = 2 Bouc-Wen paths (numpy run by run, compiled step by step): the
same values, and the choice between them by input size and by what numba has ready
(issue 25)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_bouc_wen_runs import _battery

from mrid.models import BoucWen, bouc_wen
from mrid.models._kernel_state import kernels_cached


@pytest.mark.parametrize("torque", [True, False])
def test_numpy_and_compiled_paths_agree_to_rounding(monkeypatch, torque):
    worst = 0.0
    for x, A, beta, gamma, z0, zmax in _battery(seed=7, count=200):
        t = np.arange(x.size, dtype=float)
        v = np.gradient(x) if x.size > 1 else np.zeros(1)
        m = BoucWen(alpha=3.0, c=0.2, A=A, beta=beta, gamma=gamma, f0=0.1)
        got = {}
        for path in ("numpy", "compiled"):
            monkeypatch.setattr(bouc_wen, "N2_PATH", path)
            got[path] = m.torque(t, x, v, z0=z0) if torque else m.z(x, z0=z0)
        scale = 3.0 * zmax + 0.2 * float(np.max(np.abs(v))) + 0.1 if torque else zmax
        worst = max(worst, float(np.max(np.abs(got["numpy"] - got["compiled"]))) / scale)
    assert worst < 1e-11, worst


def test_the_choice_follows_input_size_and_the_cache(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "auto")
    cached = [False]
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: cached[0])
    load, compile_ = bouc_wen.N2_LOAD_MIN_SAMPLES, bouc_wen.N2_COMPILE_MIN_SAMPLES
    # a first run without compiled code: numpy up to the compile threshold
    assert bouc_wen.n2_path(1000) == bouc_wen.n2_path(load) == bouc_wen.n2_path(compile_ - 1) == "numpy"
    assert bouc_wen.n2_path(compile_) == "compiled"
    cached[0] = True  # in numba's cache: loaded for a long input only
    assert bouc_wen.n2_path(load - 1) == "numpy"
    assert bouc_wen.n2_path(load) == "compiled"
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")
    assert bouc_wen.n2_path(compile_) == "numpy"


def test_a_heavy_grid_or_evaluation_takes_the_cached_kernel(monkeypatch):
    """A call's estimated numpy time decides (samples and monotone runs): the quick
    start's grid stays in numpy, a 100 Hz record's grid (ten times the runs) does not."""
    monkeypatch.setattr(bouc_wen, "N2_PATH", "auto")
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: True)
    grid = bouc_wen.N2_GRID_SECONDS
    assert bouc_wen.n2_path(531, False, runs=10, sets=135, min_seconds=grid) == "numpy"  # seed sketch record
    assert bouc_wen.n2_path(1600, False, runs=45, sets=135, min_seconds=grid) == "compiled"  # 100 Hz record
    assert bouc_wen.n2_path(1600, False, runs=45, sets=135) == "numpy"  # a single path: size alone
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: False)
    assert bouc_wen.n2_path(1600, False, runs=45, sets=135, min_seconds=grid) == "numpy"  # nothing to load


def test_a_long_torque_takes_the_compiled_path_and_a_short_one_numpy(monkeypatch):
    calls = []
    real = bouc_wen.z_path_runs
    monkeypatch.setattr(bouc_wen, "z_path_runs", lambda *a: calls.append(a[0].size) or real(*a))
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: True)
    monkeypatch.setattr(bouc_wen, "N2_LOAD_MIN_SAMPLES", 5000)
    m = BoucWen(alpha=10.0, c=0.1, beta=2e3, gamma=1e3)
    for n in (4999, 5000):
        t = np.linspace(0.0, 2.0, n)
        m.torque(t, 0.1 * np.sin(2 * np.pi * t))
    assert calls == [4999]


def test_kernel_state_reads_numbas_cache_index(tmp_path, monkeypatch):
    src = tmp_path / "pkg" / "_kern.py"
    src.parent.mkdir()
    src.write_text("# kernels\n")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    assert not kernels_cached(src, ("f",))  # no cache directory yet
    import hashlib
    import sys

    sub = tmp_path / "cache" / f"pkg_{hashlib.sha1(str(src.parent).encode()).hexdigest()}"
    sub.mkdir(parents=True)
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    (sub / f"_kern.f-3.{tag}.nbi").write_bytes(b"")
    assert kernels_cached(src, ("f",))
    assert not kernels_cached(src, ("f", "g"))
    os.utime(src, (src.stat().st_mtime + 10, src.stat().st_mtime + 10))  # source edited: stale
    assert not kernels_cached(src, ("f",))
