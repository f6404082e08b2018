"""Files whose command varies within a test (issue 20): detected, kept whole, round-tripped."""

from __future__ import annotations

import numpy as np
import pytest

from mrid.exceptions import LoopFormatError
from mrid.loops import read_loops, write_hdf5
from mrid.loops.csv_io import write_csv


def _switching_file(path, n=6000, fs=1000.0, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    cmd = np.repeat(rng.uniform(0.0, 2.25, n // 20 + 1), 20)[:n] + noise * rng.standard_normal(n)  # 20 ms holds
    x = 0.01 * np.sin(2 * np.pi * 2.0 * t)
    f = 800.0 * np.tanh(200 * np.gradient(x, t)) * (1 + cmd)
    rows = "\n".join(f"{float(a)!r};{float(b)!r};{float(c)!r};{float(d)!r}".replace(".", ",")
                      for a, b, c, d in zip(t, x * 1000, cmd, f,
                                                                                          strict=True))
    path.write_text("Time (s);Position (mm);Current (A);Force (N)\n" + rows + "\n", encoding="utf-8")
    return cmd


def test_a_switching_command_is_one_varying_record(tmp_path):
    cmd = _switching_file(tmp_path / "random.csv")
    records = read_loops(tmp_path / "random.csv")
    assert len(records) == 1
    r = records[0]
    assert r.varying_command
    np.testing.assert_allclose(r.command, cmd, rtol=1e-12)
    assert r.current == pytest.approx(np.median(cmd))


def test_a_noisy_measured_switching_command_is_varying_too(tmp_path):
    _switching_file(tmp_path / "random.csv", noise=0.003)
    assert read_loops(tmp_path / "random.csv")[0].varying_command


def test_setpoints_stay_setpoints_and_the_choice_can_be_forced(tmp_path):
    n = 4000
    t = np.arange(n) / 1000.0
    cur = np.repeat([0.0, 0.5, 1.0, 1.5], n // 4)
    x = 0.01 * np.sin(2 * np.pi * 2.0 * t)
    body = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r},{float(d)!r}"
                      for a, b, c, d in zip(t, cur, x, 100 * x * (1 + cur), strict=True))
    (tmp_path / "steps.csv").write_text("time[s],current[A],displacement[m],force[N]\n" + body + "\n")
    steps = read_loops(tmp_path / "steps.csv")
    assert len(steps) == 4 and not any(r.varying_command for r in steps)
    whole = read_loops(tmp_path / "steps.csv", command="varying")
    assert len(whole) == 1 and whole[0].varying_command
    _switching_file(tmp_path / "random.csv")
    with pytest.raises(LoopFormatError, match="--command varying"):
        read_loops(tmp_path / "random.csv", command="setpoints")


def test_varying_records_round_trip_through_hdf5_and_csv(tmp_path):
    _switching_file(tmp_path / "random.csv")
    (r,) = read_loops(tmp_path / "random.csv")
    write_hdf5([r], tmp_path / "r.h5")
    write_csv([r], tmp_path / "r.csv")
    for path in ("r.h5", "r.csv"):
        (back,) = read_loops(tmp_path / path)
        assert back.varying_command, path
        np.testing.assert_array_equal(back.command, r.command)
