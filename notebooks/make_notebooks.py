"""Write the example notebooks (without outputs) from the cell sources below.

Run ``python notebooks/make_notebooks.py`` after editing; the test suite
(``tests/test_notebooks.py``) executes every notebook top to bottom on the bundled
data.  Outputs are never committed.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SEED = [
    ("md", """# 1. Characterising the seed MR gearbox

The bundled dataset `seed_gearbox` is a 5:1 MR planetary gearbox driven at 1 Hz and
10 deg amplitude at seven coil currents (0-1 A), **synthesised from the seed paper's
Table 1** (text-order reading of its constants, displacement in rad) with 1 % noise.
It is "a device with Table 1's parameters", not a reconstruction of the paper's Fig. 3
(see `datasets/seed_gearbox/README.md`).  This notebook looks at the loops first and
then at the numbers: energy dissipated per cycle (EDC) and equivalent damping C_eq
(seed Eq. 1)."""),
    ("code", """import matplotlib.pyplot as plt
import numpy as np

import mrid
from mrid import plotting

records = mrid.load_seed_gearbox()
records"""),
    ("md", "Every record is one test at one current; units are SI and kept in the record."),
    ("code", """for r in records:
    dt = np.median(np.diff(r.time))
    print(f"{r.test:10s} {r.current:4.2f} A  {r.n_samples} samples at {1 / dt:.0f} Hz, "
          f"peak torque {np.max(np.abs(r.load)):.3f} N*m")
records[0].units"""),
    ("md", """## Raw signals

Displacement and torque of the 0 A and 1 A records against time: the first cycle
is a transient (the hysteretic state starts at zero) and is excluded from the energy."""),
    ("code", """fig, (ax_x, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(8, 4.5), layout="constrained")
for r in (records[0], records[-1]):
    ax_x.plot(r.time, r.displacement, lw=0.8, label=f"{r.current:g} A")
    ax_f.plot(r.time, r.load, lw=0.6, label=f"{r.current:g} A")
ax_x.set_ylabel("displacement [rad]")
ax_f.set_ylabel("torque [N*m]")
ax_f.set_xlabel("time [s]")
ax_x.legend();"""),
    ("md", "## Cycles\n\n`segment_cycles` finds the cycles and says which it leaves out and why."),
    ("code", """seg = mrid.segment_cycles(records[0])
print(seg.report())"""),
    ("md", """## Damping table (seed Eq. 1)

EDC is the shoelace area of each steady loop; C_eq = EDC / (2 pi^2 f A^2) with the
measured amplitude A.  The spread is the standard deviation over the steady cycles."""),
    ("code", """damping = mrid.damping_table(records)
print(damping.report())"""),
    ("code", """df = damping.to_pandas()
df[["test", "current", "edc", "edc_std", "ceq", "ceq_std"]]"""),
    ("code", "plotting.plot_damping(damping);"),
    ("md", """## Torque-velocity loops

The MR device's signature: a steep pre-yield branch through zero velocity and two
post-yield branches whose level rises with current."""),
    ("code", "plotting.plot_velocity_loops(records);"),
    ("md", """## How much does the current change the device?"""),
    ("code", """ceq = damping.column("ceq")
cur = damping.column("current")
peak = np.array([np.max(np.abs(r.load)) for r in records])
print(f"C_eq: {ceq[0]:.3f} -> {ceq[-1]:.3f} N*m*s/rad (x{ceq[-1] / ceq[0]:.2f}) from {cur[0]:g} to {cur[-1]:g} A")
print(f"peak torque: {peak[0]:.3f} -> {peak[-1]:.3f} N*m (x{peak[-1] / peak[0]:.2f})")
print("The seed paper states 2.68 -> 5.17 N*m*s/rad and 4.58 -> 9.55 N*m for its device (Section 2.2);")
print("Table 1's parameters do not reproduce those figures (docs/reproduction.md), and this dataset")
print("follows Table 1.")
assert np.all(np.diff(ceq) > 0)"""),
]

