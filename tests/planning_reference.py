"""References for the planning tests and ``benchmarks/bench_plan.py``.

* A synthetic Bouc-Wen damper whose shape changes with current, and a deliberately poor
  training set (one amplitude, two frequencies) that leaves it loosely fixed.
* :func:`brute_force_plan`: the greedy D-optimal choice recomputed from scratch, with
  central differences of the model's own output.
"""

from __future__ import annotations

import math

import numpy as np

from mrid.loops import LoopRecord, RecordSet
from mrid.models import BoucWen

CURRENTS = (0.0, 0.25, 0.5, 0.75, 1.0)  # [A]
#: per current: alpha [N/m], c [N*s/m], beta [m^-2], gamma [m^-2] (A = 1, n = 2, f0 = 0):
#: yield displacements 1/sqrt(beta + gamma) from 7.1 to 3.5 mm, yield forces 100-800 N,
#: the shape ratio gamma/beta from 1 to 2
TRUTH = {"alpha": (1.4e4, 4.0e4, 8.0e4, 1.5e5, 2.3e5), "c": (500.0, 1000.0, 1500.0, 2000.0, 2500.0),
         "beta": (1.0e4, 1.3e4, 1.6e4, 2.1e4, 2.7e4), "gamma": (1.0e4, 1.6e4, 2.4e4, 3.6e4, 5.4e4)}
#: the poor training set: 2 mm at 1 and 2 Hz (peak 25 mm/s), below the yield displacement at every current
TRAINING = ((0.002, 1.0), (0.002, 2.0))
#: the candidate grid: amplitudes [m] x frequencies [Hz] x CURRENTS
GRID = {"amplitude": [0.001, 0.002, 0.003, 0.005, 0.008, 0.012], "frequency": [0.5, 1.0, 2.0, 3.0],
        "current": list(CURRENTS)}
#: held out: 1.5 x the training peak velocity (8 mm at 0.75 Hz: 38 mm/s), at every current
HELD_OUT = (0.008, 0.75)
#: noise [1]: standard deviation over the clean force's peak-to-peak, per current (2 mm training test)
NOISE = 0.01
FIT = {"per_current": ["beta", "gamma"]}


def device(g: int) -> BoucWen:
    """The true damper at CURRENTS[g]."""
    return BoucWen(alpha=TRUTH["alpha"][g], c=TRUTH["c"][g], A=1.0, beta=TRUTH["beta"][g],
                   gamma=TRUTH["gamma"][g], n=2.0, f0=0.0)


def sine(amplitude: float, frequency: float, g: int, *, cycles: float = 4.0, fs: float = 400.0):
    """(time [s], displacement [m], velocity [m/s], clean force [N]) of one sine test at CURRENTS[g]."""
    t = np.arange(0.0, cycles / frequency, 1.0 / (fs * max(frequency, 1.0)))
    w = 2.0 * np.pi * frequency
    x, v = amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)
    return t, x, v, device(g).force(t, x, velocity=v)


def noise_level(g: int) -> float:
    """Force noise at CURRENTS[g] [N]: NOISE x the peak-to-peak of the first training test there."""
    return NOISE * float(np.ptp(sine(*TRAINING[0], g)[3]))


def records(tests=TRAINING, *, currents=None, seed: int = 0) -> RecordSet:
    """Noisy records of ``tests`` ((amplitude, frequency) pairs) at every current, or of
    (amplitude, frequency, current) triples when ``currents`` is False."""
    rng = np.random.default_rng(seed)
    triples = [(a, f, i) for i in CURRENTS for a, f in tests] if currents is None else list(tests)
    out = []
    for k, (a, f, i) in enumerate(triples):
        g = CURRENTS.index(i)
        t, x, v, y = sine(a, f, g)
        out.append(LoopRecord(t, x, y + rng.normal(0.0, noise_level(g), y.size), float(i), kind="linear",
                              velocity=v, test=f"{a * 1e3:g}mm{f:g}Hz{i:g}A#{k}", frequency=f, amplitude=a))
    return RecordSet(out)


def held_out_error(table) -> float:
    """RMS over currents of the NRMSE of ``table``'s prediction of the held-out test against the clean force [1]."""
    errs = []
    for g, i in enumerate(CURRENTS):
        t, x, v, y = sine(*HELD_OUT, g)
        p = table.model(i, envelope=False).force(t, x, velocity=v)
        used = t >= 1.0 / HELD_OUT[1]  # after the first cycle (the state's start)
        errs.append(np.sqrt(np.mean((p[used] - y[used]) ** 2)) / np.ptp(y[used]))
    return float(np.sqrt(np.mean(np.square(errs))))


def per_current_relative_se(fit) -> float:
    """Mean relative standard error of the per-current values (alpha, c, beta, gamma) [1]."""
    rel = [fit.stderr[n] / np.abs(fit.values[n]) for n in ("alpha", "c", "beta", "gamma")]
    return float(np.mean(np.concatenate(rel)))


def grid_triples() -> list[tuple[float, float, float]]:
    """Every (amplitude [m], frequency [Hz], current [A]) of GRID."""
    return [(a, f, i) for i in GRID["current"] for a in GRID["amplitude"] for f in GRID["frequency"]]


def refit_with(training, extra, seed: int):
    """The fit of the training records plus ``extra`` tests ((amplitude, frequency, current) triples),
    simulated with noise: (mean relative standard error of the per-current values [1], held-out error [1])."""
    import mrid

    new = mrid.RecordSet(list(training) + list(records(extra, currents=False, seed=seed)))
    fit = mrid.fit_global(new, **FIT)
    return per_current_relative_se(fit), held_out_error(fit.table())


