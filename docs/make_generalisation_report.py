"""Generate ``docs/generalisation.md``: how well each model predicts UTFSM tests it was not fitted on.

Run from the repository root::

    python docs/make_generalisation_report.py                  # all settings (~10 min on 1 core)
    python docs/make_generalisation_report.py --budget 120     # skip settings expected to overrun

Every setting (a model and its fit options) is fitted on all 30 UTFSM tests (train
error, AIC/BIC, fit time) and cross-validated leaving one *excitation* out: the five
currents of one amplitude/frequency pair form one fold (:func:`mrid.crossval.cross_validate`,
``by="test"``), so a fold's held-out excitation is absent from training at every
current.  The fold that holds out 5 mm / 3 Hz (94 mm/s peak, the fastest test in the
data) is the hardest case and is reported on its own.

Runtime budget: each setting declares its expected cost (seconds on one free core,
measured when this script was written); ``--budget S`` skips settings whose expected
cost exceeds S seconds and says so in the page.  Spencer runs on records decimated to
100 samples per cycle with one local search per fit (the full-rate fit takes about
2 minutes per fold today).  Every number in the page is computed; nothing is typed
by hand except the explanations.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mrid import __version__
from mrid.crossval import Candidate, Comparison, compare_models, leaderboard_row
from mrid.datasets import load_utfsm, utfsm_path

OUT = Path(__file__).with_name("generalisation.md")
BW_RELEASE_1 = "bouc-wen (release 1: no ties)"
SPENCER_RELEASE_1 = "spencer, release 1 (20 free values)"
#: the thesis' RMSE/max|F| on its unseen tests (two sine tests at 126 mm/s, one earthquake record)
THESIS = {"sine_126mm_s": (0.072, 0.081), "earthquake": 0.10}
HARDEST = "0.005m@3Hz"

#: explicit "no ties, no laws", so a setting means the same whatever the model's defaults are
PLAIN = {"constraints": {}, "laws": {}}
#: Spencer's fits run on records decimated to 100 samples per cycle with one local search
SPENCER_FAST = {"samples_per_cycle": 100, "n_starts": 1}
#: laws in current inside the fit: the thesis' alpha quadratic, c0 and c1 linear
SPENCER_LAWS = {"alpha": "poly2", "c0": "linear", "c1": "linear"}

#: (candidate, expected seconds for the full fit plus six folds on one free core)
SETTINGS: list[tuple[Candidate, float]] = [
    (Candidate("bouc-wen (release 1: no ties)", "bouc-wen", PLAIN), 15.0),
    (Candidate("bouc-wen, f0 = 0", "bouc-wen", {**PLAIN, "fixed": {"f0": 0.0}}), 15.0),
    (Candidate("bouc-wen, gamma = beta", "bouc-wen", {**PLAIN, "constraints": {"gamma": "beta"}}), 30.0),
    (Candidate("bouc-wen, per-current shape", "bouc-wen", {**PLAIN, "shared": ["A", "n"]}), 30.0),
    (Candidate("tanh", "tanh", PLAIN), 8.0),
    (Candidate("dahl", "dahl", PLAIN), 5.0),
    (Candidate("bingham", "bingham", PLAIN), 4.0),
    (Candidate("spencer, release 1 (20 free values)", "spencer", {**PLAIN, **SPENCER_FAST}), 900.0),
    (Candidate("spencer, gamma = beta", "spencer",
               {**PLAIN, **SPENCER_FAST, "constraints": {"gamma": "beta"}}), 1200.0),
    (Candidate("spencer, laws alpha poly2, c0 c1 linear", "spencer",
               {**PLAIN, **SPENCER_FAST, "laws": SPENCER_LAWS}), 1200.0),
    (Candidate("spencer, thesis form (beta = gamma, gamma exp, laws)", "spencer",
               {**PLAIN, **SPENCER_FAST, "constraints": {"beta": "gamma"},
                "laws": {**SPENCER_LAWS, "gamma": "exp"}}), 1500.0),
]


def _pct(x: float) -> str:
    return f"{100 * x:.2f} %"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|",
            *["| " + " | ".join(r) + " |" for r in rows]]


def time_cli_cv() -> tuple[float, float]:
    """Wall time of ``mrid -q cv <utfsm> --model bouc-wen`` in a fresh interpreter [s] (imports included),
    and the machine's 1-minute load average just after."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from mrid.cli import main; main()", "-q", "cv", str(utfsm_path()),
                    "--model", "bouc-wen"], check=True, capture_output=True)
    return time.perf_counter() - t0, os.getloadavg()[0]


