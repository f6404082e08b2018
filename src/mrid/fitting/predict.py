"""Run a parameter table's model on measured displacement histories and score the match."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..envelope import warn_outside
from ..exceptions import ExtrapolationError
from ..loops import LoopRecord, RecordSet
from .problem import prepare_records
from .result import RecordFit


@dataclass
class Prediction:
    """Per-record match of a table's model to measured loops.

    ``outside`` lists, per record, what its input does outside the table's fitted
    operating envelope (empty: inside; see :mod:`mrid.envelope`).
    """

    records: list[RecordFit]
    out_of_range: str
    kind: str = "rotary"
    outside: list[list[str]] = field(default_factory=list)

    @property
    def in_envelope(self) -> list[bool]:
        """Per record: True when its input stays inside the table's operating envelope."""
        return [not o for o in self.outside] if self.outside else [True] * len(self.records)

    def summary(self) -> list[dict[str, Any]]:
        """JSON-safe list: test, current [A], rmse [N*m or N], nrmse, r2, rmse_over_max, in_envelope."""
        return [{**r.summary(), "in_envelope": inside} for r, inside in zip(self.records, self.in_envelope,
                                                                           strict=True)]

    def write_csv(self, path, kind: str | None = None) -> None:
        """Write test, current, time, displacement, measured and predicted load per sample (SI)."""
        kind = kind or self.kind
        import pandas as pd

        from .._atomic import atomic_path

        x_unit, load_unit = ("rad", "N*m") if kind == "rotary" else ("m", "N")
        frames = [pd.DataFrame({"test": r.test, "current[A]": r.current, "time[s]": r.time,
                                f"displacement[{x_unit}]": r.displacement,
                                f"measured[{load_unit}]": r.measured,
                                f"predicted[{load_unit}]": r.predicted}) for r in self.records]
        with atomic_path(path) as tmp:
            pd.concat(frames, ignore_index=True).to_csv(tmp, index=False, float_format="%.10g")

    def report(self) -> str:
        """Aligned text, one line per record."""
        rmse = f"RMSE[{'N*m' if self.kind == 'rotary' else 'N'}]"
        lines = [f"{'test':<24s} {'current[A]':>10s} {rmse:>11s} {'NRMSE':>9s} {'RMSE/max':>9s} {'R^2':>9s}"]
        for r in self.records:
            lines.append(f"{r.test:<24s} {r.current:10.4g} {r.rmse:11.5g} {r.nrmse:9.4%} "
                         f"{r.rmse_over_max:9.4%} {r.r2:9.6f}")
        n = np.sqrt(np.mean([r.nrmse**2 for r in self.records]))
        m = np.mean([r.rmse_over_max for r in self.records])
        lines.append(f"NRMSE (rms over records) = {n:.4%}; mean RMSE/max|measured| = {m:.4%}")
        return "\n".join(lines)


def predict(table, records: RecordSet | Sequence[LoopRecord], *, method: str | None = None,
            out_of_range: str | None = None, velocity: str = "auto", burn_in: float = 0.75,
            smooth: str = "auto") -> Prediction:
    """Model output at each record's current on its own displacement history.

    Parameters
    ----------
    table : ParameterTable
        Fitted (or published) parameters against current.
    records : RecordSet or sequence of LoopRecord
        Measured loops, possibly at currents the table never saw.
    method, out_of_range : str, optional
        Current law and out-of-range policy (the table's defaults when omitted).
    velocity, burn_in, smooth
        As in :func:`mrid.fitting.fit_global`; the quality figures skip the burn-in.

    Raises
    ------
    ExtrapolationError
        A record's current lies outside the table and the policy is ``"refuse"``.

    Warns
    -----
    EnvelopeWarning
        One line per record whose displacement range, peak velocity or frequency
        leaves the table's fitted operating envelope by more than 10 %.
    """
    prepared, _ = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth)
    out, outside = [], []
    for r in prepared:
        try:
            model = table.model(r.current, method=method, out_of_range=out_of_range)
        except ExtrapolationError as exc:  # say which record asked for that current
            raise ExtrapolationError(f"record {r.test!r}: {exc}") from None
        predicted = model.torque(r.time, r.displacement, velocity=r.velocity)
        out.append(RecordFit.from_arrays(r, np.asarray(predicted)))
        excess = table.envelope_excess(r.current, r.displacement, r.velocity, r.frequency)
        warn_outside(f"record {r.test!r} at {r.current:g} A", excess)
        outside.append(excess)
    return Prediction(out, out_of_range or table.out_of_range, table.kind, outside)