UTFSM = [
    ("md", """# 2. Identifying the real UTFSM MR damper: Bouc-Wen and Spencer

The bundled `mr_damper_utfsm` dataset holds 30 measured tests of a linear MR damper
(force in N, displacement in m) at five currents (0-1 A) and six amplitude/frequency
combinations (licence in `src/mrid/data/mr_damper_utfsm.LICENSE`).

We fit each model on **three test conditions** and score the fitted parameter table
with `predict` on the **held-out conditions** the fit never saw.  To keep the notebook
quick (well under a minute), the fit sees the first four cycles of each training test,
decimated to 100 samples per cycle (`samples_per_cycle`); the prediction runs on the
full-length, full-rate held-out data."""),
    ("code", """import time

import numpy as np
import pandas as pd

import mrid
from mrid import plotting

records = mrid.load_utfsm()
print(records)
print(", ".join(r.test for r in records))"""),
    ("md", """Test names read `<amplitude>mm<frequency>Hz<current>A` with `x` for the decimal
point (`25mm0x25Hz0x5A`: 25 mm, 0.25 Hz, 0.5 A)."""),
    ("code", """TRAIN = ("10mm1Hz", "25mm0x25Hz", "5mm3Hz")


def first_cycles(r, n=4):
    \"\"\"The record's first n cycles (r.frequency [Hz] is known from the file).\"\"\"
    k = np.searchsorted(r.time, r.time[0] + n / r.frequency)
    return r.with_(time=r.time[:k], displacement=r.displacement[:k], load=r.load[:k],
                   velocity=None if r.velocity is None else r.velocity[:k])


train = mrid.RecordSet([first_cycles(r) for r in records if r.test.startswith(TRAIN)], records.metadata)
held_out = mrid.RecordSet([r for r in records if not r.test.startswith(TRAIN)], records.metadata)
print(f"fit on {len(train)} records ({sum(r.n_samples for r in train)} samples), "
      f"score on {len(held_out)} held-out records ({sum(r.n_samples for r in held_out)} samples)")"""),
    ("md", "## The loops first"),
    ("code", "plotting.plot_velocity_loops(train.select(current=1.0));"),
    ("md", """The test rig's nominal frequencies are 1.6-2 % below the measured cycles' (see
`docs/formats.md`), so C_eq uses the measured frequency here."""),
    ("code", """damping = mrid.damping_table(train, frequency_from="cycles")
plotting.plot_damping(damping);"""),
    ("md", """## Bouc-Wen

Gauge A = 1 and n = 2 are fixed (A and alpha cannot both be identified, Ma et al.
2004); A, beta, gamma are shared by all currents, alpha and c vary with current."""),
    ("code", """t0 = time.perf_counter()
bw = mrid.fit_global(train, "bouc-wen", samples_per_cycle=100)
print(f"{time.perf_counter() - t0:.1f} s")
print(bw.fit_report())"""),
    ("code", "plotting.plot_parameters(bw);"),
    ("md", """## Spencer

Spencer's phenomenological model (two dampers, a spring and a Bouc-Wen element)
starts from a quick Bouc-Wen fit of the same loops."""),
    ("code", """t0 = time.perf_counter()
sp = mrid.fit_global(train, "spencer", samples_per_cycle=100, n_starts=1)
print(f"{time.perf_counter() - t0:.1f} s")
print(sp.fit_report())"""),
    ("code", "plotting.plot_fit(sp, max_columns=5);"),
    ("md", """## Held-out tests

`predict` runs each table's model on the held-out displacement histories (at the
full sampling rate) and scores RMSE / max|measured force|."""),
    ("code", """import warnings

rows = []
predictions = {}
for name, fit in (("Bouc-Wen", bw), ("Spencer", sp)):
    with warnings.catch_warnings(record=True) as outside:  # held-out excitations leave the fitted envelope
        warnings.simplefilter("always", mrid.EnvelopeWarning)
        pred = mrid.predict(fit.table(), held_out)
    print(f"{name}: {len(outside)} held-out record(s) outside the fitted operating envelope")
    predictions[name] = pred
    rows.append({"model": name,
                 "train RMSE/max [%]": 100 * np.mean([r.rmse_over_max for r in fit.records]),
                 "held-out RMSE/max [%]": 100 * np.mean([r.rmse_over_max for r in pred.records]),
                 "held-out NRMSE [%]": 100 * np.sqrt(np.mean([r.nrmse ** 2 for r in pred.records]))})
scores = pd.DataFrame(rows).set_index("model")
scores.round(2)"""),
    ("code", """print(predictions["Spencer"].report())"""),
    ("code", """plotting.plot_fit(predictions["Spencer"], kind="linear", max_columns=5);"""),
    ("code", """plotting.plot_residuals(predictions["Bouc-Wen"], kind="linear", max_columns=1);"""),
    ("md", """Spencer's extra low-velocity branch (the roll-off near zero velocity) lowers the
error both on the fitted and on the held-out tests; both models generalise to
amplitudes and frequencies they were not fitted on with a modest loss."""),
    ("code", """assert scores.loc["Spencer", "held-out RMSE/max [%]"] < scores.loc["Bouc-Wen", "held-out RMSE/max [%]"]
assert scores["held-out RMSE/max [%]"].max() < 25"""),
    ("md", """## Faster than anything fitted: the thesis' 126 mm/s tests

The same damper was also driven at 5 mm / 4 Hz and 10 mm / 2 Hz (126 mm/s nominal peak
velocity, against 88 mm/s at most in the 30 tests above), at the same five currents.
`mrid.load_utfsm_fast()` holds these ten records; no fit here or in `docs/` ever sees
them.  Every UTFSM record declares the moving average the author applied to it (a tenth
of its period, `metadata["moving_average"]`), and `fit_global` and `predict` pass the
model's output through the same filter (`docs/fitting.md`)."""),
    ("code", """fast = mrid.load_utfsm_fast()
print({r.test: r.metadata["moving_average"] for r in fast})
with warnings.catch_warnings():
    warnings.simplefilter("ignore", mrid.EnvelopeWarning)  # 1.3x the fitted velocity: known
    unseen = mrid.predict(sp.table(), fast)
print(unseen.report())"""),
    ("code", """assert np.mean([r.rmse_over_max for r in unseen.records]) < 0.12"""),
]