def leaderboard_section(comparison) -> list[str]:
    rows = []
    for r, cv in zip(comparison.rows, comparison.cross_validations, strict=True):
        hard = cv.fold(HARDEST)
        rows.append([r["label"], str(r["n_parameters"]), _pct(r["train_nrmse"]), _pct(r["cv_nrmse"]),
                     _pct(r["cv_rmse_over_max"]), _pct(hard.rmse_over_max),
                     _pct(max(x.rmse_over_max for x in hard.prediction.records)),
                     f"{r['aic']:.6g}", f"{r['bic']:.6g}", f"{r['fit_time_s']:.2f}", f"{r['cv_time_s']:.1f}"])
    return _table(["setting", "params", "train NRMSE", "CV NRMSE", "CV RMSE/max", "5mm3Hz RMSE/max",
                   "5mm3Hz worst", "AIC", "BIC", "fit [s]", "CV [s]"], rows)


def folds_section(comparison, score: str = "rmse_over_max") -> list[str]:
    """One row per held-out excitation, one column per setting: the fold's ``score``, then the mean."""
    cvs = comparison.cross_validations
    labels = [f.label for f in cvs[0].folds]
    rows = [[lab] + [_pct(getattr(cv.fold(lab), score)) for cv in cvs] for lab in labels]
    rows.append(["**all folds**"] + [_pct(getattr(cv, score)) for cv in cvs])
    return _table(["held-out excitation"] + [cv.label for cv in cvs], rows)


def hardest_section(comparison) -> list[str]:
    cvs = comparison.cross_validations
    tests = cvs[0].fold(HARDEST).held_out_tests
    rows = []
    for k, test in enumerate(tests):
        recs = [cv.fold(HARDEST).prediction.records[k] for cv in cvs]
        inside = cvs[0].fold(HARDEST).prediction.in_envelope[k]
        rows.append([test, f"{recs[0].current:g}", "yes" if inside else "no"] + [_pct(r.rmse_over_max) for r in recs])
    return _table(["held-out test", "current [A]", "inside envelope"] + [cv.label for cv in cvs], rows)


