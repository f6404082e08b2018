"""Generate ``docs/generalisation.md``: how well each model predicts UTFSM tests it was not fitted on.

Run from the repository root::

    python docs/make_generalisation_report.py                  # all settings, one process
    python docs/make_generalisation_report.py --budget 120     # skip settings expected to overrun
    python docs/make_generalisation_report.py --cache DIR --only LABEL [--only LABEL ...]  # one process each
    python docs/make_generalisation_report.py --cache DIR      # render the page once every setting is cached

Runtime (issue 11 item 6 run, four processes with ``--cache`` on a 2-core machine at load 7-9):
Bouc-Wen and the simple models about 1-2.5 min each, Spencer free 2 min, Spencer with
ties or laws 7-14 min each (a tied or lawed fit first runs the free fit for its start);
about 17 min wall in all.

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
from mrid.datasets import load_utfsm, load_utfsm_fast, utfsm_path

OUT = Path(__file__).with_name("generalisation.md")
BW_DEFAULT = "bouc-wen (f0 fitted, no tie)"
SPENCER_DEFAULT = "spencer (per-current shape, 28 values)"
SPENCER_SHARED = "spencer, shape shared (Spencer 1997 form, 20 values)"
SPENCER_RELEASE_1 = "spencer, shape shared, model output unfiltered (release 1)"
#: Spencer's parameters shared by all currents in Spencer et al. (1997) and in release 1
SHAPE_SHARED = ["k0", "k1", "x0", "A", "beta", "gamma", "n"]
#: the thesis' RMSE/max|F| on its unseen tests: the two 126 mm/s sine tests, in the order of the
#: issue's figures for mrid's release-1 fit on them (10 mm @ 2 Hz, then 5 mm @ 4 Hz), and the
#: earthquake-type record
THESIS = {"10mm2Hz": 0.072, "5mm4Hz": 0.081, "earthquake": 0.10}
FAST_TESTS = ("10mm2Hz", "5mm4Hz")
HARDEST = "0.005m@3Hz"
#: cross-validated differences smaller than this (RMSE/max, as a fraction) are not evidence
NOISE_POINTS = 0.0025

#: explicit "no ties, no laws", so a setting means the same whatever the model's defaults are
PLAIN = {"constraints": {}, "laws": {}}
#: the model's output left unfiltered although the records declare the author's moving average
UNFILTERED = {"moving_average": None}
#: Spencer's fits run on records decimated to 100 samples per cycle with one local search
SPENCER_FAST = {"samples_per_cycle": 100, "n_starts": 1}
#: laws in current inside the fit: the thesis' alpha quadratic, c0 and c1 linear
SPENCER_LAWS = {"alpha": "poly2", "c0": "linear", "c1": "linear"}

#: (candidate, expected seconds for the full fit plus six folds on one free core)
SETTINGS: list[tuple[Candidate, float]] = [
    (Candidate(BW_DEFAULT, "bouc-wen", PLAIN), 30.0),
    (Candidate("bouc-wen, model output unfiltered", "bouc-wen", {**PLAIN, **UNFILTERED}), 15.0),
    (Candidate("bouc-wen, f0 = 0", "bouc-wen", {**PLAIN, "fixed": {"f0": 0.0}}), 30.0),
    (Candidate("bouc-wen, gamma = beta", "bouc-wen", {**PLAIN, "constraints": {"gamma": "beta"}}), 60.0),
    (Candidate("bouc-wen, per-current shape", "bouc-wen", {**PLAIN, "shared": ["A", "n"]}), 60.0),
    (Candidate("bouc-wen, centred velocity (savgol)", "bouc-wen", {**PLAIN, "velocity": "savgol"}), 30.0),
    (Candidate("tanh", "tanh", PLAIN), 15.0),
    (Candidate("dahl", "dahl", PLAIN), 10.0),
    (Candidate("bingham", "bingham", PLAIN), 8.0),
    (Candidate(SPENCER_DEFAULT, "spencer", {**PLAIN, **SPENCER_FAST}), 120.0),
    (Candidate("spencer, per-current shape, 200 samples/cycle", "spencer",
               {**PLAIN, "samples_per_cycle": 200, "n_starts": 1}), 200.0),
    (Candidate("spencer, per-current shape, centred velocity (savgol)", "spencer",
               {**PLAIN, **SPENCER_FAST, "velocity": "savgol"}), 120.0),
    (Candidate("spencer, per-current shape, laws alpha poly2, c0 c1 linear", "spencer",
               {**PLAIN, **SPENCER_FAST, "laws": SPENCER_LAWS}), 900.0),
    (Candidate(SPENCER_SHARED, "spencer", {**PLAIN, **SPENCER_FAST, "shared": SHAPE_SHARED}), 120.0),
    (Candidate(SPENCER_RELEASE_1, "spencer", {**PLAIN, **SPENCER_FAST, **UNFILTERED, "shared": SHAPE_SHARED}), 60.0),
    (Candidate("spencer, shape shared, gamma = beta", "spencer",
               {**PLAIN, **SPENCER_FAST, "shared": SHAPE_SHARED, "constraints": {"gamma": "beta"}}), 900.0),
    (Candidate("spencer, shape shared, laws alpha poly2, c0 c1 linear", "spencer",
               {**PLAIN, **SPENCER_FAST, "shared": SHAPE_SHARED, "laws": SPENCER_LAWS}), 900.0),
    (Candidate("spencer, thesis form (beta = gamma, gamma exp, laws)", "spencer",
               {**PLAIN, **SPENCER_FAST, "shared": SHAPE_SHARED, "constraints": {"beta": "gamma"},
                "laws": {**SPENCER_LAWS, "gamma": "exp"}}), 1200.0),
]


def _pct(x: float) -> str:
    return f"{100 * x:.2f} %"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|",
            *["| " + " | ".join(r) + " |" for r in rows]]


def time_cli_cv() -> tuple[float, float]:
    """Wall time of ``mrid -q cv <utfsm> --model bouc-wen --workers 1`` in a fresh interpreter [s] (imports
    included; the folds in that process, as the figure always was), and the 1-minute load average just after."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from mrid.cli import main; main()", "-q", "cv", str(utfsm_path()),
                    "--model", "bouc-wen", "--workers", "1"], check=True, capture_output=True)
    return time.perf_counter() - t0, os.getloadavg()[0]


