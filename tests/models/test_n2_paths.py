"""The two exact n = 2 Bouc-Wen paths (numpy run by run, compiled step by step): the
same values, and the choice between them by input size and by what numba has ready
(issue 25)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_bouc_wen_runs import _battery

from mrid.models import BoucWen, bouc_wen
from mrid.models._kernel_state import kernels_cached, kernels_loaded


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


def test_the_choice_follows_input_size_and_kernel_state(monkeypatch):
    monkeypatch.setattr(bouc_wen, "N2_PATH", "auto")
    state = {"loaded": False, "cached": False}
    monkeypatch.setattr(bouc_wen, "kernels_loaded", lambda *a: state["loaded"])
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: state["cached"])
    monkeypatch.setattr(bouc_wen, "_numpy_work", [0.0])
    load, compile_ = bouc_wen.N2_LOAD_MIN_SAMPLES, bouc_wen.N2_COMPILE_MIN_SAMPLES
    # a first run without compiled code: numpy up to the compile threshold
    assert bouc_wen.n2_path(1000) == bouc_wen.n2_path(load) == bouc_wen.n2_path(compile_ - 1) == "numpy"
    assert bouc_wen.n2_path(compile_) == "compiled"
    state["cached"] = True  # in numba's cache: loaded for a long input only
    assert bouc_wen.n2_path(load - 1) == "numpy"
    assert bouc_wen.n2_path(load) == "compiled"
    state["loaded"] = True  # loaded in this process: costs nothing, any length
    assert bouc_wen.n2_path(2) == "compiled"
    monkeypatch.setattr(bouc_wen, "N2_PATH", "numpy")
    assert bouc_wen.n2_path(compile_) == "numpy"


def test_many_short_evaluations_pay_for_the_compiled_path(monkeypatch):
    """The numpy work of the process, estimated from samples and runs, decides: the cached
    kernel once it reaches the load cost, compiling once it reaches the compile cost."""
    monkeypatch.setattr(bouc_wen, "N2_PATH", "auto")
    monkeypatch.setattr(bouc_wen, "kernels_loaded", lambda *a: False)
    for cached, limit in ((True, bouc_wen.N2_LOAD_SECONDS), (False, bouc_wen.N2_COMPILE_SECONDS)):
        monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a, c=cached: c)
        monkeypatch.setattr(bouc_wen, "_numpy_work", [0.0])
        one = 1000 * bouc_wen.NUMPY_SECONDS_PER_SAMPLE + 40 * bouc_wen.NUMPY_SECONDS_PER_RUN
        calls = 0
        while bouc_wen.n2_path(1000, False, runs=40) == "numpy":
            calls += 1
        assert calls == int(limit // one) - (limit % one == 0)
    # more runs per sample (100 Hz tests against 1 kHz ones): more numpy work per sample
    # (a start grid of 135 sets on 2000 samples: the numpy path steps each run in sequence)
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: True)
    for runs, path in ((40, "numpy"), (1000, "compiled")):
        monkeypatch.setattr(bouc_wen, "_numpy_work", [0.0])
        assert bouc_wen.n2_path(2000, False, runs=runs, sets=135) == path


def test_a_long_torque_takes_the_compiled_path_and_a_short_one_numpy(monkeypatch):
    calls = []
    real = bouc_wen.z_path_runs
    monkeypatch.setattr(bouc_wen, "z_path_runs", lambda *a: calls.append(a[0].size) or real(*a))
    monkeypatch.setattr(bouc_wen, "kernels_loaded", lambda *a: False)
    monkeypatch.setattr(bouc_wen, "kernels_cached", lambda *a: True)
    monkeypatch.setattr(bouc_wen, "N2_LOAD_MIN_SAMPLES", 5000)
    monkeypatch.setattr(bouc_wen, "_numpy_work", [0.0])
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
    assert not kernels_loaded("mrid.no_such_module", ("f",))
