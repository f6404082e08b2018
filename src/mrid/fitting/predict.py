"""Run a parameter table's model on measured displacement histories and score the match."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..envelope import TestedInput, inputs_tested, tested_input, warn_outside
from ..exceptions import ComputationError, ExtrapolationError, InputError
from ..frozen import FrozenData
from ..jsonsafe import json_safe
from ..loops import LoopRecord, RecordSet
from ..units import KIND_UNITS
from .problem import prepare_records
from .result import RecordFit
from .statistics import FitStatistics

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

    from ..tables import ParameterTable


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
        range) and out_of_range (the policy used there, else None).

        With an ensemble also ``band_width_rms`` (RMS of the p95 - p05 width [N*m or N])
        and ``measured_in_band`` (fraction of measured samples inside the band [1]).
        """
        flags = self.outside_range or [False] * len(self.records)
        out = [{**r.to_dict(), "in_envelope": inside, "outside_range": bool(off),
                "out_of_range": self.out_of_range if off else None}
               for r, inside, off in zip(self.records, self.in_envelope, flags, strict=True)]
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
        frames = [pd.DataFrame({"test": r.test, "current[A]": r.current, "time[s]": r.time,
                                f"displacement[{x_unit}]": r.displacement,
                                f"measured[{load_unit}]": r.measured,
                                f"predicted[{load_unit}]": r.predicted}) for r in self.records]
        if self.ensembles is not None:
            for frame, band in zip(frames, self.bands(), strict=True):
                for name, col in zip(("p05", "p50", "p95"), band, strict=True):
                    frame[f"predicted_{name}[{load_unit}]"] = col
        with atomic_path(path) as tmp:
            pd.concat(frames, ignore_index=True).to_csv(tmp, index=False, float_format="%.10g")

    def report(self) -> str:
        """Aligned text, one line per record."""
        rmse = f"RMSE[{KIND_UNITS[self.kind]['load']}]"
        lines = [f"{'test':<24s} {'current[A]':>10s} {rmse:>11s} {'NRMSE':>9s} {'RMSE/max':>9s} {'R^2':>9s}"]
        for r in self.records:
            lines.append(f"{r.test:<24s} {r.current:10.4g} {r.rmse:11.5g} {r.nrmse:9.4%} "
                         f"{r.rmse_over_max:9.4%} {r.r2:9.6f}")
        n = np.sqrt(np.mean([r.nrmse**2 for r in self.records]))
        m = np.mean([r.rmse_over_max for r in self.records])
        lines.append(f"NRMSE (rms over records) = {n:.4%}; mean RMSE/max|measured| = {m:.4%}")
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
            seed: int | None = None) -> Prediction:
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
    if not isinstance(samples, (int, np.integer)) or isinstance(samples, bool) or samples < 0:
        raise InputError(f"samples must be a whole number >= 0, got {samples!r}")
    draws = table.sample(int(samples), seed) if samples else []
    prepared, _ = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth,
                                  moving_average=moving_average)
    out, ensembles, outside = [], [], []
    for r in prepared:
        try:
            # the record is checked below, with its frequency: the model need not warn too
            model = table.model(r.current, envelope=False, method=method, out_of_range=out_of_range)
        except (ExtrapolationError, ComputationError) as exc:  # say which record asked for that current
            raise type(exc)(f"record {r.test!r}: {exc}") from None
        predicted = r.smooth(np.asarray(model.torque(r.time, r.displacement, velocity=r.velocity)))
        _check_finite(predicted, f"record {r.test!r}: the model's prediction")
        out.append(RecordFit.from_arrays(r, predicted))
        if draws:
            try:
                ensemble = np.array([r.smooth(np.asarray(d.model(r.current, method=method, out_of_range=out_of_range)
                                     .torque(r.time, r.displacement, velocity=r.velocity))) for d in draws])
            except ComputationError as exc:
                raise ComputationError(f"record {r.test!r}: a parameter set drawn from the covariance: {exc}") from None
            _check_finite(ensemble, f"record {r.test!r}: a prediction of the ensemble")
            ensembles.append(ensemble)
        excess = table.envelope_excess(r.current, r.displacement, r.velocity, r.frequency)
        warn_outside(f"record {r.test!r} at {r.current:g} A", excess)
        outside.append(excess)
    outside_range = [bool(table.outside(r.current)[0]) for r in prepared]
    return Prediction(out, out_of_range or table.out_of_range, table.kind, ensembles if draws else None, outside,
                      outside_range)


def _check_finite(values: np.ndarray, what: str) -> None:
    """A non-finite prediction is a failed computation, never a silent NaN figure."""
    if not np.all(np.isfinite(values)):
        k = int(np.argmax(~np.isfinite(values.ravel())))
        raise ComputationError(f"{what} is not finite at sample {k % values.shape[-1]}")