def _fast_means(row) -> dict[str, float]:
    """Mean RMSE/max|F| per fast excitation (10mm2Hz, 5mm4Hz) of a row's test prediction."""
    recs = row["test_prediction"].records
    return {t: float(np.mean([r.rmse_over_max for r in recs if r.test.startswith(t)])) for t in FAST_TESTS}


def leaderboard_section(comparison) -> list[str]:
    rows = []
    for r, cv in zip(comparison.rows, comparison.cross_validations, strict=True):
        hard = cv.fold(HARDEST)
        fast = _fast_means(r)
        rows.append([r["label"], str(r["n_parameters"]), _pct(r["train_nrmse"]), _pct(r["cv_nrmse"]),
                     _pct(r["cv_rmse_over_max"]), _pct(hard.rmse_over_max),
                     _pct(max(x.rmse_over_max for x in hard.prediction.records)),
                     _pct(fast["10mm2Hz"]), _pct(fast["5mm4Hz"]),
                     f"{r['aic']:.6g}", f"{r['bic']:.6g}", f"{r['fit_time_s']:.2f}", f"{r['cv_time_s']:.1f}"])
    return _table(["setting", "params", "train NRMSE", "CV NRMSE", "CV RMSE/max", "5mm3Hz fold RMSE/max",
                   "5mm3Hz fold worst", "unseen 10mm2Hz", "unseen 5mm4Hz", "AIC", "BIC", "fit [s]", "CV [s]"], rows)