def prediction_lines(comparison) -> list[str]:
    """What the cross-validation predicts for tests faster than any in training, against the targets."""
    best_cv = comparison.cross_validations[0]
    hard_best = min(comparison.cross_validations, key=lambda cv: cv.fold(HARDEST).rmse_over_max)
    hard = hard_best.fold(HARDEST)
    worst = max(r.rmse_over_max for r in hard.prediction.records)
    lo, hi = THESIS["sine_126mm_s"]
    lines = [f"- What this predicts for unseen fast tests: with the best setting on the proxy fold "
             f"({hard_best.label}) a sine test faster than the training data is predicted at about "
             f"{_pct(hard.rmse_over_max)} RMSE/max|F| on average over the five currents (worst current "
             f"{_pct(worst)}).  The thesis reached {lo} and {hi} on its two 126 mm/s tests with a "
             "12-parameter Spencer model: "
             + (f"the proxy fold's mean is within that ({_pct(hard.rmse_over_max)} <= {_pct(hi)})"
                if hard.rmse_over_max <= hi else
                f"the proxy fold misses {hi} by {100 * (hard.rmse_over_max - hi):.2f} points")
             + (f", and its worst current meets {lo}." if worst <= lo else
                f"; its worst current is {100 * (worst - lo):.2f} points above {lo}.")
             + "  The 126 mm/s tests run 1.3 x faster than the proxy fold's, so their error may be higher."]
    eq = THESIS["earthquake"]
    lines.append(f"- The earthquake-type record (target {eq}) is not here; the mean over all six folds, each "
                 "an excitation the fit never saw, is the closest stand-in: the best setting "
                 f"({best_cv.label}) scores {_pct(best_cv.rmse_over_max)}, "
                 + ("within the target." if best_cv.rmse_over_max <= eq else
                    f"{100 * (best_cv.rmse_over_max - eq):.2f} points above it."))
    rows = {r["label"]: r for r in comparison.rows}
    if SPENCER_RELEASE_1 in rows:
        base = rows[SPENCER_RELEASE_1]["cv_rmse_over_max"]
        lines.append(f"- Against release 1's default Spencer fit ({SPENCER_RELEASE_1}: mean held-out "
                     f"{_pct(base)}): " + "; ".join(
                         f"{r['label']} {100 * (r['cv_rmse_over_max'] - base):+.2f} points"
                         for r in comparison.rows if r["model"] == "spencer" and r["label"] != SPENCER_RELEASE_1)
                     + " (negative is better).")
    return lines


def defaults_section(comparison) -> list[str]:
    """The models' current defaults (read from the model classes) and the setting each one is."""
    from mrid.models import DEFAULT_MODEL, get_model

    lines = ["## The defaults", "", f"Plain `mrid fit LOOPS` fits **{DEFAULT_MODEL}**.  The defaults each "
             "model applies with no option (`HysteresisModel.default_constraints` / `default_laws`, "
             "docs/fitting.md) and the setting above that they are:", ""]
    by_label = {r["label"]: r for r in comparison.rows}
    for name in sorted({cv.model for cv in comparison.cross_validations}):
        model = get_model(name)
        ties, laws = dict(model.default_constraints), dict(model.default_laws)
        same = [cv.label for cv in comparison.cross_validations if cv.model == name
                and dict(cv.options.get("constraints", {})) == ties and dict(cv.options.get("laws", {})) == laws
                and "fixed" not in cv.options and "shared" not in cv.options]
        text = (f"setting **{same[0]}**: mean held-out RMSE/max {_pct(by_label[same[0]]['cv_rmse_over_max'])}, "
                f"5 mm / 3 Hz fold {_pct(next(cv for cv in comparison.cross_validations if cv.label == same[0]).fold(HARDEST).rmse_over_max)}"
                if same else "no setting above")
        lines.append(f"- `{name}`: ties {ties or 'none'}, laws {laws or 'none'}: {text}.")
    return lines


def reading_section(comparison, cli_seconds: tuple[float, float] | None) -> list[str]:
    """The conclusions, each computed from the comparison."""
    best, best_cv = comparison.rows[0], comparison.cross_validations[0]
    hard_best = min(comparison.cross_validations, key=lambda cv: cv.fold(HARDEST).rmse_over_max)
    hard = hard_best.fold(HARDEST).rmse_over_max
    overfit = [r["label"] for r in comparison.rows[1:] if r["aic"] < best["aic"]]
    rows = {r["label"]: r for r in comparison.rows}
    lines = ["## Reading the numbers", "",
             *prediction_lines(comparison),
             "- A lower AIC than the cross-validated best together with a worse cross-validated error is "
             "the signature of fitting the training loops rather than the device: "
             + (", ".join(overfit) + " show it here." if overfit else "no setting shows it here.")]
    shared, free = rows.get(BW_RELEASE_1), rows.get("bouc-wen, per-current shape")
    if shared and free:
        gap = 100 * (shared["cv_rmse_over_max"] - free["cv_rmse_over_max"])
        better = (f"generalises better by {gap:.2f} points" if gap > 0.5 else
                  f"generalises about as well ({gap:+.2f} points)" if gap > -0.5 else
                  f"generalises worse by {-gap:.2f} points")
        lines.append(f"- Shape per current (beta, gamma free at every current: {free['n_parameters']} values "
                     f"against {shared['n_parameters']}) fits the training tests to "
                     f"{_pct(free['train_nrmse'])} NRMSE against {_pct(shared['train_nrmse'])} and {better}: "
                     f"{_pct(free['cv_rmse_over_max'])} cross-validated RMSE/max against "
                     f"{_pct(shared['cv_rmse_over_max'])}.")
    if cli_seconds is not None:
        seconds, load = cli_seconds
        lines.append(f"- Speed: `mrid -q cv mr_damper_utfsm.h5 --model bouc-wen` (6 folds, a fresh process, "
                     f"imports included) took {seconds:.1f} s here, with a 1-minute load average of {load:.1f} "
                     "on 2 cores (other jobs running); the target is under 30 s.  `python "
                     "benchmarks/bench_crossval.py` measures it against one fit in the same process.")
    return lines


