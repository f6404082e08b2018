"""Speed of mrid.device: simulate under a current history, one device step, the inverse.

Run: ``python benchmarks/bench_device.py`` (under a minute).  Prints, each next to a
baseline run in the same process:

* ``ParameterTable.simulate`` on 1e6 samples of the seed's Bouc-Wen table with a current
  that changes every sample [ms] (target: <= 50 ms), against what was possible before,
  ``table.model(I).torque`` on 2-sample pieces carrying z by hand (timed on 2e4
  samples, scaled per sample);
* the same through the command filter (eta = 190 1/s, issue 20) [ms] (target: <= 50 ms),
  against a plain compiled loop written for this one model (the exact filter, the laws'
  cubics and the Riccati step of z inline, no step pointer): the price of running any
  model through its one compiled step;
* the stepping cost per step with the filter: ``MRDevice.step`` from Python and the
  device's compiled step (``MRDevice.compiled``) from a numba loop [us/step];
* the same at a constant current against ``table.model(I).torque`` (the model's own
  kernel: the price of following a current law);
* ``MRDevice.step`` from a Python loop [us/step] (target: <= 10 us) against the same
  2-sample-piece baseline, for every model;
* ``MRDevice.current_for`` [us/call].

Timings are the best of several runs; the machine is shared, so expect noise.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from mrid.device import law_arrays
from mrid.models import spencer_1997_params
from mrid.models.bouc_wen import step_z
from mrid.tables import ParameterTable, seed_table

ETA = 190.0  # Spencer et al. (1997)'s command filter [1/s]


def best(fn, repeat=5):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def record(n, fs=10000.0):
    t = np.arange(n) / fs
    x = 0.1 * np.sin(2 * np.pi * 1.0 * t) + 0.01 * np.sin(2 * np.pi * 13.0 * t)
    v = np.gradient(x, t, edge_order=2)
    cur = 0.5 + 0.45 * np.sin(2 * np.pi * 3.0 * t)
    return t, x, v, cur


def pieces_baseline(table, t, x, v, cur):
    """Before mrid.device: one model per sample, torque on 2-sample pieces, z carried by hand."""
    out = np.empty_like(x)
    z = 0.0
    out[0] = table.model(cur[0]).torque(t[:1], x[:1], velocity=v[:1])[0]
    for k in range(1, x.size):
        m = table.model(cur[k])
        out[k] = m.torque(t[k - 1:k + 1], x[k - 1:k + 1], velocity=v[k - 1:k + 1], z0=z)[1]
        z = m.z(x[k - 1:k + 1], z0=z)[1]
    return out


@njit(cache=True)
def plain_filtered_bouc_wen(out, t, x, v, cmd, eta, knots, coef):
    """The reference: Bouc-Wen n = 2 under a filtered command, written for this model alone.

    Rows of ``coef`` in the step order (alpha, c, A, beta, gamma, n, f0): the same numbers
    as ``simulate`` (the laws at the filter's mean over the step move z, at its end give
    the output), with every parameter's cubic evaluated inline.
    """
    m = coef.shape[2]
    u, z = cmd[0], 0.0
    for i in range(x.shape[0]):
        dt = t[i] - t[i - 1] if i > 0 else 0.0
        a = eta * dt
        if a > 0.0:
            e = -math.expm1(-a)
            um, u = cmd[i] + (u - cmd[i]) * e / a, cmd[i] + (u - cmd[i]) * (1.0 - e)
        else:
            um = u
        k = min(max(np.searchsorted(knots, um, side="right") - 1, 0), m - 1)
        d = um - knots[k]
        A = ((coef[2, 0, k] * d + coef[2, 1, k]) * d + coef[2, 2, k]) * d + coef[2, 3, k]
        beta = ((coef[3, 0, k] * d + coef[3, 1, k]) * d + coef[3, 2, k]) * d + coef[3, 3, k]
        gamma = ((coef[4, 0, k] * d + coef[4, 1, k]) * d + coef[4, 2, k]) * d + coef[4, 3, k]
        if i > 0:
            zn = step_z(z, x[i] - x[i - 1], A, beta, gamma)
            bound = max(abs(z), math.sqrt(A / (beta + gamma)))
            z = min(max(zn, -bound), bound)
        k = min(max(np.searchsorted(knots, u, side="right") - 1, 0), m - 1)
        d = u - knots[k]
        alpha = ((coef[0, 0, k] * d + coef[0, 1, k]) * d + coef[0, 2, k]) * d + coef[0, 3, k]
        c = ((coef[1, 0, k] * d + coef[1, 1, k]) * d + coef[1, 2, k]) * d + coef[1, 3, k]
        f0 = ((coef[6, 0, k] * d + coef[6, 1, k]) * d + coef[6, 2, k]) * d + coef[6, 3, k]
        out[i] = c * v[i] + alpha * z + f0


@njit(cache=True)
def compiled_steps(step, model_step, head, state, p_state, p_out, knots, coef, vary, eta, t, x, v, cur):
    """A user's numba loop over the device's compiled step (docs/api.md)."""
    for k in range(1, x.shape[0]):
        step(model_step, head, state, p_state, p_out, knots, coef, vary, x[k], v[k], cur[k], eta, t[k] - t[k - 1])


def steps(device, t, x, v, cur):
    step = device.step
    for k in range(1, x.size):
        step(x[k], v[k], cur[k], t[k] - t[k - 1])


def other_tables():
    cur = np.array([0.0, 0.5, 1.0])
    g = 1.0 + 2.0 * cur
    rows = [spencer_1997_params(u) for u in cur]
    return {
        "spencer": ParameterTable("spencer", cur, {k: [r[k] for r in rows] for k in rows[0]}, kind="linear"),
        "dahl": ParameterTable("dahl", cur, {"k": [50.0] * 3, "c": 0.2 * g, "f_d": 2.0 * g, "f0": [0.1] * 3,
                                             "sigma": [80.0] * 3}),
        "bingham": ParameterTable("bingham", cur, {"f_c": 2.0 * g, "c0": 0.3 * g, "f0": [0.0] * 3,
                                                   "v_smooth": [0.02] * 3}),
        "tanh": ParameterTable("tanh", cur, {"c": 0.2 * g, "k": [10.0] * 3, "alpha": 1.5 * g, "beta": [8.0] * 3,
                                             "delta": [0.4] * 3, "f0": [0.0] * 3}),
    }


def main() -> None:
    table = seed_table()
    t, x, v, cur = record(1_000_000)
    table.simulate(t[:100], x[:100], cur[:100], velocity=v[:100])  # compile / load the cache
    sim = best(lambda: table.simulate(t, x, cur, velocity=v))
    nb = 20_000
    base = best(lambda: pieces_baseline(table, t[:nb], x[:nb], v[:nb], cur[:nb]), repeat=2) * x.size / nb
    ref = pieces_baseline(table, t[:nb], x[:nb], v[:nb], cur[:nb])
    err = np.max(np.abs(table.simulate(t[:nb], x[:nb], cur[:nb], velocity=v[:nb]) - ref)) / np.max(np.abs(ref))
    print(f"simulate, 1e6 samples, current changing every sample: {sim * 1e3:8.1f} ms   (target <= 50 ms)")
    print(f"  baseline, model(I).torque on 2-sample pieces:   {base * 1e3:8.0f} ms   ratio {base / sim:7.0f}x"
          f"   (max relative difference {err:.1e})")
    model = table.model(0.5)
    const = best(lambda: table.simulate(t, x, 0.5, velocity=v))
    own = best(lambda: model.torque(t, x, velocity=v))
    print(f"simulate, 1e6 samples, constant current:          {const * 1e3:8.1f} ms   "
          f"model(0.5).torque {own * 1e3:.1f} ms (ratio {const / own:.2f})")
    print(f"  varying current against the model's own constant-current kernel: ratio {sim / own:.2f}")

    laws = law_arrays(table)
    plain = np.empty_like(x)
    plain_filtered_bouc_wen(plain[:100], t[:100], x[:100], v[:100], cur[:100], ETA, laws.knots, laws.coef)
    table.simulate(t[:100], x[:100], cur[:100], velocity=v[:100], command_filter=ETA)
    filt = best(lambda: table.simulate(t, x, cur, velocity=v, command_filter=ETA))
    ref = best(lambda: plain_filtered_bouc_wen(plain, t, x, v, cur, ETA, laws.knots, laws.coef))
    err = np.max(np.abs(table.simulate(t, x, cur, velocity=v, command_filter=ETA) - plain)) / np.max(np.abs(plain))
    print(f"simulate, 1e6 samples, varying command, filter:   {filt * 1e3:8.1f} ms   (target <= 50 ms)")
    print(f"  plain compiled loop for this one model:         {ref * 1e3:8.1f} ms   ratio {filt / ref:7.2f}"
          f"   (max relative difference {err:.1e})")

    n = 100_000
    dev = table.device(displacement=x[0])
    steps(dev, t[:100], x[:100], v[:100], cur[:100])
    per = best(lambda: steps(dev, t[:n], x[:n], v[:n], cur[:n]), repeat=3) / (n - 1)
    nb = 5000
    base = best(lambda: pieces_baseline(table, t[:nb], x[:nb], v[:nb], cur[:nb]), repeat=2) / nb
    print(f"MRDevice.step from a Python loop, bouc-wen:       {per * 1e6:8.2f} us   (target <= 10 us)")
    print(f"  baseline, 2-sample pieces carrying z by hand:  {base * 1e6:8.2f} us   ratio {base / per:7.1f}x")
    dev = table.device(displacement=x[0], command_filter=ETA)
    steps(dev, t[:100], x[:100], v[:100], cur[:100])
    per_f = best(lambda: steps(dev, t[:n], x[:n], v[:n], cur[:n]), repeat=3) / (n - 1)
    comp = dev.compiled
    compiled_steps(*comp, t[:100], x[:100], v[:100], cur[:100])
    per_c = best(lambda: compiled_steps(*comp, t, x, v, cur)) / (x.size - 1)
    print(f"MRDevice.step from a Python loop, filter:         {per_f * 1e6:8.2f} us")
    print(f"  the compiled step from a numba loop, filter:   {per_c * 1e9:8.1f} ns   "
          f"(simulate: {filt / x.size * 1e9:.1f} ns/sample)")
    for name, tab in other_tables().items():
        xs = x[:n] * (0.1 if name == "spencer" else 1.0)
        vs = v[:n] * (0.1 if name == "spencer" else 1.0)
        d = tab.device(displacement=xs[0])
        steps(d, t[:100], xs[:100], vs[:100], cur[:100])
        per = best(lambda d=d, xs=xs, vs=vs: steps(d, t[:n], xs, vs, cur[:n]), repeat=3) / (n - 1)
        print(f"MRDevice.step from a Python loop, {name:<8s}:       {per * 1e6:8.2f} us")

    dev = table.device(displacement=x[0])
    dev.step(x[1], v[1], 0.5, t[1])
    m = 2000
    inv = best(lambda: [dev.current_for(3.0, x[2], v[2], t[1]) for _ in range(m)], repeat=3) / m
    print(f"MRDevice.current_for, bouc-wen (exact cubic):     {inv * 1e6:8.1f} us")
    sp = other_tables()["spencer"].device()
    sp.step(0.001, 0.01, 0.5, 1e-4)
    m = 200
    inv = best(lambda: [sp.current_for(500.0, 0.0011, 0.01, 1e-4) for _ in range(m)], repeat=3) / m
    print(f"MRDevice.current_for, spencer (bracketed solve):  {inv * 1e6:8.1f} us")


if __name__ == "__main__":
    main()