CLOSED = [
    ("md", """# 3. Closed-loop validation and a controller sweep

The seed's robotic arm (Eq. 4-8) with the MR gearbox, under PID, PID+VD (large
damping while moving) and PID+IVD (large damping only when moving away from the
target).  First the seed's own Table 1, then a table fitted to the bundled seed
loops, then a sweep of the controller through `mrid.validation.sweep`."""),
    ("code", """import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import mrid
from mrid import plotting
from mrid.validation import compare_paper, run_scenarios, simulate, sweep
from mrid.validation.conventions import preset_options"""),
    ("md", """## The seed's Table 1

The `seed` preset is the reading of the paper's unstated units closest to its
Table 2 (see `docs/validation.md`); no reading reproduces Table 2 exactly, so the
comparison reports which of the seed's claims hold."""),
    ("code", """seed_results = run_scenarios(None, "all", preset="seed", record_every=10)  # traces at 1 kHz
print(seed_results.table2())"""),
    ("code", "print(compare_paper(seed_results).to_text())"),
    ("code", "plotting.plot_closed_loop(seed_results);"),
    ("md", """## A fitted table

Fit Bouc-Wen to the bundled seed loops and run the same scenarios.  The dataset is
Table 1's text-order reading in rad, so under the all-SI preset the fitted table
must reproduce Table 1's closed loop: identification and validation agree end to
end."""),
    ("code", """fit = mrid.fit_global(mrid.load_seed_gearbox())
table = fit.table()
print(table.report())"""),
    ("md", """The stair and pick-and-place moves sweep about twice the angle span of the seed
loops (10 deg amplitude), so the fitted table says the arm leaves its operating
envelope there: the closed loop extrapolates the model.  The warnings are shown once
here and then silenced."""),
    ("code", """import warnings

with warnings.catch_warnings(record=True) as outside:
    warnings.simplefilter("always", mrid.EnvelopeWarning)
    fitted = run_scenarios(table, "all", preset="si", record_every=10)
for w in outside:
    print(w.message)
warnings.simplefilter("ignore", mrid.EnvelopeWarning)  # said once above"""),
    ("code", """reference = run_scenarios(None, "all", preset="si", record_every=10)
cmp = pd.DataFrame({
    "fitted overshoot [deg]": [r["overshoot_deg"] for r in fitted.records()],
    "Table 1 overshoot [deg]": [r["overshoot_deg"] for r in reference.records()],
    "fitted energy [J]": [r["energy_j"] for r in fitted.records()],
    "Table 1 energy [J]": [r["energy_j"] for r in reference.records()],
}, index=pd.MultiIndex.from_tuples([(r["scenario"], r["mode"]) for r in fitted.records()]))
cmp.round(3)"""),
    ("code", """np.testing.assert_allclose(cmp["fitted energy [J]"], cmp["Table 1 energy [J]"], rtol=0.02)"""),
    ("md", "The same fitted table under the `seed` preset (PID error in degrees):"),
    ("code", """fitted_seed = run_scenarios(table, "all", preset="seed", record_every=10)
print(fitted_seed.table2())
plotting.plot_closed_loop(fitted_seed);"""),
    ("md", """## One response in detail

`simulate` returns a response object with SI time series and metrics."""),
    ("code", """# the seed preset's controller conventions; its Table 1 reading does not apply to an SI table
controller_conventions = {k: v for k, v in preset_options("seed").items() if k not in ("reading", "gearbox_units")}
resp = simulate(table, "step", "PID+IVD", **controller_conventions)
print(resp.metrics.to_dict())
resp.to_pandas().iloc[::5000]  # every 0.5 s"""),
    ("md", """## Controller sweep

Proportional gain against the large-damping current for PID+IVD on the step
(seed Table 1, `seed` preset): 64 cases in one parallel kernel call."""),
    ("code", """grid = {"kp": list(np.linspace(1.0, 5.0, 8)), "current_large": list(np.linspace(0.3, 1.0, 8))}
df = sweep(None, "step", "PID+IVD", grid=grid, errors="flag", **preset_options("seed"))
df[["kp", "current_large", "overshoot_deg", "settling_s", "energy_j", "status"]].head()"""),
    ("code", """overshoot = df.pivot(index="current_large", columns="kp", values="overshoot_deg")
fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
im = ax.pcolormesh(overshoot.columns, overshoot.index, overshoot.values, shading="nearest", cmap="magma")
fig.colorbar(im, ax=ax, label="overshoot [deg]")
ax.set_xlabel("kp [N*m/deg]")
ax.set_ylabel("large-damping current [A]")
ax.set_title("PID+IVD step: overshoot");"""),
    ("code", """best = df.loc[df["overshoot_deg"].idxmin()]
print(f"lowest overshoot {best.overshoot_deg:.2f} deg at kp = {best.kp:.2f}, "
      f"current_large = {best.current_large:.2f} A")
assert (df["status"] == "ok").all()"""),
]