#: the section on scoring a published model like for like (static: the thesis' values are not public text)
PUBLISHED = [
    "## A published model, scored like for like",
    "",
    "The thesis' 0.072 and 0.081 in the table above are its own figures on its own scoring: its "
    "Simulink model re-simulated at 5 kHz, the error taken over one cycle between two force zero "
    "crossings in the middle of each record and divided by max F (not max|F|) "
    "(`MR_BoucWenAll.m` in the thesis' repository, DanielMaurelE/vRTHS_AMBC_MRdamper, folder "
    "`Cap7_ModeloMR/BoucWen Ajuste 2/`).  Every mrid figure on this page is RMSE/max|F| past the "
    "burn-in with the records' moving average applied to the model's output.  So the two columns "
    "do not compare like for like.  The way to compare is to write the paper's parameters as a "
    "parameter table by hand and let `mrid predict` score it: predict uses exactly the windows "
    "(burn-in, the filter's ends) and processing (the moving average each record declares) that "
    "every fit on this page is scored on (`tests/fitting/test_published_table.py` checks that a "
    "typed table of a fit's values gives that fit's per-record scores to 1e-9).",
    "",
    "A table by hand is a JSON file with the model, the kind, one row per current in SI, and "
    "optionally laws in current that the table then evaluates exactly "
    "(`docs/formats.md`, \"Parameter tables\"):",
    "",
    "```json",
    "{\"format\": \"mrid-parameter-table\", \"format_version\": 1, \"model\": \"spencer\", \"kind\": \"linear\",",
    " \"interpolation\": \"linear\",",
    " \"rows\": [",
    "  {\"current\": 0.0, \"alpha\": ..., \"c0\": ..., \"c1\": ..., \"k0\": ..., \"k1\": ..., \"x0\": ...,",
    "   \"A\": 300, \"beta\": ..., \"gamma\": ..., \"n\": 2},",
    "  {\"current\": 1.0, ...}],",
    " \"laws\": {\"alpha\": {\"form\": \"poly2\", \"coefficients\": {\"I0\": ..., \"I1\": ..., \"I2\": ...}},",
    "          \"gamma\": {\"form\": \"exp\", \"coefficients\": {\"p0\": ..., \"p1\": ..., \"Is\": ...}},",
    "          \"beta\": {\"form\": \"exp\", \"coefficients\": {\"p0\": ..., \"p1\": ..., \"Is\": ...}},",
    "          \"c0\": {\"form\": \"linear\", \"coefficients\": {\"I0\": ..., \"I1\": ...}},",
    "          \"c1\": {\"form\": \"linear\", \"coefficients\": {\"I0\": ..., \"I1\": ...}}}}",
    "```",
    "",
    "The thesis' model as its fitting script writes it (`MR_BoucWenAll.m`; mm, N, s): twelve fitted "
    "values p1 ... p12 with k0 = p1, k1 = p2, x0 = p3 shared; alpha = p4 I^2 + p5 I + p6; "
    "gamma = p7 exp(p8 I) and beta = gamma; c0 = p9 I + p10; c1 = p11 I + p12; A = 300, n = 2 "
    "(the dataset's README).  In SI and mrid's law forms: k0, k1, alpha's and the c's coefficients "
    "times 1000 (N/mm -> N/m, N*s/mm -> N*s/m); x0 / 1000 (mm -> m); gamma's law as `exp` with "
    "p0 = 1e6 p7, p1 = -1e6 p7, Is = -1/p8 [A] (p7 exp(p8 I) = p7 - p7 (1 - exp(p8 I)); mm^-2 -> "
    "m^-2), and the same law for beta.  The rows hold the laws' values at 0 and 1 A.  Then "
    "`mrid predict thesis.json src/mrid/data/mr_damper_utfsm_fast.h5` scores it on the unseen "
    "tests beside the fits above.  Two things are not available in this session, so no such "
    "figure is printed here: the twelve values, which the script saves in `parametros.mat` "
    "(a binary MATLAB file; the starting values in `Ajuste2.m` are not the fitted ones), and the "
    "Simulink model itself (`AMR_ID_BoucWen.slx`), whose equations the template assumes to be "
    "Spencer et al.'s (the parameter names are theirs; check them against the thesis before "
    "relying on the figure).  Issue 23 reports the thesis' model scored that way at about 0.065 "
    "(10 mm @ 2 Hz) and 0.077 (5 mm @ 4 Hz) on these filtered tests; this page could not "
    "reproduce those figures.",
]


