"""Synthetic damper tests written one file per test, with a force zero of their own.

A Dahl damper (N, m) at three currents, each driven by three sine excitations; the raw
files carry the force sensor's zero (100-140 N) beside files already centred, and a
displacement zero; 1 % noise.  Written by the tests (CSV, mm and N, one file per test)
and read back through the folder reader, so each record knows its file.
"""

import numpy as np

from mrid.models import Dahl

CURRENTS = (0.0, 0.5, 1.0)
#: (amplitude [m], frequency [Hz])
EXCITATIONS = ((0.005, 2.0), (0.01, 1.0), (0.002, 4.0))
SIGMA = 800.0  # [1/m]
STIFFNESS = 2000.0  # [N/m]
#: the force zeros of the files (test -> N): raw files beside centred ones (0)
ZEROS = {"a0": 120.0, "b0": 0.0, "c0": -100.0, "a1": 0.0, "b1": 140.0, "c1": 110.0,
         "a2": -130.0, "b2": 0.0, "c2": 100.0}
#: displacement zeros of the files [m] (a stiffness turns them into force: k * x0)
DISPLACEMENT_ZEROS = {"a0": 0.0, "b0": 0.001, "c0": 0.0, "a1": -0.0005, "b1": 0.0, "c1": 0.0005,
                      "a2": 0.0, "b2": 0.0, "c2": -0.001}


def damper_force(x, v, current):
    """The device's force [N] along a displacement [m] and velocity [m/s]: no sensor zero."""
    model = Dahl(k=STIFFNESS, c=600.0 + 900.0 * current, f_d=250.0 + 700.0 * current, f0=0.0, sigma=SIGMA)
    return model.torque(np.arange(x.size) * 1e-3, x, velocity=v)


def write_files(folder, seed=3, zeros=None, displacement_zeros=None, cycles=4.0, fs=500.0):
    """One CSV per test, ``<letter><current index>_<current>A.csv``; returns the folder."""
    zeros = ZEROS if zeros is None else zeros
    displacement_zeros = DISPLACEMENT_ZEROS if displacement_zeros is None else displacement_zeros
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for g, current in enumerate(CURRENTS):
        for letter, (amp, freq) in zip("abc", EXCITATIONS, strict=True):
            test = f"{letter}{g}"
            t = np.arange(0.0, cycles / freq, 1.0 / fs)
            w = 2 * np.pi * freq
            x, v = amp * np.sin(w * t), amp * w * np.cos(w * t)
            f = damper_force(x, v, current)
            f = f + zeros.get(test, 0.0) + rng.normal(0.0, 0.01 * np.ptp(f), f.size)
            xs = x + displacement_zeros.get(test, 0.0)
            rows = ["time[s],displacement[mm],velocity[mm/s],force[N]"]
            rows += [f"{a:.5f},{b * 1e3:.6f},{c * 1e3:.5f},{d:.4f}" for a, b, c, d in zip(t, xs, v, f, strict=True)]
            (folder / f"{test}_{current:g}A.csv").write_text("\n".join(rows) + "\n")
    return folder


def read_files(folder):
    """The folder's tests as records (test id and current from the file names)."""
    from mrid.loops import read_loops

    return read_loops(folder, pattern=r"(?P<test>[a-c][0-9])_(?P<current>[0-9.]+)A\.csv", kind="linear")
