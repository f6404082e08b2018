"""Synthetic loops (test helper) from known Bouc-Wen parameters, generated independently of mrid's fitter."""

from __future__ import annotations

import numpy as np

from mrid.loops import LoopRecord, RecordSet
from mrid.models import get_model


def make_loops(currents, alpha, c, *, A=1.0, beta, gamma, amplitude=0.17453292519943295, frequency=1.0,
               cycles=4.0, fs=1000.0, noise=0.01, seed=0, kind="rotary", phase=0.0, quantum=None,
               with_velocity=False):
    """Sinusoidal loops at several currents; noise std = noise * max|load| per record."""
    from mrid.models._bouc_wen_kernels import z_path

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, cycles / frequency, 1.0 / fs)
    w = 2 * np.pi * frequency
    x = amplitude * np.sin(w * t + phase)
    v = amplitude * w * np.cos(w * t + phase)
    # z from the exact path kernel on a 20x finer path: an independent check of sampling
    tf = np.arange(0.0, cycles / frequency, 1.0 / (20 * fs))
    xf = amplitude * np.sin(w * tf + phase)
    records, clean = [], []
    for k, (i, a, cc) in enumerate(zip(currents, alpha, c, strict=True)):
        z = np.interp(t, tf, z_path(xf, A, beta, gamma, 0.0))
        load = cc * v + a * z
        clean.append(load)
        noisy = load + rng.normal(0.0, noise * np.max(np.abs(load)), load.size)
        xm = x if quantum is None else np.round(x / quantum) * quantum
        records.append(LoopRecord(t, xm, noisy, float(i), kind=kind, test=f"test{k}",
                                  velocity=v if with_velocity else None, frequency=frequency))
    return RecordSet(records), clean


def seed_truth_dict():
    """Table 1 of the seed (text-order reading), as a device to recover."""
    from mrid import seed

    A, beta, gamma = seed.table1_constants("text-order")
    return dict(currents=seed.TABLE1_CURRENT, alpha=seed.TABLE1_ALPHA, c=seed.TABLE1_C, A=A,
                beta=beta, gamma=gamma)


def invariants(alpha, A, beta, gamma):
    alpha = np.asarray(alpha)
    return alpha * np.sqrt(A / (beta + gamma)), alpha * A, gamma / beta


def truth_nrmse(records, clean):
    out = []
    for r, y in zip(records, clean, strict=True):
        err = r.load - y
        out.append(np.sqrt(np.mean(err**2)) / np.ptp(r.load))
    return float(np.sqrt(np.mean(np.square(out))))


def make_spencer_loops():
    """Two Spencer loops (0 and 1 A) at 2000 samples per cycle, 1 % noise [m], [N]."""
    cls = get_model("spencer")
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 2.5, 5e-4)  # 2000 samples per cycle
    x = 0.01 * np.sin(2 * np.pi * t)
    recs = []
    for k, (i, a, c0, c1) in enumerate([(0.0, 3e4, 1500.0, 2e4), (1.0, 1.5e5, 6000.0, 8e4)]):
        m = cls(alpha=a, c0=c0, c1=c1, k0=500.0, k1=300.0, x0=0.0, A=1.0, beta=2e4, gamma=2e4, n=2.0)
        y = m.torque(t, x)
        recs.append(LoopRecord(t, x, y + rng.normal(0, 0.01 * np.max(np.abs(y)), y.size), i, kind="linear",
                               test=f"s{k}", frequency=1.0))
    return RecordSet(recs)