def fast_section(comparison) -> list[str]:
    """Every setting's all-data fit on the ten unseen 126 mm/s records, per record, against the thesis."""
    rows_in = comparison.rows
    tests = [r.test for r in rows_in[0]["test_prediction"].records]
    rows = []
    for k, test in enumerate(tests):
        rec0 = rows_in[0]["test_prediction"].records[k]
        rows.append([test, f"{rec0.current:g}"] + [_pct(r["test_prediction"].records[k].rmse_over_max)
                                                   for r in rows_in])
    for t in FAST_TESTS:
        rows.append([f"**mean {t}**", f"thesis {THESIS[t]:.3f} (its own scoring)"]
                    + [_pct(_fast_means(r)[t]) for r in rows_in])
    return _table(["unseen test", "current [A]"] + [r["label"] for r in rows_in], rows)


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
    """What the cross-validation predicted for tests faster than any in training, what the unseen
    126 mm/s tests then gave for the default setting, and both against the thesis."""
    rows = {r["label"]: r for r in comparison.rows}
    cvs = {cv.label: cv for cv in comparison.cross_validations}
    best_row = comparison.rows[0]
    label = SPENCER_DEFAULT if SPENCER_DEFAULT in rows else best_row["label"]
    row, cv = rows[label], cvs[label]
    hard, fast = cv.fold(HARDEST), _fast_means(row)
    lines = [f"- What the cross-validation predicted: the default Spencer fit ({label}) predicts the "
             f"fastest training excitation, held out, at {_pct(hard.rmse_over_max)} RMSE/max|F| (mean of five "
             f"currents), and an excitation it never saw at {_pct(cv.rmse_over_max)} on average over the six "
             "folds.  "
             + ("Both are below the thesis' figures on its unseen tests, so the cross-validation predicted "
                "that the default would beat them" if hard.rmse_over_max <= min(THESIS[t] for t in FAST_TESTS)
                and cv.rmse_over_max <= THESIS["earthquake"] else
                "The cross-validation predicted that the default would not beat the thesis everywhere")
             + ", with the caveat that the unseen tests are faster again than the fastest fold."]
    if best_row["label"] != label:
        gap = row["cv_rmse_over_max"] - best_row["cv_rmse_over_max"]
        twin = cvs.get("spencer, per-current shape, 200 samples/cycle")
        spread = (max(abs(twin.fold(f.label).rmse_over_max - cv.fold(f.label).rmse_over_max) for f in cv.folds)
                  if twin is not None else float("nan"))
        lines.append(f"- The best setting by cross-validation is {best_row['label']} "
                     f"({_pct(best_row['cv_rmse_over_max'])}, {100 * gap:.2f} points better than the default).  "
                     f"Differences under {100 * NOISE_POINTS:.2f} points are not taken as evidence here (one fold's "
                     f"error moves by up to {100 * spread:.2f} points between the 100 and 200 samples-per-cycle "
                     "fits of the default setting), "
                     + ("so the default is the simplest setting within that margin of the best: no tie, no law, "
                        "the measured velocity." if gap < NOISE_POINTS else
                        "and this gap is larger: the evidence says the default should change."))
    verdict = []
    for t in FAST_TESTS:
        ok = fast[t] <= THESIS[t]
        verdict.append(f"{t} {_pct(fast[t])} against the thesis' {THESIS[t]:.3f} "
                       + ("(met)" if ok else f"(missed by {100 * (fast[t] - THESIS[t]):.2f} points)"))
    lines.append("- What the unseen tests gave: the default's fit on all 30 tests predicts the two 126 mm/s "
                 "tests (never fitted, faster than any fitted test) at " + "; ".join(verdict) + ".  "
                 "The thesis gives one figure per test; which of 0.072 and 0.081 belongs to which test is "
                 "not stated, so the pairing here is the order of the issue's figures for release 1 "
                 "(its 10 mm / 2 Hz error is the lower one); the stricter reading, both at most 0.072, "
                 + ("is met too." if max(fast.values()) <= min(THESIS[t] for t in FAST_TESTS) else
                    f"is missed (worst mean {_pct(max(fast.values()))})."))
    base = rows.get(SPENCER_RELEASE_1)
    if base is not None:
        old = _fast_means(base)
        lines.append(f"- Against release 1's Spencer fit ({SPENCER_RELEASE_1}): cross-validated "
                     f"{_pct(base['cv_rmse_over_max'])} -> {_pct(row['cv_rmse_over_max'])}; unseen 10mm2Hz "
                     f"{_pct(old['10mm2Hz'])} -> {_pct(fast['10mm2Hz'])}, 5mm4Hz {_pct(old['5mm4Hz'])} -> "
                     f"{_pct(fast['5mm4Hz'])}.")
    best_fast = min(comparison.rows, key=lambda r: float(np.mean(list(_fast_means(r).values()))))
    if best_fast["label"] != label:
        bf = _fast_means(best_fast)
        lines.append(f"- The setting best on the unseen tests is {best_fast['label']} (10mm2Hz {_pct(bf['10mm2Hz'])}, "
                     f"5mm4Hz {_pct(bf['5mm4Hz'])}; cross-validated {_pct(best_fast['cv_rmse_over_max'])}).  "
                     "The defaults are not chosen by the test set: that would make it a training set.")
    eq = THESIS["earthquake"]
    lines.append(f"- The earthquake-type record (the thesis' 0.121; target {eq}) is not in the public source "
                 "(datasets/mr_damper_utfsm_fast/README.md); the mean over the six cross-validation folds, "
                 "each an excitation the fit never saw, is the closest stand-in: "
                 f"{_pct(cv.rmse_over_max)} for the default, "
                 + ("within the target." if cv.rmse_over_max <= eq else
                    f"{100 * (cv.rmse_over_max - eq):.2f} points above it.")
                 + "  An earthquake record is broadband, not a sine: the folds do not test that.")
    spencers = [r for r in comparison.rows if r["model"] == "spencer" and r["label"] != SPENCER_RELEASE_1]
    if base is not None and spencers:
        lines.append(f"- Spencer settings against release 1's ({_pct(base['cv_rmse_over_max'])} cross-validated): "
                     + "; ".join(f"{r['label']} {100 * (r['cv_rmse_over_max'] - base['cv_rmse_over_max']):+.2f} "
                                 "points" for r in spencers) + " (negative is better).")
    return lines


