"""Held-out scoring, leave-one-group-out cross-validation and model comparison.

Every fold is one call of the public fit (:func:`mrid.fitting.fit_global`) on the
training records only, followed by :func:`mrid.fitting.predict` of the fitted table
on the held-out records.  The folds run through one ``map_function(fit_fold, tasks)``
call.  ``workers=N`` (``None``: one per core; the default of ``mrid cv`` and
``mrid compare``) runs them on a Dask local cluster of N worker processes
(:func:`mrid.batch.local_client`, folds mapped by :func:`mrid.batch.dask_map`) when
dask is installed and there is more than one fold, else with the builtin :func:`map`
in this process; every fold's result is the same either way (each fit is
deterministic and runs single-threaded BLAS).  The API's default is ``workers=1``,
in this process: worker processes start by importing the calling script again, so a
script that asks for them must call under ``if __name__ == "__main__":``, as for any
process pool.  Any map-shaped scheduler can be given instead (``map_function``).

A grouping that degenerates says so: ``by="test"`` on records whose excitations are
all different (or unknown) holds out one record per fold, which is leave-one-record-out
whatever the option says; the report's header and the JSON's ``grouping`` name that.

Groups (``by``):

* ``"test"`` — leave one *excitation* out: every record with the same nominal
  displacement amplitude and frequency (all currents of one sine test) forms one
  group.  Holding out a single record would leave the same excitation at the
  neighbouring currents in the training set, which is not a test unlike the training
  data.  The excitation comes from the reader's ``metadata["nominal"]`` when present,
  else from the record's given ``amplitude`` and ``frequency``; records with neither
  form one group each.
* ``"record"`` — leave one record out.
* ``"current"`` — leave one current out (all tests at it).

Scores per held-out record: RMSE [N*m or N], NRMSE = RMSE / peak-to-peak of the
measured load [-], RMSE / max|measured| [-], all past the burn-in.  Fold and overall
means: NRMSE as the root mean square over records, RMSE/max as the plain mean (as
:class:`mrid.fitting.Prediction` reports them).  A held-out current outside the
training currents is predicted with the end row's parameters (``out_of_range=
"clamp"``, the default): continuing a current law past the data gave inadmissible
parameters (negative damping at 0 A) on the UTFSM tests.  Pass ``"extrapolate"`` to
score the extrapolated law instead.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time as _time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .envelope import EnvelopeWarning
from .exceptions import InputError
from .jsonsafe import json_safe
from .loops import LoopRecord, RecordSet

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

GROUPINGS = ("test", "record", "current")
_BY_TEXT = {"test": "excitation (all its currents)", "group": "given group"}


def _by_text(by: str) -> str:
    """What one fold holds out, in words."""
    if by.startswith("block:"):
        return f"time block of {by.split(':', 1)[1]} per record"
    return _BY_TEXT.get(by, by)
#: options of :func:`mrid.fitting.predict` that must match the fit's
_PREDICT_OPTIONS = ("velocity", "burn_in", "smooth", "moving_average")


# ---- grouping -------------------------------------------------------------------------------
def grouping_note(by: str, folds: Mapping[str, Sequence[str]], n_records: int) -> str:
    """What a grouping really holds out, when it is not what ``by`` says ('' when it is).

    ``by="test"`` or ``"current"`` with every group a single record is leave-one-record-out.
    """
    sizes = [len(tests) for tests in folds.values()]
    if by in ("test", "current") and sizes and max(sizes) == 1 and len(sizes) == n_records:
        what = ("every excitation has a single record (all different, or unknown)" if by == "test"
                else "every current has a single record")
        return f"leave one record out: {what}, so each of the {len(sizes)} folds holds out one record"
    return ""



def excitation_label(record: LoopRecord) -> str:
    """The nominal excitation of a record, e.g. ``"0.005m@3Hz"``; the test id when unknown."""
    nominal = record.metadata.get("nominal") or {}
    amp, freq = nominal.get("amplitude", record.amplitude), nominal.get("frequency", record.frequency)
    if amp is None or freq is None:
        return record.test
    unit = "rad" if record.kind == "rotary" else "m"
    return f"{float(f'{amp:.3g}'):g}{unit}@{float(f'{freq:.3g}'):g}Hz"


def time_blocks(records: Sequence[LoopRecord], by: str) -> tuple[list[LoopRecord], str]:
    """Records cut into N contiguous time blocks for ``by="block:N"`` (one long random test
    held out a block at a time), and the grouping the folds then use (``"record"``);
    other groupings pass through unchanged.
    """
    if not by.startswith("block:"):
        return list(records), by
    try:
        n = int(by.split(":", 1)[1])
    except ValueError:
        n = 0
    if n < 2:
        raise InputError(f"by {by!r}: give block:N with N >= 2 blocks per record")
    out = []
    for r in records:
        edges = np.linspace(0, r.n_samples, n + 1).astype(int)
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            cut = {f: getattr(r, f)[a:b] for f in ("time", "displacement", "load", "velocity", "current_trace")
                   if getattr(r, f) is not None}
            out.append(r.with_(test=f"{r.test}#block{k + 1}", **cut))
    return out, "record"


def group_records(records: RecordSet, by: str) -> dict[str, list[str]]:
    """Test ids per group, in order of first appearance.

    Parameters
    ----------
    records : RecordSet
        The loops.
    by : {"test", "record", "current"}
        One nominal excitation (all its currents), one record, or one current per group.
    """
    if by not in GROUPINGS:
        raise InputError(f"by must be one of {', '.join(GROUPINGS)}, got {by!r}")
    groups: dict[str, list[str]] = {}
    for r in records:
        key = {"test": excitation_label, "record": lambda rec: rec.test,
               "current": lambda rec: f"{rec.current:g}{rec.command_unit}"}[by](r)
        groups.setdefault(key, []).append(r.test)
    return groups


def select_holdout(records: RecordSet, spec: str | Sequence[str]) -> list[str]:
    """Test ids named by a hold-out spec: test ids and/or ``current=<A>`` items.

    ``"5mm3Hz0A,current=0.5"`` holds out the record ``5mm3Hz0A`` and every record
    at 0.5 A.

    Raises
    ------
    InputError
        An unknown test id, a current with no record, or a spec that holds out every record.
    """
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    if not items:
        raise InputError("holdout: no test named")
    tests = [r.test for r in records]
    chosen: list[str] = []
    for item in items:
        key, sep, value = item.partition("=")
        if sep and key.strip() == "current":
            try:
                cur = float(value)
            except ValueError:
                raise InputError(f"holdout: {value!r} is not a current in A") from None
            hits = [r.test for r in records if np.isclose(r.current, cur, rtol=0, atol=1e-9)]
            if not hits:
                raise InputError(f"holdout: no record at {cur:g} A (currents: "
                                 f"{', '.join(f'{c:g}' for c in records.currents)} A)")
        elif item in tests:
            hits = [item]
        else:
            shown = ", ".join(tests[:8]) + (", ..." if len(tests) > 8 else "")
            raise InputError(f"holdout: no test {item!r} (tests: {shown}; or current=<A>)")
        chosen += [t for t in hits if t not in chosen]
    if len(chosen) == len(records):
        raise InputError("holdout: every record is held out, none is left to fit")
    return chosen


# ---- one fold -------------------------------------------------------------------------------
@dataclass(frozen=True)
class FoldTask:
    """Everything one fold needs: the training and held-out records and the fit options."""

    label: str
    train: RecordSet
    held_out: RecordSet
    model: str
    options: Mapping[str, Any]
    out_of_range: str = "clamp"


@dataclass(frozen=True)
class FoldResult:
    """One fit without the held-out records and its scores on them.

    Attributes
    ----------
    label : str
        The held-out group.
    fit : FitResult
        The fit on the training records only.
    prediction : Prediction
        The fitted table's model on the held-out records.
    train_tests, held_out_tests : list of str
        Test ids fitted and scored.
    """

    label: str
    fit: Any
    prediction: Any
    train_tests: list[str]
    held_out_tests: list[str]

    @property
    def nrmse(self) -> float:
        """Root mean square over the held-out records of their NRMSE [-]."""
        return float(np.sqrt(np.mean([r.nrmse ** 2 for r in self.prediction.records])))

    @property
    def rmse_over_max(self) -> float:
        """Mean over the held-out records of RMSE / max|measured| [-]."""
        return float(np.mean([r.rmse_over_max for r in self.prediction.records]))

    def report(self) -> str:
        """The training fit's report, then the held-out scores (one line per record)."""
        lines = [self.fit.fit_report(), "", f"[[Held out]] {len(self.held_out_tests)} record(s), "
                 "not seen by the fit", self.prediction.report()]
        outside = [f"    {r.test}: " + "; ".join(o) for r, o in zip(self.prediction.records, self.prediction.outside,
                                                                      strict=True) if o]
        if outside:
            lines += ["outside the fitted operating envelope (+10 %):", *outside]
        return "\n".join(lines)

    def to_pandas(self) -> pd.DataFrame:
        """One row per held-out record: test, current [A], rmse [N*m or N], nrmse, rmse_over_max, r2, in_envelope."""
        import pandas as pd

        return pd.DataFrame(self.prediction.summary())

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: label, train NRMSE and fit time, held-out scores per record and their means."""
        return json_safe({"fold": self.label, "train_tests": self.train_tests,
                           "held_out_tests": self.held_out_tests, "train_nrmse": self.fit.nrmse,
                           "fit_time_s": self.fit.elapsed, "n_parameters": len(self.fit.labels),
                           "held_out_nrmse": self.nrmse, "held_out_rmse_over_max": self.rmse_over_max,
                           "held_out": self.prediction.summary()})


def fit_fold(task: FoldTask) -> FoldResult:
    """Fit ``task.train`` with :func:`mrid.fitting.fit_global`, score ``task.held_out`` with :func:`predict`.

    Envelope warnings of the held-out records are not raised here: they are kept
    per record in ``prediction.outside`` (a held-out test is expected to leave it).
    """
    from .fitting import fit_global, predict

    fit = fit_global(task.train, task.model, **task.options)
    table = fit.table(out_of_range=task.out_of_range)
    predict_options = {k: task.options[k] for k in _PREDICT_OPTIONS if k in task.options}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        prediction = predict(table, task.held_out, **predict_options)
    return FoldResult(task.label, fit, prediction, [r.test for r in task.train],
                      [r.test for r in task.held_out])


def _split(records: RecordSet, held_out: Sequence[str], label: str, model: str,
           options: Mapping[str, Any], out_of_range: str = "clamp") -> FoldTask:
    held = set(held_out)
    train = RecordSet([r for r in records if r.test not in held], records.metadata)
    test = RecordSet([r for r in records if r.test in held], records.metadata)
    return FoldTask(label, train, test, model, dict(options), out_of_range)


def fit_holdout(records: RecordSet | Sequence[LoopRecord], holdout: str | Sequence[str],
                model: str = "bouc-wen", *, out_of_range: str = "clamp", **options: Any) -> FoldResult:
    """Fit without the held-out records and score them.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        All loops.
    holdout : str or sequence of str
        Test ids and/or ``current=<A>`` items (:func:`select_holdout`).
    model : str
        Model name.
    out_of_range : {"clamp", "extrapolate", "refuse"}
        Current law outside the training currents (see the module notes).
    **options
        Keyword arguments of :func:`mrid.fitting.fit_global`.

    Returns
    -------
    FoldResult
        The training fit and the held-out scores.
    """
    records = records if isinstance(records, RecordSet) else RecordSet(list(records))
    chosen = select_holdout(records, holdout)
    return fit_fold(_split(records, chosen, ",".join(chosen), model, options, out_of_range))


# ---- cross-validation -----------------------------------------------------------------------
@dataclass(frozen=True)
class CrossValidation:
    """Leave-one-group-out cross-validation of one model (and setting).

    Attributes
    ----------
    model : str
        Model name.
    by : str
        Grouping (``"test"``, ``"record"`` or ``"current"``).
    folds : list of FoldResult
        One per group, in group order.
    elapsed : float
        Wall time of all folds [s].
    label : str
        Name of the setting (the model name unless given).
    """

    model: str
    by: str
    folds: list[FoldResult]
    elapsed: float
    label: str = ""
    options: dict[str, Any] = field(default_factory=dict)
    #: what the grouping really holds out when it degenerates (:func:`grouping_note`), else ''
    note: str = ""
    #: where the folds ran: ``"serial"``, ``"dask local cluster (N workers)"`` or ``"given map"``
    ran_on: str = "serial"

    @property
    def held_out_records(self) -> list[Any]:
        """Every held-out record's match, fold by fold."""
        return [r for f in self.folds for r in f.prediction.records]

    @property
    def nrmse(self) -> float:
        """Root mean square over all held-out records of their NRMSE [-]."""
        return float(np.sqrt(np.mean([r.nrmse ** 2 for r in self.held_out_records])))

    @property
    def rmse_over_max(self) -> float:
        """Mean over all held-out records of RMSE / max|measured| [-]."""
        return float(np.mean([r.rmse_over_max for r in self.held_out_records]))

    def fold(self, label: str) -> FoldResult:
        """The fold that held out group ``label``."""
        for f in self.folds:
            if f.label == label:
                return f
        raise KeyError(label)

    def report(self) -> str:
        """Aligned text: one line per fold, then the means."""
        head = (f"{'held out':<22s} {'records':>7s} {'train NRMSE':>11s} {'NRMSE':>8s} "
                f"{'RMSE/max':>8s} {'worst':>8s} {'fit[s]':>7s}")
        how = f"leave one {_by_text(self.by)} out" + (f", which here is {self.note}" if self.note else "")
        lines = [f"cross-validation of {self.label or self.model} ({how}; "
                 f"{len(self.folds)} folds, {self.elapsed:.1f} s, {self.ran_on})", head]
        for f in self.folds:
            worst = max(r.rmse_over_max for r in f.prediction.records)
            lines.append(f"{f.label:<22s} {len(f.held_out_tests):7d} {f.fit.nrmse:11.4%} {f.nrmse:8.4%} "
                         f"{f.rmse_over_max:8.4%} {worst:8.4%} {f.fit.elapsed:7.2f}")
        lines.append(f"held-out NRMSE (rms over {len(self.held_out_records)} records) = {self.nrmse:.4%}; "
                     f"mean held-out RMSE/max|measured| = {self.rmse_over_max:.4%}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: settings, means and every fold."""
        grouping = {"by": self.by, "folds": len(self.folds), "degenerate": bool(self.note),
                    "holds_out": "record" if self.note else self.by, "note": self.note or None}
        return json_safe({"model": self.model, "label": self.label or self.model, "by": self.by,
                           "grouping": grouping, "ran_on": self.ran_on,
                           "options": self.options, "elapsed_s": self.elapsed,
                           "held_out_nrmse": self.nrmse, "held_out_rmse_over_max": self.rmse_over_max,
                           "folds": [f.to_dict() for f in self.folds]})

    def to_pandas(self) -> pd.DataFrame:
        """One row per held-out record: fold, test, current [A], rmse [N*m or N], nrmse, rmse_over_max, r2."""
        import pandas as pd

        rows = []
        for f in self.folds:
            for rec in f.to_dict()["held_out"]:
                rows.append({"model": self.label or self.model, "fold": f.label, **rec,
                             "train_nrmse": f.fit.nrmse, "fit_time_s": f.fit.elapsed})
        return pd.DataFrame(rows)


@contextlib.contextmanager
def fold_map(workers: int | None, n_folds: int) -> Iterator[tuple[Callable[[Callable, Iterable], Iterable], str]]:
    """(map function, where it runs) for ``n_folds`` folds on ``workers`` local processes.

    ``workers`` None: one per core.  More than one worker (and fold) with dask installed:
    a Dask local cluster (:func:`mrid.batch.local_client`), one fold per task
    (:func:`mrid.batch.dask_map`); otherwise the builtin :func:`map` in this process.
    """
    from .parallel import dask_available, dask_map, local_client

    n = (os.cpu_count() or 1) if workers is None else workers
    if n < 1:
        raise InputError(f"workers must be at least 1, got {n}")
    n = min(n, max(n_folds, 1))
    if n > 1 and dask_available():
        with local_client(n, warm_up=False) as client:
            yield dask_map(client, chunk=1), f"dask local cluster, {n} workers"
    else:
        yield map, "serial" if n == 1 or workers is None else "serial (dask is not installed)"


def cross_validate(records: RecordSet | Sequence[LoopRecord], model: str = "bouc-wen", *, by: str = "test",
                   groups: Mapping[str, Sequence[str]] | None = None,
                   map_function: Callable[[Callable, Iterable], Iterable] | None = None, workers: int | None = 1,
                   label: str = "", out_of_range: str = "clamp", **options: Any) -> CrossValidation:
    """Leave-one-group-out cross-validation through the public fit.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        All loops.
    model : str
        Model name.
    by : {"test", "record", "current", "block:N"}
        Grouping (see the module notes; ``"test"`` leaves one excitation out;
        ``"block:N"`` cuts every record into N contiguous time blocks and leaves one
        block out: one long random-command test).
    groups : mapping of str to list of str, optional
        Explicit folds (label -> held-out test ids) instead of ``by``; they need not
        cover every record (e.g. only the hardest test held out).
    map_function : callable, optional
        ``map_function(fit_fold, tasks)`` runs the folds (any map-shaped scheduler,
        e.g. ``mrid.batch.dask_map(client)``); None: :func:`fold_map` with ``workers``.
    workers : int or None
        Local worker processes for the folds when no ``map_function`` is given: 1 (the
        default) serially in this process, None one per core (from a script: under
        ``if __name__ == "__main__":``).  The results are the same either way.
    label : str
        Name of this setting in reports (default: the model name).
    out_of_range : {"clamp", "extrapolate", "refuse"}
        Current law outside a fold's training currents (see the module notes).
    **options
        Keyword arguments of :func:`mrid.fitting.fit_global`, used by every fold.

    Raises
    ------
    InputError
        Fewer than two groups, or a group naming an unknown test.
    """
    if groups is None:
        blocks, grouping = time_blocks(list(records), by)
        records = RecordSet(blocks)
    else:
        grouping = by
    records = records if isinstance(records, RecordSet) else RecordSet(list(records))
    tasks, note = _fold_tasks(records, model, grouping, groups, out_of_range, options)
    if map_function is not None:
        return _run_folds(tasks, map_function, "given map", model, by, groups, label, note, options)
    with fold_map(workers, len(tasks)) as (mapper, where):
        return _run_folds(tasks, mapper, where, model, by, groups, label, note, options)


def _fold_tasks(records: RecordSet, model: str, by: str, groups: Mapping[str, Sequence[str]] | None,
                out_of_range: str, options: Mapping[str, Any]) -> tuple[list[FoldTask], str]:
    """The folds' tasks, checked, and the grouping's note (:func:`grouping_note`)."""
    folds = dict(groups) if groups is not None else group_records(records, by)
    if groups is None and len(folds) < 2:
        raise InputError(f"cross-validation by {by}: the loops hold only one group ({next(iter(folds))})")
    known = {r.test for r in records}
    for name, tests in folds.items():
        unknown = sorted(set(tests) - known)
        if unknown:
            raise InputError(f"fold {name!r}: no test {', '.join(unknown)}")
        if len(set(tests)) == len(records):
            raise InputError(f"fold {name!r} holds out every record")
    tasks = [_split(records, tests, name, model, options, out_of_range) for name, tests in folds.items()]
    return tasks, grouping_note(by, folds, len(records)) if groups is None else ""


def _run_folds(tasks: list[FoldTask], map_function: Callable, where: str, model: str, by: str,
               groups: Mapping[str, Sequence[str]] | None, label: str, note: str,
               options: Mapping[str, Any]) -> CrossValidation:
    t0 = _time.perf_counter()
    results = list(map_function(fit_fold, tasks))
    return CrossValidation(model, by if groups is None else "group", results, _time.perf_counter() - t0,
                           label or model, json_safe(options), note, where)


# ---- model comparison -----------------------------------------------------------------------
def information_criteria(record_fits: Sequence[Any], n_parameters: int) -> tuple[float, float, int]:
    """(AIC, BIC, number of samples n) of a model's match to records.

    Parameters
    ----------
    record_fits : sequence of RecordFit
        Measured and modelled load per record (a fit's ``records``, or a
        :func:`mrid.fitting.predict` of the full-rate records: use the latter to compare
        models fitted on differently decimated data, since the criteria are comparable
        only on the same samples).
    n_parameters : int
        Free parameters of the fit, k.

    Notes
    -----
    The ``aic``, ``bic`` and ``ndata`` of :class:`mrid.fitting.statistics.FitStatistics`
    (lmfit's definitions): the Gaussian log-likelihood of the residuals normalised per
    record by the peak-to-peak of its measured load (the fit's own objective, so records of
    different load weigh alike), chisqr = sum over records of n_r NRMSE_r^2;
    AIC = n ln(chisqr/n) + 2k, BIC = n ln(chisqr/n) + k ln n.  Samples are treated as
    independent; densely sampled, filtered loops are not, so both criteria penalise
    parameters too little: read them with the cross-validated error beside them.
    """
    from .fitting.statistics import FitStatistics

    stats = FitStatistics.of(record_fits, n_parameters)
    return stats.aic, stats.bic, stats.ndata


def leaderboard_row(records: RecordSet, candidate: Candidate, cv: CrossValidation, *,
                    test_records: RecordSet | None = None, **options: Any) -> dict[str, Any]:
    """One leaderboard row: fit ``candidate`` on all records, score it at the full sample rate.

    Train NRMSE, AIC and BIC come from the fitted table's prediction of every record at
    its full rate (the same samples for every candidate, however its fit was decimated).
    With ``test_records`` (tests no fit saw, e.g. faster ones) the row also carries
    ``test_nrmse``, ``test_rmse_over_max`` and ``test_prediction`` (the
    :class:`mrid.fitting.Prediction` of the all-records fit on them; not JSON).
    """
    from .fitting import fit_global, predict

    opts = {**options, **candidate.options}
    predict_opts = {k: opts[k] for k in _PREDICT_OPTIONS if k in opts}
    fit = fit_global(records, candidate.model, **opts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # the fitted records: inside by construction
        full = predict(fit.table(), records, **predict_opts)
    stats = full.statistics(fit.nvarys)  # the full-rate samples: the same for every candidate
    row = {"label": candidate.label, "model": candidate.model, "n_parameters": fit.nvarys,
           "train_nrmse": float(np.sqrt(np.mean([r.nrmse ** 2 for r in full.records]))),
           "cv_nrmse": cv.nrmse, "cv_rmse_over_max": cv.rmse_over_max, "aic": stats.aic, "bic": stats.bic,
           "n_samples": stats.ndata, "fit_time_s": fit.elapsed, "cv_time_s": cv.elapsed}
    if test_records is not None:
        with warnings.catch_warnings():
            # leaving the envelope is the point of a test set; in_envelope records it per test
            warnings.simplefilter("ignore", EnvelopeWarning)
            test = predict(fit.table(), test_records, **predict_opts)
        row.update(test_nrmse=float(np.sqrt(np.mean([r.nrmse ** 2 for r in test.records]))),
                   test_rmse_over_max=float(np.mean([r.rmse_over_max for r in test.records])),
                   test_prediction=test)
    return row


@dataclass(frozen=True)
class Candidate:
    """One entry of a comparison: a label, a model and its fit options."""

    label: str
    model: str
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Comparison:
    """A leaderboard of models (or settings), best cross-validated RMSE/max first.

    Each row: label, model, n_parameters, train_nrmse [-] (the fit on all records,
    scored at the full sample rate), cv_nrmse [-], cv_rmse_over_max [-], aic, bic,
    n_samples (those AIC/BIC count), fit_time_s [s] (the fit on all records),
    cv_time_s [s] (all folds).
    """

    by: str
    rows: list[dict[str, Any]]
    cross_validations: list[CrossValidation]

    @property
    def has_test(self) -> bool:
        """True when the rows score a separate test set (``test_records``)."""
        return bool(self.rows) and "test_rmse_over_max" in self.rows[0]

    def report(self) -> str:
        """Aligned text leaderboard."""
        test_head = f" {'test NRMSE':>10s} {'test RMSE/max':>13s}" if self.has_test else ""
        head = (f"{'model':<28s} {'params':>6s} {'train NRMSE':>11s} {'CV NRMSE':>9s} {'CV RMSE/max':>11s}"
                f"{test_head} {'AIC':>12s} {'BIC':>12s} {'fit[s]':>7s} {'CV[s]':>7s}")
        note = self.cross_validations[0].note if self.cross_validations else ""
        how = f"leave one {_by_text(self.by)} out" + (f", which here is {note}" if note else "")
        lines = [f"model comparison (cross-validated: {how})", head]
        for r in self.rows:
            test = f" {r['test_nrmse']:10.4%} {r['test_rmse_over_max']:13.4%}" if self.has_test else ""
            lines.append(f"{r['label']:<28s} {r['n_parameters']:6d} {r['train_nrmse']:11.4%} {r['cv_nrmse']:9.4%} "
                         f"{r['cv_rmse_over_max']:11.4%}{test} {r['aic']:12.6g} {r['bic']:12.6g} "
                         f"{r['fit_time_s']:7.2f} {r['cv_time_s']:7.1f}")
        if self.has_test:
            lines.append("test: each model's fit on all the loops, run on the separate test loops (never fitted)")
        return "\n".join(lines)

    def plain_rows(self) -> list[dict[str, Any]]:
        """The rows without their ``test_prediction`` objects, plus ``test_records`` (the
        per-test rows of that prediction) when there is a test set."""
        out = []
        for r in self.rows:
            row = {k: v for k, v in r.items() if k != "test_prediction"}
            if "test_prediction" in r:
                row["test_records"] = r["test_prediction"].summary()
            out.append(row)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: the leaderboard rows and every cross-validation."""
        grouping = self.cross_validations[0].to_dict()["grouping"] if self.cross_validations else None
        return json_safe({"by": self.by, "grouping": grouping, "leaderboard": self.plain_rows(),
                           "cross_validations": [cv.to_dict() for cv in self.cross_validations]})

    def to_pandas(self) -> pd.DataFrame:
        """The leaderboard as a DataFrame (one row per model, columns as :attr:`rows`, without
        the per-test details)."""
        import pandas as pd

        return pd.DataFrame([{k: v for k, v in r.items() if k != "test_records"} for r in self.plain_rows()])


def _candidate(item: str | Candidate | tuple) -> Candidate:
    if isinstance(item, Candidate):
        return item
    if isinstance(item, str):
        return Candidate(item, item)
    return Candidate(*item)


def compare_models(records: RecordSet | Sequence[LoopRecord],
                   models: Sequence[str | Candidate | tuple[str, str, Mapping[str, Any]]], *,
                   by: str = "test", groups: Mapping[str, Sequence[str]] | None = None,
                   map_function: Callable[[Callable, Iterable], Iterable] | None = None, workers: int | None = 1,
                   test_records: RecordSet | Sequence[LoopRecord] | None = None, **options: Any) -> Comparison:
    """Fit and cross-validate several models (or settings) on the same folds.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        All loops.
    models : sequence
        Model names, or :class:`Candidate` / ``(label, model, options)`` entries for
        settings of one model (e.g. per-current shape: ``shared=["A", "n"]``).
    by, groups, map_function, workers
        As :func:`cross_validate` (one local cluster serves every candidate's folds).
    test_records : RecordSet or sequence of LoopRecord, optional
        A separate test set no fit sees (e.g. tests faster than any fitted one): each
        model's fit on all ``records`` is also scored on it (``test_nrmse``,
        ``test_rmse_over_max``; the ranking stays by cross-validated error, since
        choosing by the test set would make it a training set).
    **options
        Fit options common to every candidate (a candidate's own options override).
    """
    records = records if isinstance(records, RecordSet) else RecordSet(list(records))
    candidates = [_candidate(m) for m in models]
    if not candidates:
        raise InputError("compare: no model given")
    if test_records is not None:
        test_records = test_records if isinstance(test_records, RecordSet) else RecordSet(list(test_records))
        if test_records.kind != records.kind:
            raise InputError(f"compare: the test loops are {test_records.kind}, the fitted loops {records.kind}")
    rows, cvs = [], []
    n_folds = len(groups) if groups is not None else len(group_records(records, by))
    where = "given map"
    with contextlib.ExitStack() as stack:
        if map_function is None:
            map_function, where = stack.enter_context(fold_map(workers, n_folds))
        for c in candidates:
            cv = cross_validate(records, c.model, by=by, groups=groups, map_function=map_function,
                                label=c.label, **{**options, **c.options})
            cv = dataclasses.replace(cv, ran_on=where)
            rows.append(leaderboard_row(records, c, cv, test_records=test_records, **options))
            cvs.append(cv)
    order = np.argsort([r["cv_rmse_over_max"] for r in rows], kind="stable")
    return Comparison(cvs[0].by, [rows[k] for k in order], [cvs[k] for k in order])

