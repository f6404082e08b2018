"""Run a parameter table's model on measured displacement histories and score the match."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..csvsafe import spreadsheet_safe
from ..envelope import TestedInput, inputs_tested, tested_input, warn_outside
from ..exceptions import ComputationError, ExtrapolationError, InputError
from ..frozen import FrozenData
from ..jsonsafe import json_safe
from ..limits import sample_count
from ..loops import LoopRecord, RecordSet
from ..units import KIND_UNITS
from .problem import prepare_records
from .result import RecordFit
from .statistics import FitStatistics

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

    from ..tables import ParameterTable
from .zeros import estimate_load_zero, fitted_load_zeros


@dataclass(frozen=True)
class Prediction(FrozenData):
    """Per-record match of a table's model to measured loops (immutable all the way down:
    tuples and read-only arrays, :mod:`mrid.frozen`).

    ``outside`` lists, per record, what its input does outside the table's fitted
    operating envelope (empty: inside; see :mod:`mrid.envelope`).
    """

    records: Sequence[RecordFit]
    out_of_range: str
    kind: str = "rotary"
    #: per record, the predicted load of every parameter set drawn from the fit's
    #: covariance, shape (samples, N) [N*m or N]; None without ``samples``
    ensembles: Sequence[np.ndarray] | None = None
    #: per record, what its input does outside the table's operating envelope (empty: inside)
    outside: Sequence[Sequence[str]] = field(default_factory=tuple)
    #: per record: its current lies outside the table's current range (clamped or extrapolated)
    outside_range: Sequence[bool] = field(default_factory=tuple)
    #: what the records' currents hold: coil currents "A" or command voltages "V"
    command_unit: str = "A"
    #: per record, the load zero estimated from its own samples and added to the model's
    #: output (``zeros="estimate"``, the default for a table fitted with zeros per record)
    #: [N*m or N]; empty when none was estimated
    zeros: Sequence[float] = field(default_factory=tuple)
    #: why the zeros were estimated (said in the report)
    zeros_reason: str = ""

    @property
    def in_envelope(self) -> list[bool]:
        """Per record: True when its input stays inside the table's operating envelope."""
        return [not o for o in self.outside] if self.outside else [True] * len(self.records)

    def bands(self, percentiles: Sequence[float] = (5.0, 50.0, 95.0)) -> list[np.ndarray]:
        """Per record, the pointwise percentiles of the ensemble, shape (len(percentiles), N) [N*m or N]."""
        if self.ensembles is None:
            raise InputError("this prediction has no ensemble (ask for samples)")
        return [np.percentile(e, percentiles, axis=0) for e in self.ensembles]

    def summary(self) -> list[dict[str, Any]]:
        """The ``"records"`` list of :meth:`to_dict`: test, current [A], rmse [N*m or N], nrmse,
        r2, rmse_over_max, in_envelope, outside_range (the current is outside the table's
        range) and out_of_range (the policy used there, else None); ``load_zero`` [N*m or N]
        when each record's zero was estimated from its own samples.

        With an ensemble also ``band_width_rms`` (RMS of the p95 - p05 width [N*m or N])
        and ``measured_in_band`` (fraction of measured samples inside the band [1]).
        """
        flags = self.outside_range or [False] * len(self.records)
        out = [{**r.to_dict(), "in_envelope": inside, "outside_range": bool(off),
                "out_of_range": self.out_of_range if off else None}
               for r, inside, off in zip(self.records, self.in_envelope, flags, strict=True)]
        for row, zero in zip(out, self.zeros, strict=False):
            row["load_zero"] = zero
        if self.ensembles is not None:
            for row, r, (lo, _, hi) in zip(out, self.records, self.bands(), strict=True):
                row["band_width_rms"] = float(np.sqrt(np.mean((hi - lo) ** 2)))
                row["measured_in_band"] = float(np.mean((r.measured >= lo) & (r.measured <= hi)))
        return out

    def statistics(self, nvarys: int) -> FitStatistics:
        """lmfit's statistics (ndata, nfree, chisqr, redchi, aic, bic) of this match for a fit
        with ``nvarys`` free values (a :class:`FitResult`'s ``nvarys``): comparable between
        models scored on the same records, whatever each fit's decimation."""
        return FitStatistics.of(self.records, nvarys)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: kind, out-of-range policy and the per-record rows of :meth:`summary`."""
        return json_safe({"kind": self.kind, "out_of_range": self.out_of_range, "records": self.summary()})

    def to_pandas(self) -> pd.DataFrame:
        """One row per record: the quality figures of :meth:`to_dict`."""
        import pandas as pd

        return pd.DataFrame(self.summary())

    def plot(self, path: str | os.PathLike[str] | None = None, **kwargs: Any) -> Figure | None:
        """Measured and predicted loops (:func:`mrid.plotting.plot_fit`)."""
        from ..plotting import plot_fit

        return plot_fit(self, path, **kwargs)

    def write_csv(self, path: str | os.PathLike[str], kind: str | None = None) -> None:
        """Write test, current, time, displacement, measured and predicted load per sample (SI)."""
        kind = kind or self.kind
        import pandas as pd

        from .._atomic import atomic_path

        x_unit, load_unit = KIND_UNITS[kind]["displacement"], KIND_UNITS[kind]["load"]
        command = "command[V]" if self.command_unit == "V" else "current[A]"
        frames = [pd.DataFrame({"test": r.test, command: r.current, "time[s]": r.time,
                                f"displacement[{x_unit}]": r.displacement,
                                f"measured[{load_unit}]": r.measured,
                                f"predicted[{load_unit}]": r.predicted}) for r in self.records]
        if self.ensembles is not None:
            for frame, band in zip(frames, self.bands(), strict=True):
                for name, col in zip(("p05", "p50", "p95"), band, strict=True):
                    frame[f"predicted_{name}[{load_unit}]"] = col
        with atomic_path(path) as tmp:
            spreadsheet_safe(pd.concat(frames, ignore_index=True)).to_csv(tmp, index=False, float_format="%.10g")

    def report(self) -> str:
        """Aligned text, one line per record."""
        rmse = f"RMSE[{KIND_UNITS[self.kind]['load']}]"
        command = "command[V]" if self.command_unit == "V" else "current[A]"
        lines = [f"{'test':<24s} {command:>10s} {rmse:>11s} {'NRMSE':>9s} {'RMSE/max':>9s} {'R^2':>9s}"]
        for r in self.records:
            lines.append(f"{r.test:<24s} {r.current:10.4g} {r.rmse:11.5g} {r.nrmse:9.4%} "
                         f"{r.rmse_over_max:9.4%} {r.r2:9.6f}")
        n = np.sqrt(np.mean([r.nrmse**2 for r in self.records]))
        m = np.mean([r.rmse_over_max for r in self.records])
        lines.append(f"NRMSE (rms over records) = {n:.4%}; mean RMSE/max|measured| = {m:.4%}")
        if self.zeros:
            unit = KIND_UNITS[self.kind]["load"]
            found = ", ".join(f"{r.test} {z:+.4g} {unit}" for r, z in zip(self.records, self.zeros, strict=True))
            lines.append(f"load zero of each record estimated from its own samples (the mean residual past the "
                         f"burn-in; {self.zeros_reason}): {found}")
        off = [r.test for r, o in zip(self.records, self.outside_range, strict=False) if o]
        if off:
            lines.append(f"outside the table's current range ({self.out_of_range}): {', '.join(off)}")
        if self.ensembles is not None:
            unit = "N*m" if self.kind == "rotary" else "N"
            lines.append(f"prediction band p05-p95 from {self.ensembles[0].shape[0]} parameter sets "
                         "drawn from the fit's covariance:")
            for row in self.summary():
                lines.append(f"  {row['test']:<22s} RMS width {row['band_width_rms']:.5g} {unit}; "
                             f"measured inside {row['measured_in_band']:.1%}")
        return "\n".join(lines)


@inputs_tested.register(Prediction)
def _prediction_inputs(source: Prediction, table: Any, kind: str) -> list[TestedInput]:
    """A prediction's records against ``table``'s envelope; its own flags (frequency included) kept."""
    flags = list(source.in_envelope)
    return [tested_input(table, str(r.test), float(r.current), r.displacement, r.velocity, None, flags[k], kind)
            for k, r in enumerate(source.records)]


def predict(table: ParameterTable, records: RecordSet | Sequence[LoopRecord], *, method: str | None = None,
            out_of_range: str | None = None, velocity: str = "auto", burn_in: float = 0.75,
            smooth: str = "auto", moving_average: object = "auto", samples: int = 0,
            seed: int | None = None, zeros: str = "auto") -> Prediction:
    """Model output at each record's current on its own displacement history.

    Parameters
    ----------
    table : ParameterTable
        Fitted (or published) parameters against current.
    records : RecordSet or sequence of LoopRecord
        Measured loops, possibly at currents the table never saw.
    method, out_of_range : str, optional
        Current law and out-of-range policy (the table's defaults when omitted).
    velocity, burn_in, smooth, moving_average
        As in :func:`mrid.fitting.fit_global`; the quality figures skip the burn-in
        (and the filter's tail).  A record smoothed on the rig (``moving_average``)
        is compared with the model's output smoothed the same way.
    samples : int
        Number of parameter sets drawn from the table's covariance
        (:meth:`ParameterTable.sample`) for prediction bands; 0 for none.
    seed : int, optional
        Seed of those draws.
    zeros : {"auto", "estimate", "table"}
        The records' load zeros: ``"estimate"`` each from its own samples (the mean of
        measured minus modelled load past the burn-in, added to the prediction: a sensor
        zero calibrated per test), ``"table"`` none (the table's offset only), ``"auto"``
        estimates when the table was fitted with a zero per record
        (:mod:`mrid.fitting.zeros`).

    Raises
    ------
    ExtrapolationError
        A record's current lies outside the table and the policy is ``"refuse"``.
    TableError
        ``samples`` asked of a table without a covariance.
    ComputationError
        An extrapolated parameter outside its bounds, or a prediction that is not finite
        (named by record).

    Warns
    -----
    EnvelopeWarning
        One line per record whose displacement range, peak velocity or frequency
        leaves the table's fitted operating envelope by more than 10 %.
    """
    sample_count(samples, "samples")
    if zeros not in ("auto", "estimate", "table"):
        raise InputError(f"zeros must be 'auto', 'estimate' or 'table', got {zeros!r}")
    estimate = zeros == "estimate" or (zeros == "auto" and fitted_load_zeros(table))
    unit = getattr(records, "command_unit", None) or next(iter(records)).command_unit
    if unit != table.command_unit:
        what = {"A": "coil currents [A]", "V": "command voltages [V]"}
        raise InputError(f"the table is fitted to {what[table.command_unit]}, the records give {what[unit]}: "
                         "predict records of the table's command unit (a header voltage[V] or "
                         "--units current=V for voltages)")
    prepared, _ = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth,
                                  moving_average=moving_average)
    # the ensemble holds every drawn set's prediction of every record: bounded before drawing
    samples = sample_count(samples, "samples", values_per_set=sum(r.time.size for r in prepared))
    draws = table.sample(samples, seed) if samples else []
    out, ensembles, outside, found = [], [], [], []
    for r, source in zip(prepared, records, strict=True):
        try:
            if getattr(source, "varying_command", False):  # the command sample by sample, through the filter
                predicted = r.smooth(np.asarray(table.simulate(r.time, r.displacement, source.command,
                                                               velocity=r.velocity, method=method,
                                                               out_of_range=out_of_range, envelope=False)))
            else:
                # the record is checked below, with its frequency: the model need not warn too
                model = table.model(r.current, envelope=False, method=method, out_of_range=out_of_range)
                predicted = r.smooth(np.asarray(model.torque(r.time, r.displacement, velocity=r.velocity)))
        except (ExtrapolationError, ComputationError) as exc:  # say which record asked for that current
            raise type(exc)(f"record {r.test!r}: {exc}") from None
        _check_finite(predicted, f"record {r.test!r}: the model's prediction")
        if estimate:
            found.append(estimate_load_zero(r.load, predicted, r.used))
            predicted = predicted + found[-1]
        out.append(RecordFit.from_arrays(r, predicted))
        if draws:
            try:
                ensemble = np.array([r.smooth(np.asarray(d.model(r.current, method=method, out_of_range=out_of_range)
                                     .torque(r.time, r.displacement, velocity=r.velocity))) for d in draws])
            except ComputationError as exc:
                raise ComputationError(f"record {r.test!r}: a parameter set drawn from the covariance: {exc}") from None
            _check_finite(ensemble, f"record {r.test!r}: a prediction of the ensemble")
            if estimate:  # each drawn device meets the record's zero as the fitted one did
                ensemble += np.mean(r.load[r.used] - ensemble[:, r.used], axis=1)[:, None]
            ensembles.append(ensemble)
        excess = table.envelope_excess(r.current, r.displacement, r.velocity, r.frequency)
        warn_outside(f"record {r.test!r} at {r.current:g} {table.command_unit}", excess)
        outside.append(excess)
    outside_range = [bool(table.outside(r.current)[0]) for r in prepared]
    return Prediction(out, out_of_range or table.out_of_range, table.kind, ensembles if draws else None, outside,
                      outside_range, zeros=found,
                      zeros_reason="the table was fitted with a zero per record" if zeros == "auto"
                      else "zeros='estimate'", command_unit=table.command_unit)


def _check_finite(values: np.ndarray, what: str) -> None:
    """A non-finite prediction is a failed computation, never a silent NaN figure."""
    if not np.all(np.isfinite(values)):
        k = int(np.argmax(~np.isfinite(values.ravel())))
        raise ComputationError(f"{what} is not finite at sample {k % values.shape[-1]}")
