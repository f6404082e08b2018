"""Run a parameter table's model on measured displacement histories and score the match."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ComputationError, ExtrapolationError
from ..loops import LoopRecord, RecordSet
from .problem import prepare_records
from .result import RecordFit


@dataclass
class Prediction:
    """Per-record match of a table's model to measured loops."""

    records: list[RecordFit]
    out_of_range: str
    kind: str = "rotary"
    #: per record: its current lies outside the table's range (clamped or extrapolated)
    outside: list[bool] | None = None

    def summary(self) -> list[dict[str, Any]]:
        """JSON-safe list: test, current [A], rmse [N*m or N], nrmse, r2, rmse_over_max."""
        flags = self.outside or [False] * len(self.records)
        return [dict(r.summary(), outside_range=bool(o), out_of_range=self.out_of_range if o else None)
                for r, o in zip(self.records, flags, strict=True)]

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
        off = [r.test for r, o in zip(self.records, self.outside or [], strict=False) if o]
        if off:
            lines.append(f"outside the table's current range ({self.out_of_range}): {', '.join(off)}")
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
    """
    prepared, _ = prepare_records(records, velocity=velocity, burn_in=burn_in, smooth=smooth)
    out = []
    for r in prepared:
        try:
            model = table.model(r.current, method=method, out_of_range=out_of_range)
        except (ExtrapolationError, ComputationError) as exc:  # say which record asked for that current
            raise type(exc)(f"record {r.test!r}: {exc}") from None
        predicted = np.asarray(model.torque(r.time, r.displacement, velocity=r.velocity))
        if not np.all(np.isfinite(predicted)):
            raise ComputationError(f"record {r.test!r}: the model's prediction is not finite "
                                   f"at sample {int(np.argmax(~np.isfinite(predicted)))}")
        out.append(RecordFit.from_arrays(r, predicted))
    outside = [bool(table.outside(r.current)[0]) for r in prepared]
    return Prediction(out, out_of_range or table.out_of_range, table.kind, outside)