def defaults_section(comparison) -> list[str]:
    """The models' current defaults (read from the model classes) and the setting each one is."""
    from mrid.models import DEFAULT_MODEL, get_model

    lines = ["## The defaults", "", f"Plain `mrid fit LOOPS` fits **{DEFAULT_MODEL}**.  The defaults each "
             "model applies with no option (`HysteresisModel.default_constraints` / `default_laws`, "
             "docs/fitting.md) and the setting above that they are:", ""]
    for name in sorted({cv.model for cv in comparison.cross_validations}):
        model = get_model(name)
        ties, laws = dict(model.default_constraints), dict(model.default_laws)
        same = [cv for cv in comparison.cross_validations if cv.model == name
                and dict(cv.options.get("constraints", {})) == ties and dict(cv.options.get("laws", {})) == laws
                and not {"fixed", "shared", "moving_average", "velocity"} & set(cv.options)]
        same.sort(key=lambda cv: cv.label not in (BW_DEFAULT, SPENCER_DEFAULT))  # the plain label first
        text = (f"setting **{same[0].label}**: mean held-out RMSE/max {_pct(same[0].rmse_over_max)}, "
                f"5 mm / 3 Hz fold {_pct(same[0].fold(HARDEST).rmse_over_max)}" if same else "no setting above")
        varying = ", ".join(spec.name for spec in model.parameters if spec.per_current)
        lines.append(f"- `{name}`: per current {varying}; ties {ties or 'none'}, laws {laws or 'none'}: {text}.")
    return lines


