"""Generate ``docs/reproduction.md``: the seed's Table 2 beside mrid's closed-loop numbers.

Run from the repository root::

    python docs/make_reproduction_report.py            # writes docs/reproduction.md

It explores every combination of the conventions the seed leaves open (Table 1
reading x PID error unit x friction-compensation unit x gearbox displacement unit x
Eq. 4 form x settling-band reference), together with the open trajectory details
(pick-and-place start, stair levels, disturbance pulse), with the batch API
(:func:`mrid.validation.sweep`), ranks them by their mean deviation from Table 2,
checks the seed's claims under each, and writes the report.  Nothing in the report is
typed by hand except the explanations, which quote the computed numbers.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from mrid import __version__, seed
from mrid.tables import ParameterTable
from mrid.validation import MODES, compare_paper, run_scenarios, sweep
from mrid.validation.conventions import PRESETS
from mrid.validation.scenarios import SCENARIO_SETTINGS
from mrid.validation.simulate import seed_gearbox_table
from mrid.validation.trajectories import build

OUT = Path(__file__).with_name("reproduction.md")

CONVENTIONS = {
    "reading": ["text-order", "swapped"],
    "pid_units": ["rad", "deg"],
    "fc_units": ["rad", "deg"],
    "gearbox_units": ["rad", "deg"],
    "eq4": ["dissipative", "literal"],
    "settle_reference": ["target", "move"],
}
KEYS = list(CONVENTIONS)

#: open trajectory details: scenario -> variant name -> builder arguments
VARIANTS: dict[str, dict[str, dict]] = {
    "step": {"10 deg": {}},
    "pick-and-place": {"start 0 deg": {}, "start -10 deg": {"start_deg": -10.0}},
    "stair": {
        "+10/-10/+10/-10": {},
        "10/20/30": {"levels_deg": (10.0, 20.0, 30.0)},
        "20/40/60": {"levels_deg": (20.0, 40.0, 60.0)},
        "10/20/30/20/10/0": {"levels_deg": (10.0, 20.0, 30.0, 20.0, 10.0, 0.0)},
    },
    "disturbance": {
        f"+/-{tq:g} N*m, {1e3 * d:g} ms": {"pulse_torque": (tq, -tq), "pulse_duration": d}
        for tq in (2.0, 5.0, 10.0, 20.0)
        for d in (0.05, 0.1)
    },
}


def MotorSideTable(table, factor: float = seed.GEAR_RATIO) -> ParameterTable:  # noqa: N802
    """Table 1 with its torque referred to the motor side (alpha and c times the gear ratio).

    Not a convention mrid offers: an experiment for the report (is Table 1's torque the
    input-shaft torque?).
    """
    values = {**table.values, "alpha": table.values["alpha"] * factor, "c": table.values["c"] * factor}
    return ParameterTable(table.model_name, table.currents, values, kind=table.kind, method=table.method,
                          out_of_range=table.out_of_range, metadata={**table.metadata, "motor_side": factor})


def explore() -> pd.DataFrame:
    """Metrics of every convention combination x trajectory variant x mode (batch API)."""
    tables = {r: seed_gearbox_table(r) for r in CONVENTIONS["reading"]}
    combos = [dict(zip(KEYS, v, strict=True)) for v in itertools.product(*CONVENTIONS.values())]
    frames = []
    for scen, variants in VARIANTS.items():
        for vname, settings in variants.items():
            traj = build(scen, **settings)
            cases = []
            for combo in combos:
                for mode in MODES:
                    case = {k: v for k, v in combo.items() if k != "reading"}
                    cases.append({**case, "table": tables[combo["reading"]], "mode": mode})
            df = sweep(None, traj, "PID", cases=cases, errors="flag")
            df = df.drop(columns=["table"])
            df["reading"] = [c["reading"] for c in combos for _ in MODES]
            df["scenario"] = scen
            df["variant"] = vname
            frames.append(df)
    return pd.concat(frames, ignore_index=True)


def _dev(value: float, paper: float | None) -> float | None:
    if paper is None:
        return None
    if value is None or not math.isfinite(value):
        return 1.0
    return min(abs(value / paper - 1.0), 1.0)


def score(df: pd.DataFrame) -> pd.DataFrame:
    """Mean |relative deviation| from Table 2 per (conventions, scenario, variant)."""
    rows = []
    for key, g in df.groupby([*KEYS, "scenario", "variant"], sort=False):
        scen = key[-2]
        devs = []
        m = {}
        for _, r in g.iterrows():
            paper_os, paper_ts = seed.TABLE2[scen][r["mode"]]
            devs.append(_dev(r["overshoot_deg"], paper_os))
            d = _dev(r["settling_s"], paper_ts)
            if d is not None:
                devs.append(d)
            m[r["mode"]] = r
        rec = dict(zip([*KEYS, "scenario", "variant"], key, strict=True))
        rec["score"] = float(np.mean(devs))
        rec["devsum"] = float(np.sum(devs))
        rec["n_entries"] = len(devs)
        rec["diverged"] = any(r["status"] != "ok" for r in m.values())
        rec.update(_claims(scen, m))
        rows.append(rec)
    return pd.DataFrame(rows)


def _claims(scen: str, m: dict) -> dict:
    os_ = [m[k]["overshoot_deg"] for k in MODES]
    ts = [m[k]["settling_s"] for k in MODES]
    en = [m[k]["energy_j"] for k in MODES]
    ok = all(math.isfinite(x) for x in os_)
    out = {}
    if scen == "disturbance":
        out["equal_overshoot"] = None
        out["ivd_fastest"] = None
        out["ivd_best_disturbance"] = bool(ok and os_[2] < os_[1] and os_[2] < os_[0])
    else:
        out["equal_overshoot"] = bool(ok and abs(os_[1] - os_[2]) <= 0.01 * max(os_[1], 1e-12)
                                      and os_[1] < os_[0])
        fin = [math.isfinite(x) for x in ts]
        out["ivd_fastest"] = bool(fin[2] and all((not f) or ts[2] < t for f, t in
                                                 zip(fin[:2], ts[:2], strict=True)))
        out["ivd_best_disturbance"] = None
    out["ivd_less_energy"] = bool(math.isfinite(en[2]) and math.isfinite(en[1]) and en[2] < en[1])
    return out


def best_per_scenario(scores: pd.DataFrame) -> pd.DataFrame:
    idx = scores.groupby([*KEYS, "scenario"], sort=False)["score"].idxmin()
    return scores.loc[idx]


def ranking(best: pd.DataFrame) -> pd.DataFrame:
    claims = ["equal_overshoot", "ivd_fastest", "ivd_less_energy", "ivd_best_disturbance"]
    g = best.groupby(KEYS, sort=False)
    # weighted by entries, as PaperComparison.mean_abs_deviation (21 entries of Table 2)
    out = (g["devsum"].sum() / g["n_entries"].sum()).rename("mean_deviation").to_frame()
    for c in claims:
        out[c] = g[c].apply(lambda s: int(s.dropna().astype(bool).sum()))
    out["diverged"] = g["diverged"].any()
    return out.sort_values("mean_deviation")


def _label(combo: dict) -> str:
    fc = combo["fc_units"]
    return (f"{combo['reading']}, PID {combo['pid_units']}, k_f {fc}, gearbox "
            f"{combo['gearbox_units']}, Eq. 4 {combo['eq4']}, band of {combo['settle_reference']}")


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _f(x: float | None, digits: int = 3, missing: str = "not settled") -> str:
    return missing if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _pct(base: float, x: float) -> str:
    if not (math.isfinite(base) and math.isfinite(x)) or base == 0:
        return "NA"
    return f"{100 * (base - x) / base:.2f}%"


def table2_side_by_side(results) -> str:
    """Seed Table 2 and mrid's numbers (values and reduction proportions)."""
    rows = []
    for scen in results.scenarios:
        r = {m: results.responses[(scen, m)].metrics for m in MODES}
        p = seed.TABLE2[scen]
        os_ = [r[m].overshoot_deg for m in MODES]
        ts = [r[m].settling_s for m in MODES]
        en = [r[m].motor_energy for m in MODES]
        pos = [p[m][0] for m in MODES]
        pts = [p[m][1] for m in MODES]
        label = "overshoot [deg]" if scen in ("step", "disturbance") else "average overshoot [deg]"
        rows.append([scen, label] + [f"{a:.3f} / {_f(b, missing='not reached')}"
                                     for a, b in zip(pos, os_, strict=True)])
        rows.append(["", "reduction"] + ["NA"] + [f"{_pct(pos[0], pos[i])} / {_pct(os_[0], os_[i])}"
                                                    for i in (1, 2)])
        if scen != "disturbance":
            rows.append(["", "settling time [s]"]
                        + [f"{a:.3f} / {_f(b)}" for a, b in zip(pts, ts, strict=True)])
            rows.append(["", "reduction"] + ["NA"]
                        + [f"{_pct(pts[0], pts[i])} / {_pct(ts[0], ts[i])}" for i in (1, 2)])
        else:
            rows.append(["", "recovery time [s] (mrid only)"] + [f"- / {_f(b)}" for b in ts])
        rows.append(["", "motor energy [J] (mrid only)"] + [f"- / {_f(b)}" for b in en])
    return _md_table(["case", "metric", "PID (seed / mrid)", "PID+VD (seed / mrid)",
                      "PID+IVD (seed / mrid)"], rows)