SEMI_ACTIVE = [
    ("md", """# 4. Semi-active control with the fitted gearbox in python-control

The gearbox fitted to the bundled seed loops couples an inertia on a torsional spring
to a base that rotates sinusoidally (a rotary quarter-car: the base is the road, the
inertia the body).  `table.to_iosys()` turns the fitted, current-dependent Bouc-Wen
model into a python-control `NonlinearIOSystem` (inputs displacement, velocity,
current; output load; state z), which `control.interconnect` closes with the
mechanics and a semi-active law.  Units: rad, rad/s, N*m, A, s."""),
    ("code", """import control
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import mrid

table = mrid.fit_global(mrid.load_seed_gearbox()).table()
gearbox = table.to_iosys(name="gearbox", clamp=True)
gearbox"""),
    ("md", """The mechanics: ``J phi'' = -k (phi - base) - T``, with the gearbox torque T acting on
the relative rotation.  The law is on-off skyhook (the large current when the absolute
velocity and the relative velocity have the same sign, i.e. when the dissipative
device can push the way a damper to the sky would), smoothed over 1e-3 rad^2/s^2 so
the ODE solver sees a continuous input."""),
    ("code", """J, k_spring, i_max = 0.05, 20.0, 1.0          # [kg*m^2], [N*m/rad], [A]


def arm_update(t, x, u, params):
    phi, omega = x
    base, base_velocity, load = u
    return [omega, (-k_spring * (phi - base) - load) / J]


def arm_output(t, x, u, params):
    phi, omega = x
    base, base_velocity, load = u
    return [phi, omega, phi - base, omega - base_velocity, (-k_spring * (phi - base) - load) / J]


arm = control.nlsys(arm_update, arm_output, name="arm", inputs=["base", "base_velocity", "load"],
                    outputs=["phi", "omega", "displacement", "velocity", "acceleration"], states=["phi", "omega"])


def controller(law):
    if law == "skyhook":
        def current(t, x, u, params):
            omega, relative_velocity = u
            return [i_max * 0.5 * (1.0 + np.tanh(omega * relative_velocity / 1e-3))]
    else:
        def current(t, x, u, params):
            return [float(law)]
    return control.nlsys(None, current, name="law", inputs=["omega", "velocity"], outputs=["current"])


def closed_loop(law):
    return control.interconnect([arm, gearbox, controller(law)], inplist=["base", "base_velocity"],
                                outlist=["phi", "acceleration", "current", "load"])


closed_loop("skyhook")"""),
    ("code", """t = np.arange(0.0, 4.0, 1e-3)
f = 3.0                                           # base frequency [Hz], near resonance (3.2 Hz)
base = 0.2 * np.sin(2 * np.pi * f * t)
base_velocity = 0.2 * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
responses = {}
for law in (0.0, 1.0, "skyhook"):
    responses[law] = control.input_output_response(
        closed_loop(law), t, [base, base_velocity], X0=np.zeros(3),
        solve_ivp_method="LSODA", solve_ivp_kwargs={"max_step": 1e-3})
late = t >= 2.0
summary = pd.DataFrame({
    "RMS acceleration [rad/s^2]": {str(k): np.sqrt(np.mean(r.outputs[1][late] ** 2)) for k, r in responses.items()},
    "peak angle [deg]": {str(k): np.rad2deg(np.max(np.abs(r.outputs[0][late]))) for k, r in responses.items()},
    "mean current [A]": {str(k): np.mean(r.outputs[2][late]) for k, r in responses.items()},
})
summary.round(3)"""),
    ("code", """fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
for law, r in responses.items():
    label = "skyhook" if law == "skyhook" else f"passive {law} A"
    axes[0].plot(t, np.rad2deg(r.outputs[0]), label=label)
    axes[1].plot(t, r.outputs[3], label=label)
axes[0].set_ylabel("angle [deg]")
axes[1].set_ylabel("gearbox torque [N*m]")
axes[1].set_xlabel("time [s]")
axes[0].legend(loc="upper right")
axes[0].set_xlim(2.0, 3.0);"""),
    ("md", """## The same loop with `device.step`

A controller written as a loop steps the fitted device one sample at a time (its
hysteretic state carried inside).  The python-control result above and this loop
(semi-implicit Euler, 0.2 ms) agree."""),
    ("code", """def stepped(tab, law, dt=2e-4, duration=4.0):
    device = tab.device(clamp=True)
    n = int(round(duration / dt))
    phi = omega = 0.0
    acc = np.empty(n)
    for k in range(n):
        tk = (k + 1) * dt
        b = 0.2 * np.sin(2 * np.pi * f * tk)
        bv = 0.2 * 2 * np.pi * f * np.cos(2 * np.pi * f * tk)
        phi_next = phi + omega * dt
        rel, rel_v = phi_next - b, omega - bv
        current = i_max * 0.5 * (1.0 + np.tanh(omega * rel_v / 1e-3)) if law == "skyhook" else law
        acc[k] = (-k_spring * rel - device.step(rel, rel_v, current, dt)) / J
        omega += dt * acc[k]
        phi = phi_next
    return float(np.sqrt(np.mean(acc[n // 2:] ** 2)))


loop_rms = stepped(table, "skyhook")
ode_rms = summary.loc["skyhook", "RMS acceleration [rad/s^2]"]
print(f"skyhook RMS acceleration: python-control {ode_rms:.3f}, device.step loop {loop_rms:.3f} rad/s^2")
assert abs(loop_rms - ode_rms) <= 0.03 * ode_rms"""),
    ("md", """## How sure is it?

The table carries the fit's full parameter covariance; parameter sets drawn from it
give the spread of the closed-loop figure (here from the step loop, 20 draws)."""),
    ("code", """draws = table.sample(20, seed=0)
spread = np.array([stepped(d, "skyhook", dt=5e-4) for d in draws])
p05, p50, p95 = np.percentile(spread, [5, 50, 95])
print(f"skyhook RMS acceleration over 20 parameter sets: p05 {p05:.3f}, p50 {p50:.3f}, p95 {p95:.3f} rad/s^2")"""),
]

NOTEBOOKS = {
    "01_seed_gearbox_characterisation.ipynb": SEED,
    "02_utfsm_identification.ipynb": UTFSM,
    "03_closed_loop.ipynb": CLOSED,
    "04_semi_active_control.ipynb": SEMI_ACTIVE,
}


def build(cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    """A v4 notebook (python3 kernel) from (kind, source) pairs, without outputs."""
    nb = new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    nb.cells = [new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells]
    for k, cell in enumerate(nb.cells):  # stable ids: regenerating gives identical files
        cell.id = f"cell-{k:02d}"
    return nb


def main() -> None:
    for name, cells in NOTEBOOKS.items():
        nb = build(cells)
        nbformat.validate(nb)
        nbformat.write(nb, HERE / name)
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
