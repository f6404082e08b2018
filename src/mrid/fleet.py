"""The fleet view of a batch: summary file, robust outlier flags, figure, a device's place.

A fleet is many units of one design fitted the same way (:func:`mrid.batch.fit_many`).
Each gauge invariant at each current is one column of the summary; a device is an
outlier in a column when it lies beyond ``median +- k * MAD`` of the fleet's ``ok``
devices, where MAD is the median absolute deviation scaled by 1.4826 (so that it
estimates the standard deviation of normal data) and ``k = 3.5`` by default: the
modified z-score rule of Iglewicz and Hoaglin (1993), *How to Detect and Handle
Outliers*, ASQC.  Median and MAD tolerate up to half the fleet being odd, so one
bad unit barely moves the band that should catch it (a standard deviation would).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ._atomic import atomic_path
from .csvsafe import spreadsheet_safe, spreadsheet_unsafe
from .exceptions import InputError
from .limits import max_line_bytes, regular_file

#: the MAD of normal data times this is its standard deviation
MAD_TO_SIGMA = 1.4826
#: default band half-width [robust standard deviations]
DEFAULT_K = 3.5
#: fewest ok devices for which a band means anything
MIN_FLEET = 3
#: a summary column holding an invariant at one current: ``name@<current>A[unit]``
INVARIANT_COLUMN = re.compile(
    r"^(?P<name>\w+)@(?P<current>[-+0-9.eE]+)(?P<command_unit>[AV])\[(?P<unit>[^\]]*)\]$")
_FIRST = ["device", "status", "error", "model", "kind", "n_records", "nrmse[-]"]
_LAST = ["fit_time[s]", "source_checksum", "reused", "outlier", "outlier_in", "outlier_k[-]"]


def invariant_cells(result: Any) -> dict[str, float]:
    """Summary cells of a fit: ``yield_torque@0.5A[N*m]`` -> value, every invariant at every current
    (``yield_force@1.5V[N]`` for a linear device driven by a command voltage).

    Empty for a model without gauge invariants (see ``FitResult.invariants``).
    """
    inv = result.invariants()
    if not inv:
        return {}
    from .models import get_model
    from .tables import concrete_name, concrete_unit

    # the model declares its invariants' units (rotary SI); "-" for a dimensionless one
    declared = get_model(result.model).invariant_units
    units = {concrete_name(n, result.kind): "-" if u == "1" else concrete_unit(u, result.kind)
             for n, u in declared.items()}
    command = getattr(result, "command_unit", "A")
    return {f"{name}@{i:g}{command}[{units.get(name, '-')}]": float(v)
            for name, d in inv.items() for i, v in zip(result.currents, d["value"], strict=True)}


def invariant_columns(summary: Any) -> list[str]:
    """The summary's invariant columns, in their order."""
    return [c for c in summary.columns if INVARIANT_COLUMN.match(str(c))]