def reading_section(comparison, cli_seconds: tuple[float, float] | None) -> list[str]:
    """The conclusions, each computed from the comparison."""
    best = comparison.rows[0]
    overfit = [r["label"] for r in comparison.rows[1:]
               if r["aic"] < best["aic"] and r["n_parameters"] > best["n_parameters"]]
    rows = {r["label"]: r for r in comparison.rows}
    lines = ["## Reading the numbers", "",
             *prediction_lines(comparison),
             "- A lower AIC than the cross-validated best with more parameters and a worse cross-validated "
             "error is the signature of fitting the training loops rather than the device: "
             + (", ".join(overfit) + " show it here." if overfit else "no setting shows it here.")]
    for filtered, plain in ((BW_DEFAULT, "bouc-wen, model output unfiltered"), (SPENCER_SHARED, SPENCER_RELEASE_1)):
        if filtered in rows and plain in rows:
            f, u = rows[filtered], rows[plain]
            lines.append(f"- The author's moving average applied to the model's output too ({filtered} against "
                         f"{plain}): train NRMSE {_pct(u['train_nrmse'])} -> {_pct(f['train_nrmse'])}, "
                         f"cross-validated RMSE/max {_pct(u['cv_rmse_over_max'])} -> {_pct(f['cv_rmse_over_max'])}, "
                         f"unseen 126 mm/s tests {_pct(np.mean(list(_fast_means(u).values())))} -> "
                         f"{_pct(np.mean(list(_fast_means(f).values())))} (mean of both): the filter rounds the "
                         "loops' corners by a tenth of a cycle at every frequency, and a model not filtered "
                         "alike bends its shape to copy that (docs/fitting.md, 'Loops smoothed on the rig').")
    for model, shared_label, free_label, what in (
            ("Bouc-Wen", BW_DEFAULT, "bouc-wen, per-current shape", "beta, gamma and f0"),
            ("Spencer", SPENCER_SHARED, SPENCER_DEFAULT, "beta and gamma")):
        shared, free = rows.get(shared_label), rows.get(free_label)
        if not (shared and free):
            continue
        gap = 100 * (shared["cv_rmse_over_max"] - free["cv_rmse_over_max"])
        better = (f"generalises better by {gap:.2f} points" if gap > 0.25 else
                  f"generalises about as well ({gap:+.2f} points)" if gap > -0.25 else
                  f"generalises worse by {-gap:.2f} points")
        f_fast, s_fast = _fast_means(free), _fast_means(shared)
        lines.append(f"- {model}, shape per current ({what} free at every current: {free['n_parameters']} values "
                     f"against {shared['n_parameters']}) fits the training tests to "
                     f"{_pct(free['train_nrmse'])} NRMSE against {_pct(shared['train_nrmse'])} and {better}: "
                     f"{_pct(free['cv_rmse_over_max'])} cross-validated RMSE/max against "
                     f"{_pct(shared['cv_rmse_over_max'])}; on the unseen 126 mm/s tests "
                     f"{_pct(f_fast['10mm2Hz'])} / {_pct(f_fast['5mm4Hz'])} against "
                     f"{_pct(s_fast['10mm2Hz'])} / {_pct(s_fast['5mm4Hz'])} (10mm2Hz / 5mm4Hz).")
    if cli_seconds is not None:
        seconds, load = cli_seconds
        lines.append("- Speed: `mrid -q cv mr_damper_utfsm.h5 --model bouc-wen --workers 1` (6 folds, a fresh "
                     f"process, imports included) took {seconds:.1f} s here, with a 1-minute load average of "
                     f"{load:.1f} on 2 cores (other jobs running); the target is under 30 s.  `python "
                     "benchmarks/bench_crossval.py` measures it against one fit in the same process.")
    return lines