def write_page(comparison, skipped: list[str], cli_seconds: tuple[float, float] | None, elapsed: float, records) -> str:
    best = comparison.rows[0]
    best_cv = comparison.cross_validations[0]
    hard_best = min(comparison.cross_validations, key=lambda cv: cv.fold(HARDEST).rmse_over_max)
    peak = max(float(np.max(np.abs(r.velocity))) for r in records)
    hard_tests = set(best_cv.fold(HARDEST).held_out_tests)
    hard_peak = max(float(np.max(np.abs(r.velocity))) for r in records if r.test in hard_tests)
    rest = [r for r in records if r.test not in hard_tests]
    next_fastest = max(rest, key=lambda r: float(np.max(np.abs(r.velocity))))
    next_peak = float(np.max(np.abs(next_fastest.velocity)))
    nominal = next(r for r in records if r.test in hard_tests).metadata.get("nominal", {})
    nominal_peak = 2 * np.pi * nominal.get("amplitude", np.nan) * nominal.get("frequency", np.nan)
    lines = [
        "# Generalisation on the real UTFSM damper",
        "",
        f"Generated by `docs/make_generalisation_report.py` (mrid {__version__}); do not edit by hand.",
        f"Fitting and cross-validation time, all settings: {elapsed:.0f} s (on a 2-core machine shared "
        "with other jobs: the figures are upper bounds).",
        "",
        "## What is measured",
        "",
        f"The bundled UTFSM tests ({len(records)} records: 6 sine excitations x 5 currents, 0-1 A, peak "
        f"velocity up to {1e3 * peak:.0f} mm/s) are fitted by each setting below and cross-validated "
        "**leaving one excitation out**: one fold holds out all five currents of one amplitude/frequency "
        "pair, fits the other 25 records with `mrid.fit_global` and predicts the held-out five with the "
        "fitted table (`mrid cv LOOPS --by test`).  Leaving out a single record would keep the same "
        "excitation at the neighbouring currents in training; leaving out the excitation is the case "
        "that matters for a device driven by an unseen motion.",
        "",
        "Errors are RMSE / max|F| of the held-out force past the burn-in (mean over records) and NRMSE "
        "(RMSE / peak-to-peak, root mean square over records).  Train NRMSE, AIC and BIC come from the fit "
        "on all 30 tests, its table run on every record at the full sample rate "
        f"({best.get('n_samples', 0)} samples for every setting, whatever the fit's decimation; "
        "`mrid.crossval.information_criteria`: Gaussian likelihood of the per-record normalised "
        "residuals, samples treated as independent, so they penalise parameters too little on these "
        "densely sampled loops: read them beside the cross-validated error).",
        "",
        "The thesis that recorded these data also scored unseen sine tests at about 126 mm/s and an "
        "earthquake-type record; those tests are **not in this repository**.  The fold that holds out "
        f"5 mm / 3 Hz ({HARDEST}, {1e3 * hard_peak:.0f} mm/s measured peak; nominal 2 pi A f = "
        f"{1e3 * nominal_peak:.0f} mm/s) is the proxy for \"faster "
        f"than anything in training\" used here: the fastest training record of that fold is "
        f"{next_fastest.test} at {1e3 * next_peak:.0f} mm/s, so the held-out tests run at "
        f"{hard_peak / next_peak:.2f} x the fitted peak velocity and leave the fitted operating envelope "
        "(10 % margin) in velocity and frequency.",
        "",
        "## Leaderboard (best cross-validated RMSE/max first)",
        "",
        *leaderboard_section(comparison),
        "",
        f"Best cross-validated setting: **{best['label']}**, mean held-out RMSE/max "
        f"{_pct(best['cv_rmse_over_max'])} (train NRMSE {_pct(best['train_nrmse'])}).  "
        f"On the hardest fold ({HARDEST}) the best is **{hard_best.label}** at "
        f"{_pct(hard_best.fold(HARDEST).rmse_over_max)} mean RMSE/max.",
        "",
        "## Held-out RMSE/max per fold",
        "",
        *folds_section(comparison),
        "",
        "## Held-out NRMSE per fold (RMSE / peak-to-peak, rms over the fold's records)",
        "",
        *folds_section(comparison, "nrmse"),
        "",
        f"## The hardest case: {HARDEST} held out",
        "",
        *hardest_section(comparison),
        "",
        *reading_section(comparison, cli_seconds),
        "",
        *defaults_section(comparison),
    ]
    if skipped:
        lines += ["", "## Skipped (runtime budget)", "", *[f"- {s}" for s in skipped]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=float("inf"),
                        help="Skip settings expected to take longer than this many seconds.")
    parser.add_argument("--no-cli-timing", action="store_true", help="Do not time mrid cv in a subprocess.")
    parser.add_argument("-o", "--output", type=Path, default=OUT)
    parser.add_argument("--cache", type=Path,
                        help="Folder of per-setting results (pickles): a setting found there is not "
                             "recomputed, so settings can run in separate processes and the page be "
                             "re-rendered alone.")
    parser.add_argument("--only", action="append",
                        help="Compute only the setting with this label (repeatable; with --cache, the page "
                             "is written when every setting is cached).")
    args = parser.parse_args(argv)
    records = load_utfsm()
    chosen = [c for c, cost in SETTINGS if cost <= args.budget]
    skipped = [f"{c.label}: expected {cost:.0f} s > budget {args.budget:g} s" for c, cost in SETTINGS
               if cost > args.budget]
    results = []
    for c in chosen:
        path = args.cache / f"{c.label.replace(' ', '_').replace('/', '_')}.pkl" if args.cache else None
        if path is not None and path.exists():
            row, cv = pickle.loads(path.read_bytes())
            if "n_samples" not in row:  # cached before AIC/BIC were scored at the full rate: refit once
                row = leaderboard_row(records, c, cv)
                path.write_bytes(pickle.dumps((row, cv)))
            results.append((row, cv))
        elif args.only is None or c.label in args.only:
            one = compare_models(records, [c], by="test")
            results.append((one.rows[0], one.cross_validations[0]))
            if path is not None:
                args.cache.mkdir(parents=True, exist_ok=True)
                path.write_bytes(pickle.dumps(results[-1]))
    if len(results) < len(chosen):
        print(f"computed {args.only!r}; the page needs every setting in {args.cache}")
        return 0
    order = np.argsort([row["cv_rmse_over_max"] for row, _ in results], kind="stable")
    comparison = Comparison("test", [results[k][0] for k in order], [results[k][1] for k in order])
    cli_seconds = None if args.no_cli_timing else time_cli_cv()
    elapsed = sum(row["fit_time_s"] + row["cv_time_s"] for row, _ in results)
    page = write_page(comparison, skipped, cli_seconds, elapsed, records)
    args.output.write_text(page, encoding="utf-8")
    print(comparison.report())
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