def compare_with_random(n_random: int = 20, seed: int = 1, objective=None) -> dict:
    """The plan's top 3 against ``n_random`` random 3-test picks from GRID, each simulated with noise and refitted.

    Returns the training fit's figures (``se0``, ``held0``), the plan's picks and figures (``plan``,
    ``plan_se``, ``plan_held``) and the random picks' (``random_se``, ``random_held``: lists) [1].
    """
    import warnings

    import mrid
    from mrid.envelope import EnvelopeWarning
    from mrid.planning import make_plan

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # the extra tests leave the training envelope, by design
        training = records()
        fit = mrid.fit_global(training, **FIT)
        table = fit.table()
        plan = make_plan(table, training, candidates=GRID, budget=3, objective=objective)
        top = [(r["amplitude"], r["frequency"], r["current"]) for r in plan.rows]
        plan_se, plan_held = refit_with(training, top, seed=100)
        rng = np.random.default_rng(seed)
        grid = grid_triples()
        random_se, random_held, picks = [], [], []
        for k in range(n_random):
            pick = [grid[j] for j in rng.choice(len(grid), 3, replace=False)]
            se, held = refit_with(training, pick, seed=200 + k)
            random_se.append(se)
            random_held.append(held)
            picks.append(pick)
    return {"se0": per_current_relative_se(fit), "held0": held_out_error(table), "plan": top, "plan_se": plan_se,
            "plan_held": plan_held, "random": picks, "random_se": random_se, "random_held": random_held}


def brute_force_plan(table, records, candidates, budget: int = 3) -> list[tuple[int, float]]:
    """The greedy D-optimal choice of ``budget`` of ``candidates`` recomputed from scratch: every
    record and candidate simulated by the table's model (``torque``), differentiated by central
    differences in every free value, the fit's weights and s^2 assembled by hand.

    Returns [(candidate index, gain [nats])] in the order chosen.
    """
    from mrid.fitting.problem import prepare_records
    from mrid.loops import LoopRecord
    from mrid.planning import PRIOR_RELATIVE_SD, SIM_CYCLES, SIM_SAMPLES_PER_CYCLE

    fit = table.metadata["fit"]
    prepared, currents = prepare_records(records)
    shared = [n for n in fit["shared"] if n not in fit["fixed"]]
    per = [n for n in table.parameter_names if n not in fit["shared"] and n not in fit["fixed"]]
    slots = [(n, None) for n in shared] + [(n, g) for n in per for g in range(currents.size)]
    value = np.array([table.values[n][0 if g is None else g] for n, g in slots])
    ref = np.fmax(np.abs(value), [table.stderr[n][0 if g is None else g] for n, g in slots])

    def output(r, g, x):
        params = {n: float(table.values[n][g]) for n in table.parameter_names}
        params.update({n: v for (n, h), v in zip(slots, x, strict=True) if h is None or h == g})
        return table.model_class(**params).torque(r.time, r.displacement, velocity=r.velocity)[r.used]

    def jacobian(r, g):  # columns in relative units (d output / d value * reference)
        cols = []
        for k, (_, h) in enumerate(slots):
            if h not in (None, g):
                cols.append(np.zeros(r.n_used))
                continue
            up, down = value.copy(), value.copy()
            up[k] += 1e-6 * ref[k]
            down[k] -= 1e-6 * ref[k]
            cols.append((output(r, g, up) - output(r, g, down)) / 2e-6)
        return np.array(cols).T

    matrix, ssr, n = np.zeros((len(slots), len(slots))), 0.0, 0
    for r in prepared:
        w = 1.0 / (np.ptp(r.load[r.used]) * math.sqrt(r.n_used))
        j = w * jacobian(r, r.group)
        matrix += j.T @ j
        ssr += float(np.sum((w * (r.load[r.used] - output(r, r.group, value))) ** 2))
        n += r.n_used
    length = float(np.median([r.n_used for r in prepared]))
    blocks = []
    for c in candidates:
        n_sim = int(math.ceil((0.75 + SIM_CYCLES + 0.25) * SIM_SAMPLES_PER_CYCLE)) + 1
        t = np.arange(n_sim) / (c.frequency * SIM_SAMPLES_PER_CYCLE)
        w0 = 2 * math.pi * c.frequency
        rec = LoopRecord(t, c.amplitude * np.sin(w0 * t), np.sin(w0 * t), c.current, table.kind,
                         c.amplitude * w0 * np.cos(w0 * t), frequency=c.frequency)
        (r,), _ = prepare_records([rec])
        g = int(np.flatnonzero(np.isclose(currents, c.current))[0])
        ptp = float(np.ptp(output(r, g, value)))
        j = jacobian(r, g) / (ptp * math.sqrt(r.n_used))
        blocks.append((j.T @ j, (table.quality["rmse"][g] / ptp) ** 2))

    def logdet(m, s, k):
        info = m / (s / (k - len(slots))) + np.eye(len(slots)) / PRIOR_RELATIVE_SD**2
        return np.linalg.slogdet(info)[1]

    picked, left = [], list(range(len(candidates)))
    for _ in range(budget):
        now = logdet(matrix, ssr, n)
        gains = {k: 0.5 * (logdet(matrix + blocks[k][0], ssr + blocks[k][1], n + length) - now) for k in left}
        best = max(gains, key=gains.get)
        picked.append((best, gains[best]))
        matrix, ssr, n = matrix + blocks[best][0], ssr + blocks[best][1], n + length
        left.remove(best)
    return picked