def robust_band(values: Any, k: float = DEFAULT_K) -> tuple[float, float, float]:
    """``(median, low, high)`` of finite ``values``: median +- k x 1.4826 x MAD (NaN if fewer than MIN_FLEET)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < MIN_FLEET:
        return math.nan, math.nan, math.nan
    med = float(np.median(x))
    spread = k * MAD_TO_SIGMA * float(np.median(np.abs(x - med)))
    return med, med - spread, med + spread


def flag_outliers(summary: Any, k: float = DEFAULT_K):
    """Add ``outlier`` (bool), ``outlier_in`` (the columns, ``;``-separated) and the rule's
    ``outlier_k[-]`` to a batch summary.

    Parameters
    ----------
    summary : pandas.DataFrame
        One row per device with ``status`` and invariant columns (:func:`mrid.batch.fit_many`).
    k : float
        Band half-width in robust standard deviations (1.4826 x MAD) [-].

    Returns
    -------
    pandas.DataFrame
        A copy with the two columns; devices not ``ok`` are never flagged.  With fewer
        than :data:`MIN_FLEET` ok devices no band exists and nothing is flagged.
    """
    if not k > 0:
        raise InputError(f"--outlier-k must be positive, got {k}")
    out = summary.copy()
    ok = (out["status"] == "ok").to_numpy() if "status" in out else np.zeros(len(out), bool)
    flags: list[list[str]] = [[] for _ in range(len(out))]
    for col in invariant_columns(out):
        values = out[col].to_numpy(dtype=float)
        _, low, high = robust_band(values[ok], k)
        if not math.isfinite(low):
            continue
        for i in np.flatnonzero(ok & ((values < low) | (values > high))):
            flags[i].append(col)
    out["outlier"] = [bool(f) for f in flags]
    out["outlier_in"] = [";".join(f) for f in flags]
    out["outlier_k[-]"] = float(k)  # the rule travels with the flags: the file has no preamble
    return _ordered(out)


def _ordered(summary: Any):
    first = [c for c in _FIRST if c in summary.columns]
    last = [c for c in _LAST if c in summary.columns]
    middle = [c for c in summary.columns if c not in first and c not in last]
    return summary[first + middle + last]


def write_summary(summary: Any, path: str | os.PathLike[str], *, k: float = DEFAULT_K) -> Path:
    """Write a batch summary as CSV atomically; units are in the column names (SI).

    A plain table (``pandas.read_csv`` and spreadsheets open it), one row per device:
    ``device``, ``status`` (ok/error), ``error`` (one line), ``model``, ``kind``,
    ``n_records``, ``nrmse[-]``, the invariants ``<name>@<current>A[<unit>]``,
    ``fit_time[s]``, ``source_checksum`` (sha256 of the device's bytes), ``reused``
    (not refitted), ``outlier``, ``outlier_in`` and ``outlier_k[-]`` (the band: beyond
    median +- k x 1.4826 x MAD of the ok devices, at least :data:`MIN_FLEET` of them).  The
    writer's version is in every device's table.
    """
    path = Path(path)
    if "outlier_k[-]" not in summary:
        summary = summary.assign(**{"outlier_k[-]": float(k)})
    with atomic_path(path) as tmp:
        spreadsheet_safe(summary).to_csv(tmp, index=False, lineterminator="\n")
    return path


def read_summary(path: str | os.PathLike[str]):
    """Read a summary written by :func:`write_summary` (or ``mrid batch``) into a DataFrame."""
    import pandas as pd

    path = Path(path)
    regular_file(path, InputError)  # before any open: a FIFO or device never blocks
    max_line_bytes(path, error=InputError)  # one 10 MB line makes pandas' C engine abort
    try:
        with open(path, encoding="utf-8") as fh:
            skip = 0
            for line in fh:
                if not line.startswith("#"):
                    break
                skip += 1
        summary = pd.read_csv(path, skiprows=skip, dtype={"error": str, "outlier_in": str})
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a batch summary ({exc})") from None
    if not {"device", "status"} <= set(summary.columns):
        raise InputError(f"{path}: not a batch summary (no device and status columns)")
    for col in ("error", "outlier_in"):
        if col in summary:
            summary[col] = summary[col].fillna("")
    return spreadsheet_unsafe(summary)


def fleet_position(summary: Any, cells: dict[str, float], *, k: float = DEFAULT_K, device: str | None = None):
    """Where one device's invariants sit in its fleet.

    Parameters
    ----------
    summary : pandas.DataFrame
        The fleet (:func:`read_summary`).
    cells : dict
        The device's invariant cells (:func:`invariant_cells` of its fit).
    k : float
        Band half-width [-].
    device : str, optional
        The device's name in the summary: it is left out of its own band.

    Returns
    -------
    pandas.DataFrame
        One row per invariant column both have: ``quantity``, ``value``, ``median``,
        ``low``, ``high``, ``robust_z`` ((value - median) / (1.4826 x MAD)) [-],
        ``outlier``, ``n_fleet``.
    """
    import pandas as pd

    ok = summary[summary["status"] == "ok"]
    if device is not None:
        ok = ok[ok["device"] != device]
    rows = []
    for col in invariant_columns(summary):
        if col not in cells:
            continue
        med, low, high = robust_band(ok[col], k)
        sigma = (high - med) / k if math.isfinite(med) else math.nan
        value = cells[col]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (value - med) / sigma if sigma > 0 else (0.0 if value == med else math.copysign(math.inf, value - med))
        rows.append({"quantity": col, "value": value, "median": med, "low": low, "high": high,
                     "robust_z": z, "outlier": bool(math.isfinite(low) and not low <= value <= high),
                     "n_fleet": int(np.isfinite(ok[col].to_numpy(dtype=float)).sum())})
    return pd.DataFrame(rows, columns=["quantity", "value", "median", "low", "high", "robust_z", "outlier",
                                       "n_fleet"])


def plot_fleet(summary: Any, path: str | os.PathLike[str] | None = None, *, k: float = DEFAULT_K):
    """Each invariant per device, one panel per invariant, one colour per current, with the band.

    Outliers are ringed in red.  With ``path`` the figure is saved atomically
    (.png, .pdf or .svg) and closed; without it, it is returned.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    groups: dict[str, list[tuple[float, str, str, str]]] = {}
    for col in invariant_columns(summary):
        m = INVARIANT_COLUMN.match(col)
        groups.setdefault(m["name"], []).append((float(m["current"]), m["unit"], col, m["command_unit"]))
    if not groups:
        raise InputError("the batch has no gauge invariants to draw (no ok device, or a model without them)")
    ok = summary[summary["status"] == "ok"].reset_index(drop=True)
    x = np.arange(len(ok))
    fig, axes = plt.subplots(len(groups), 1, figsize=(max(6.0, 0.35 * len(ok) + 2), 2.4 * len(groups)),
                             sharex=True, squeeze=False)
    colours = plt.get_cmap("viridis")
    for ax, (name, cols) in zip(axes[:, 0], groups.items(), strict=True):
        for j, (current, _unit, col, command_unit) in enumerate(sorted(cols)):
            colour = colours(j / max(len(cols) - 1, 1))
            values = ok[col].to_numpy(dtype=float)
            med, low, high = robust_band(values, k)
            if math.isfinite(med):
                ax.axhspan(low, high, color=colour, alpha=0.12, lw=0)
                ax.axhline(med, color=colour, lw=0.6, ls="--")
                bad = (values < low) | (values > high)
                ax.plot(x[bad], values[bad], "o", ms=9, mfc="none", mec="C3", mew=1.2)
            ax.plot(x, values, "o", ms=4, color=colour, label=f"{current:g} {command_unit}")
        ax.set_ylabel(f"{name} [{cols[0][1]}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=min(len(groups[next(iter(groups))]), 6), frameon=False)
    axes[0, 0].set_title(f"fleet of {len(ok)} devices: median +- {k:g} x MAD band, outliers ringed red",
                         fontsize=9)
    axes[-1, 0].set_xticks(x, ok["device"].astype(str), rotation=60, ha="right", fontsize=7)
    fig.tight_layout()
    if path is None:
        return fig
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".").lower())
    plt.close(fig)
    return path