def claims_text(cmp) -> str:
    rows = [[c["scenario"], c["claim"], {True: "holds", False: "fails", None: "-"}[c["holds"]],
             c["detail"]] for c in cmp.claims]
    return _md_table(["case", "claim of the seed", "mrid", "numbers"], rows)


def main() -> None:
    print("exploring conventions ...", file=sys.stderr)
    df = explore()
    scores = score(df)
    best = best_per_scenario(scores)
    rank = ranking(best)
    top = dict(zip(KEYS, rank.index[0], strict=True))
    preset = {k: PRESETS["seed"][k] for k in KEYS if k in PRESETS["seed"]}
    preset_fc = preset.get("fc_units") or preset["pid_units"]
    preset_key = tuple(preset_fc if k == "fc_units" else preset[k] for k in KEYS)
    preset_rank = list(rank.index).index(preset_key) + 1

    named = {
        "seed preset": {"preset": "seed"},
        "all rad, text-order (preset si)": {"preset": "si"},
        "all rad, swapped": {"preset": "si", "reading": "swapped"},
        "all deg, text-order": {"preset": "seed", "reading": "text-order"},
        "PID in deg, gearbox in rad, text-order": {"preset": "seed", "reading": "text-order",
                                                   "gearbox_units": "rad"},
    }
    runs = {}
    for name, spec in named.items():
        spec = dict(spec)
        pre = spec.pop("preset")
        runs[name] = run_scenarios(None, "all", preset=pre, **spec)
    literal = {}
    for mode in MODES:
        try:
            r = run_scenarios(None, "step", [mode], preset="seed", eq4="literal")
            literal[mode] = f"{r.responses[('step', mode)].metrics.overshoot_deg:.3f} deg"
        except Exception as exc:  # noqa: BLE001 - reported in the text
            literal[mode] = f"diverged ({type(exc).__name__})"
    # numerics: step halving on the preset
    coarse = runs["seed preset"]
    fine = run_scenarios(None, "all", preset="seed", dt=5e-5, record_every=10)
    worst = 0.0
    for key, rc in coarse.responses.items():
        for name in ("overshoot_deg", "settling_s", "motor_energy", "coil_energy", "rms_error"):
            a, b = getattr(rc.metrics, name), getattr(fine.responses[key].metrics, name)
            if math.isfinite(a) and math.isfinite(b) and b != 0:
                worst = max(worst, abs(a / b - 1.0))
    # experiment: Table 1's torque referred to the motor side
    motor_side = run_scenarios(MotorSideTable(seed_gearbox_table("swapped")), "all", preset="seed",
                               gearbox_units="rad")
    cmp_ms = compare_paper(motor_side, grade_claims=True)  # a variant of Table 1 itself
    ms_step = [motor_side.responses[("step", m)].metrics for m in MODES]
    # coil lag sensitivity of the preset
    lag = run_scenarios(None, "step", preset="seed", coil_time_constant=0.01)

    cmp_seed = compare_paper(runs["seed preset"])
    claim_summary: dict[str, tuple[list[str], int]] = {}
    for c in cmp_seed.claims:
        ok, n = claim_summary.get(c["claim"], ([], 0))
        claim_summary[c["claim"]] = (ok + [c["scenario"]] if c["holds"] else ok, n + 1)
    dev_os = [r["deviation"] for r in cmp_seed.rows if r["metric"] == "overshoot_deg"
              and r["deviation"] is not None]
    dev_ts = [r["deviation"] for r in cmp_seed.rows if r["metric"] == "settling_s"
              and r["deviation"] is not None]
    # back-of-envelope: bang-bang motor, constant gearbox torque T0 (0 A) / T1 (1 A);
    # overshoot = step * (5 T_max - T_f - T0) / (5 T_max + T_f + T_brake)
    drive = seed.GEAR_RATIO * seed.MOTOR_TORQUE_LIMIT
    tf = seed.SYSTEM_FRICTION
    os_pid, os_vd = seed.TABLE2["step"]["PID"][0], seed.TABLE2["step"]["PID+VD"][0]
    t0_need = (10.0 * (drive - tf) - os_pid * (drive + tf)) / (os_pid + 10.0)
    t1_need = 10.0 * (drive - tf - t0_need) / os_vd - drive - tf
    yield_t = {r: seed.TABLE1_ALPHA[[0, -1]] * math.sqrt(
        seed.table1_constants(r)[0] / sum(seed.table1_constants(r)[1:])) for r in
        ("swapped", "text-order")}
    factor = (t0_need / max(v[0] for v in yield_t.values()), t0_need / min(v[0] for v in yield_t.values()))
    sel = np.ones(len(df), dtype=bool)
    for k in KEYS:
        want = preset_fc if k == "fc_units" else preset[k]
        sel &= (df[k] == want).to_numpy()
    pid_rows = df[sel & (df["mode"] == "PID").to_numpy()]
    spread = {scen: (g["overshoot_deg"].min(), g["overshoot_deg"].max(), len(g))
              for scen, g in pid_rows.groupby("scenario") if len(g) > 1}
    def band_after(name: str, t0: float = 4.0) -> str:
        resp = runs[name].responses[("step", "PID")]
        p = resp.position_deg[resp.time >= t0]
        return f"{p.min():.2f} and {p.max():.2f} deg"

    yield_x = {r: math.degrees(math.sqrt(seed.table1_constants(r)[0] / sum(seed.table1_constants(r)[1:]))
                               / seed.table1_constants(r)[0]) for r in ("swapped", "text-order")}
    ivd = runs["seed preset"].responses[("step", "PID+IVD")]
    k_peak = int(np.argmax(ivd.position))
    ivd_under = float(np.min(ivd.position[k_peak:k_peak + 5000])) * 180 / math.pi
    vd = runs["seed preset"].responses[("step", "PID+VD")]
    vd_under = float(np.min(vd.position[k_peak:k_peak + 5000])) * 180 / math.pi
    s = runs["seed preset"].responses
    settings_used = {k: build(k, **SCENARIO_SETTINGS["seed"].get(k, {})).settings
                     for k in VARIANTS}

    text = [
        "# Reproduction of the seed's Table 2 (closed-loop arm)",
        "",
        f"Generated by `docs/make_reproduction_report.py` (mrid {__version__}); do not edit by "
        "hand.  The seed is Yang, Zhang & Sun, SMART 2023, Section 3 (Eq. 4-8, Table 2).  The "
        "gearbox is the seed's Table 1 (`mrid.tables.seed_table`), the arm and controller "
        "constants are the seed's (`mrid.seed`).  Conventions and choices are defined in "
        "`docs/validation.md`.",
        "",
        "## Summary",
        "",
        f"- {len(rank)} combinations of the unstated conventions were simulated with every open "
        "trajectory detail (pick-and-place start, stair levels, disturbance pulse: "
        f"{sum(len(v) for v in VARIANTS.values())} trajectory variants, "
        f"{len(df)} simulations through `mrid.validation.sweep`).",
        f"- The closest combination to Table 2 is **{_label(top)}** with a mean absolute "
        f"deviation of **{100 * rank['mean_deviation'].iloc[0]:.1f}%** over Table 2's 21 "
        "entries (an entry that does not settle, or a move the arm never reaches, counts 100%).  "
        "The `seed` preset is this "
        f"reading (rank {preset_rank}); its mean deviation through `mrid validate` is "
        f"{100 * cmp_seed.mean_abs_deviation:.1f}%.",
        "- **No reading reproduces Table 2 quantitatively.**  Under the preset the overshoots "
        f"deviate by {100 * min(dev_os):+.0f}% to {100 * max(dev_os):+.0f}% from the seed's, the "
        f"settling times by {100 * min(dev_ts):+.0f}% to {100 * max(dev_ts):+.0f}%.",
        "- The seed's claims under the preset (case by case below): "
        + "; ".join(
            f"*{claim}* holds in {len(cases_ok)} of {n} cases"
            + (f" ({', '.join(cases_ok)})" if 0 < len(cases_ok) < n else "")
            for claim, (cases_ok, n) in claim_summary.items()
        )
        + ".",
        "",
        "## Table 2 beside mrid (seed preset)",
        "",
        f"Preset: {_label({**preset, 'fc_units': preset_fc})}.  Trajectory choices: "
        + "; ".join(f"{k}: {v}" for k, v in settings_used.items()) + ".",
        "",
        table2_side_by_side(runs["seed preset"]),
        "",
        "Reductions are computed from Table 2's values (the seed prints 11.76% where its own "
        "values give 11.77%: rounding).  The disturbance pulse is a choice (calibrated on the "
        "PID value); its recovery time is from the pulse start until the arm stays within "
        "+/-1% of the target.",
        "",
        "### The seed's claims under the preset",
        "",
        claims_text(cmp_seed),
        "",
        "## Table 2 beside mrid under other readings",
        "",
    ]
    for name, res in runs.items():
        if name == "seed preset":
            continue
        c = compare_paper(res)
        text += [f"### {name}", "", f"Mean |deviation| {100 * c.mean_abs_deviation:.1f}%.", "",
                 table2_side_by_side(res), ""]
    text += [
        "Eq. 4 as printed (`eq4=\"literal\"`) with the preset otherwise, step: "
        + ", ".join(f"{m} {v}" for m, v in literal.items()) + ".",
        "",
        "## Ranking of the conventions",
        "",
        "Best trajectory variant per case; the claim columns count in how many of the four "
        "cases a claim holds (equal overshoot and fastest IVD: 3 cases; IVD best under "
        "disturbance: 1 case; less energy: 4 cases).",
        "",
    ]
    rows = []
    for idx, r in rank.head(16).iterrows():
        combo = dict(zip(KEYS, idx, strict=True))
        rows.append([combo["reading"], combo["pid_units"], combo["fc_units"], combo["gearbox_units"],
                     combo["eq4"], combo["settle_reference"], f"{100 * r['mean_deviation']:.1f}%",
                     f"{r['equal_overshoot']}/3", f"{r['ivd_fastest']}/3",
                     f"{r['ivd_less_energy']}/4", f"{r['ivd_best_disturbance']}/1",
                     "yes" if r["diverged"] else "no"])
    text.append(_md_table(["reading", "PID", "k_f", "gearbox", "Eq. 4", "band", "mean dev.",
                           "VD=IVD overshoot", "IVD fastest", "IVD < VD energy",
                           "IVD best disturbance", "diverged"], rows))
    n_lit_div = int(rank[[i[KEYS.index("eq4")] == "literal" for i in rank.index]]["diverged"].sum())
    n_lit = int(sum(i[KEYS.index("eq4")] == "literal" for i in rank.index))
    held = {c: int((rank[c] > 0).sum()) for c in
            ("equal_overshoot", "ivd_fastest", "ivd_less_energy", "ivd_best_disturbance")}
    text += [
        "",
        "### Claims across all combinations",
        "",
        f"- *VD and IVD reduce overshoot equally* holds in at least one case for "
        f"{held['equal_overshoot']} of {len(rank)} combinations: it is structural (both apply "
        "the large current from the moment the arm passes the target until it turns back).",
        f"- *IVD settles fastest* holds in at least one case for {held['ivd_fastest']} "
        f"combinations; *IVD uses less motor energy than VD* for {held['ivd_less_energy']}; "
        f"*IVD resists the disturbance best* for {held['ivd_best_disturbance']}.",
        f"- The literal Eq. 4 diverges (|phi| > 100 rad) in at least one case for {n_lit_div} of "
        f"its {n_lit} combinations.",
        "",
        "## Why the numbers differ",
        "",
        "1. **Table 1 does not describe the gearbox of Section 2.2** (NOTES point 4).  A "
        "back-of-envelope check: with the motor saturated both ways (kp per deg) and a "
        "constant gearbox torque, overshoot = step x (5*T_max - T_f - T_0) / (5*T_max + T_f + "
        f"T_brake); the seed's step overshoots need T_0 = {t0_need:.2f} N*m at 0 A and "
        f"T_brake = {t1_need:.2f} N*m at 1 A (ratio {t1_need / t0_need:.2f}).  Table 1's "
        "hysteretic torque alpha*sqrt(A/(beta+gamma)) is "
        f"{yield_t['swapped'][0]:.2f} / {yield_t['swapped'][1]:.2f} N*m (swapped) or "
        f"{yield_t['text-order'][0]:.2f} / {yield_t['text-order'][1]:.2f} N*m (text-order) at "
        f"0 / 1 A: its current ratio ({seed.TABLE1_ALPHA[-1] / seed.TABLE1_ALPHA[0]:.2f}) is "
        "close, its level is "
        f"{factor[0]:.1f}-{factor[1]:.1f} times too small; Section 2.2's 4.58 N*m at 0 A is of the "
        "right size.  The braking torque that sets the overshoot is therefore not the seed's "
        "in any reading, and the viscous term c*dphi/dt has to make up for it (see 2).",
        "2. **Units.**  With kp = 3 per rad the motor gives only 0.52 N*m for the 10 deg step.  "
        "Small motions of the n = 2 Bouc-Wen element with beta >> gamma are almost lossless "
        "(unloading is lossless, loading dissipates little below yield), so near the target "
        "the gearbox acts as a spring of stiffness alpha*A that the PID (kd = 1e-4) does not "
        "damp: after 4 s the all-rad arm still moves between "
        f"{band_after('all rad, text-order (preset si)')} (text-order) and "
        f"{band_after('all rad, swapped')} (swapped) and never stays in the band.  kp = 3 per "
        "deg saturates the motor for any error above 0.64 deg (a bang-bang drive), and only "
        "then are the seed's sub-second settling times reachable.  With the gearbox "
        "displacement in rad, z yields within "
        + " / ".join(f"{yield_x[r]:.2f}" for r in ("swapped", "text-order"))
        + " deg (swapped / text-order) and c is small, and the bang-bang loop keeps "
        f"oscillating ({band_after('PID in deg, gearbox in rad, text-order')} after 4 s, "
        "text-order); in deg, c multiplies the velocity in deg/s (57x), damping that makes "
        "the arm settle but cuts the overshoot to "
        f"{s[('step', 'PID')].metrics.overshoot_deg:.2f} deg.",
        "3. **Eq. 4's sign.**  The printed form pushes the arm along its motion when T_VD and "
        "dphi/dt are both negative; mrid's default is the dissipative form.  Under the "
        "all-degree readings the literal form diverges with VD/IVD (see above), so it cannot "
        "be what produced Table 2 with these parameters.",
        "4. **VD versus IVD settling.**  In mrid VD settles faster than IVD under the "
        f"preset (step: {vd.metrics.settling_s:.3f} s against {ivd.metrics.settling_s:.3f} s).  "
        "With the gearbox displacement in deg the gearbox torque is mostly viscous, c(1 A) = "
        f"{seed.TABLE1_C[-1]:.3f} N*m*s/deg = {seed.TABLE1_C[-1] * 180 / math.pi:.1f} "
        "N*m*s/rad: held by VD it damps the return towards the target (lowest position after "
        f"the peak {vd_under:.2f} deg) without sticking the arm outside the band; IVD releases "
        f"it on the way back and the arm swings through (lowest {ivd_under:.2f} deg) and needs "
        "another half-cycle.  With a coil lag of 10 ms the step settles in "
        + ", ".join(f"{m} {lag.responses[('step', m)].metrics.settling_s:.3f} s" for m in MODES)
        + ".  The seed's argument (VD impedes the return) needs a large current that slows the "
        "approach more than it damps the swing, which Table 1's parameters do not give.",
        "5. **Trajectory details** the seed leaves open (stair levels, pulse size and length, "
        "where pick-and-place starts) change the PID overshoot under the preset's conventions: "
        + "; ".join(f"{k} {a:.2f}-{b:.2f} deg over {n} variants" for k, (a, b, n) in spread.items())
        + ".  The pulse size was chosen to match the PID value of the disturbance case "
        f"(mrid {s[('disturbance', 'PID')].metrics.overshoot_deg:.3f} deg, seed 2.145 deg), "
        "the VD/IVD values are then predictions.",
        "6. **An experiment outside the conventions**: if Table 1's torque were the "
        "motor-side torque (alpha and c times the gear ratio 5; swapped reading, PID in deg, "
        "gearbox displacement in rad), the step overshoots would be "
        + " / ".join(f"{m.overshoot_deg:.2f}" for m in ms_step)
        + " deg (seed 4.581 / 4.042 / 4.042) and "
        f"{sum(1 for c in cmp_ms.claims if c['holds'])} of the {len(cmp_ms.claims)} claims hold, "
        "but the arm settles in "
        + " / ".join(_f(m.settling_s) for m in ms_step)
        + " s (the PID arm still oscillates by about +/-1.2 deg around the target after 4 s); "
        "mean deviation "
        f"{100 * cmp_ms.mean_abs_deviation:.1f}%.  It supports point 1 (the seed's gearbox "
        "brakes harder than Table 1 says) without giving a consistent reading.",
        "7. **Settling time** is taken from the start of each move until the arm enters and "
        "stays within +/-1% of the target up to the next move (NOTES point 6), averaged over "
        "the moves; the seed does not say how it averaged pick-and-place and stair.",
        "",
        "## Numerics",
        "",
        f"Fixed step 10 kHz; halving the step changes no metric of the preset by more than "
        f"{100 * worst:.3f}% (limit 0.5%, also a test).",
        "",
    ]
    OUT.write_text("\n".join(text), encoding="utf-8")
    print(f"wrote {OUT}", file=sys.stderr)
    print(rank.head(5).to_string(), file=sys.stderr)


if __name__ == "__main__":
    main()