def write_page(comparison, skipped: list[str], cli_seconds: tuple[float, float] | None, elapsed: float, records,
               fast) -> str:
    best = comparison.rows[0]
    best_cv = comparison.cross_validations[0]
    hard_best = min(comparison.cross_validations, key=lambda cv: cv.fold(HARDEST).rmse_over_max)
    peak = max(float(np.max(np.abs(r.velocity))) for r in records)
    hard_tests = set(best_cv.fold(HARDEST).held_out_tests)
    hard_peak = max(float(np.max(np.abs(r.velocity))) for r in records if r.test in hard_tests)
    rest = [r for r in records if r.test not in hard_tests]
    next_fastest = max(rest, key=lambda r: float(np.max(np.abs(r.velocity))))
    next_peak = float(np.max(np.abs(next_fastest.velocity)))
    fast_peak = max(float(np.max(np.abs(r.velocity))) for r in fast)
    hard_record = next(r for r in records if r.test in hard_tests)
    nominal_peak = 2 * np.pi * (hard_record.amplitude or np.nan) * (hard_record.frequency or np.nan)
    lines = [
        "# Generalisation on the real UTFSM damper",
        "",
        f"Generated by `docs/make_generalisation_report.py` (mrid {__version__}); do not edit by hand.",
        f"Fitting and cross-validation time, all settings: {elapsed:.0f} s, summed over settings (run as "
        "separate processes with `--cache` on a 2-core machine shared with other jobs, load average up to "
        "9: the figures are upper bounds).",
        "",
        "## What is measured",
        "",
        f"The bundled UTFSM tests ({len(records)} records: 6 sine excitations x 5 currents, 0-1 A, peak "
        f"velocity up to {1e3 * peak:.0f} mm/s) are fitted by each setting below and cross-validated "
        "**leaving one excitation out**: one fold holds out all five currents of one amplitude/frequency "
        "pair, fits the other 25 records with `mrid.fit_global` and predicts the held-out five with the "
        "fitted table (`mrid cv LOOPS --by test`).  Leaving out a single record would keep the same "
        "excitation at the neighbouring currents in training; leaving out the excitation is the case "
        "that matters for a device driven by an unseen motion.  To fit the time budget the Spencer "
        f"settings are fitted on records decimated to {SPENCER_FAST['samples_per_cycle']} samples per cycle "
        "(200 where the label says so) with one local search (a plain `mrid fit --model spencer` uses every "
        "sample); every score is at the full sample rate.  Each label names its options "
        "(`docs/fitting.md`: ties `--constrain`, laws `--law`).",
        "",
        "Errors are RMSE / max|F| of the held-out force past the burn-in (mean over records) and NRMSE "
        "(RMSE / peak-to-peak, root mean square over records).  Train NRMSE, AIC and BIC come from the fit "
        "on all 30 tests, its table run on every record at the full sample rate "
        f"({best.get('n_samples', 0)} samples for every setting, whatever the fit's decimation; "
        "`mrid.crossval.information_criteria`: Gaussian likelihood of the per-record normalised "
        "residuals, samples treated as independent, so they penalise parameters too little on these "
        "densely sampled loops: read them beside the cross-validated error).",
        "",
        "The thesis that recorded these data also scored two sine tests at 126 mm/s nominal peak velocity "
        "that it never fitted (5 mm @ 4 Hz and 10 mm @ 2 Hz, five currents each) and an earthquake-type "
        "record.  The sine tests are here as a separate **test set** "
        "(`src/mrid/data/mr_damper_utfsm_fast.h5`, from the raw DAQ files: "
        "datasets/mr_damper_utfsm_fast/README.md): no fit sees them, and the defaults are chosen by the "
        "cross-validation alone; each setting's fit on all 30 tests is scored on them at the end "
        "(`mrid compare ... --test`).  They are not a blind test any more: the need for the filter "
        "below was first seen in a plot of the 4 Hz predictions, and their scores were printed beside "
        "the cross-validation while the settings were compared.  "
        "The earthquake record is not in the public source.  Within the training data the fold that holds "
        f"out 5 mm / 3 Hz ({HARDEST}, {1e3 * hard_peak:.0f} mm/s measured peak; nominal 2 pi A f = "
        f"{1e3 * nominal_peak:.0f} mm/s) is the cross-validated case \"faster than anything in training\": "
        f"the fastest training record of that fold is {next_fastest.test} at {1e3 * next_peak:.0f} mm/s, so "
        f"the held-out tests run at {hard_peak / next_peak:.2f} x the fitted peak velocity; the unseen "
        f"126 mm/s tests reach {1e3 * fast_peak:.0f} mm/s, {fast_peak / peak:.2f} x the fastest fitted one.",
        "",
        "Every setting applies the moving average the author applied to the data (a causal average "
        "over a tenth of the period, on displacement and force, declared by each record) to the model's "
        "output as well, except those labelled \"model output unfiltered\" (release 1's fits).",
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
        "## The unseen 126 mm/s tests (the thesis' test set), RMSE/max per record",
        "",
        "Each setting's fit on all 30 tests, run on the ten records no fit saw (all outside the fitted "
        "operating envelope in velocity and frequency).",
        "",
        *fast_section(comparison),
        "",
        *PUBLISHED,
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
    parser.add_argument("--skip", action="append", default=[],
                        help="Leave out the setting with this label (repeatable; the page says so).")
    parser.add_argument("--only", action="append",
                        help="Compute only the setting with this label (repeatable; with --cache, the page "
                             "is written when every setting is cached).")
    args = parser.parse_args(argv)
    records, fast = load_utfsm(), load_utfsm_fast()
    chosen = [c for c, cost in SETTINGS if cost <= args.budget and c.label not in args.skip]
    skipped = [f"{c.label}: expected {cost:.0f} s > budget {args.budget:g} s" for c, cost in SETTINGS
               if cost > args.budget]
    skipped += [f"{c.label}: left out of this run (--skip; the machine was shared and the deadline near)"
                for c, _ in SETTINGS if c.label in args.skip]
    results = []
    for c in chosen:
        path = args.cache / f"{c.label.replace(' ', '_').replace('/', '_')}.pkl" if args.cache else None
        if path is not None and path.exists():
            row, cv = pickle.loads(path.read_bytes())
            if "test_prediction" not in row:  # cached before the test set was scored: refit once
                row = leaderboard_row(records, c, cv, test_records=fast)
                path.write_bytes(pickle.dumps((row, cv)))
            results.append((row, cv))
        elif args.only is None or c.label in args.only:
            one = compare_models(records, [c], by="test", test_records=fast)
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
    page = write_page(comparison, skipped, cli_seconds, elapsed, records, fast)
    args.output.write_text(page, encoding="utf-8")
    print(comparison.report())
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