def fleet_section(summary: Any, fit: Any, *, k: float = DEFAULT_K):
    """A report section (``mrid.report.Section``) placing one fitted device in its fleet."""
    from .report import Section, html_table

    source = getattr(fit, "source", None)
    # named as mrid.batch.device_name names it
    device = (Path(source).name if Path(source).is_dir() else Path(source).stem) if source else None
    table = fleet_position(summary, invariant_cells(fit), k=k, device=device)
    if table.empty:
        body = "<p>The fleet summary has no invariant this fit also has (different model or currents).</p>"
    else:
        rows = [[r.quantity, f"{r.value:.5g}", f"{r.median:.5g}", f"{r.low:.5g} to {r.high:.5g}",
                 f"{r.robust_z:+.2f}", "outlier" if r.outlier else "within"] for r in table.itertuples()]
        body = html_table(["quantity", "this device", "fleet median", f"band (median +- {k:g} x MAD)",
                           "robust z", ""], rows,
                          caption=f"Against {int(table['n_fleet'].max())} other ok devices of the fleet summary.")
    return Section("fleet", "Place in the fleet", body)


__all__ = ["DEFAULT_K", "MAD_TO_SIGMA", "MIN_FLEET", "flag_outliers", "fleet_position", "fleet_section",
           "invariant_cells", "invariant_columns", "plot_fleet", "read_summary", "robust_band", "write_summary"]
