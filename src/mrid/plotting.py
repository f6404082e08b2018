"""Figures.  matplotlib is imported inside the functions (Agg backend), never at import."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ._atomic import atomic_path


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_damping(table: Any, path: str | os.PathLike[str] | None = None, *,
                 max_loops: int = 1) -> Any:
    """Steady loops of every record and C_eq versus current.

    Parameters
    ----------
    table : mrid.energy.DampingTable
        A table built by :func:`mrid.energy.damping_table` (it keeps the
        segmentations the loops come from).
    path : path-like, optional
        Save the figure there (format from the suffix), atomically; the figure is
        closed after saving.
    max_loops : int
        Steady cycles drawn per record.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.
    """
    plt = _pyplot()
    units = table.units
    kind = table.kind
    disp_unit = "rad" if kind == "rotary" else "m"
    load_label = "torque [N*m]" if kind == "rotary" else "force [N]"
    fig, (ax_loop, ax_ceq) = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
    currents = sorted({row.current for row in table.rows})
    cmap = plt.get_cmap("viridis")
    span = max(currents[-1] - currents[0], 1e-12) if currents else 1.0
    for seg in table.segmentations:
        colour = cmap((seg.record.current - currents[0]) / span) if len(currents) > 1 else "C0"
        for cyc in seg.steady[:max_loops]:
            _, x, y = seg.loop(cyc)
            ax_loop.plot(x, y, color=colour, lw=0.8)
    ax_loop.set_xlabel(f"displacement [{disp_unit}]")
    ax_loop.set_ylabel(load_label)
    ax_loop.set_title("steady loops (colour: current)")
    if len(currents) > 1:
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(currents[0], currents[-1]))
        fig.colorbar(sm, ax=ax_loop, label="current [A]")
    groups: dict[tuple[float, float], list[Any]] = {}
    for row in table.rows:
        key = (round(row.frequency, 6), round(row.amplitude, 3 if kind == "rotary" else 4))
        groups.setdefault(key, []).append(row)
    for (freq, _), rows in sorted(groups.items()):
        rows = sorted(rows, key=lambda r: r.current)
        amp = rows[0].amplitude
        ax_ceq.errorbar([r.current for r in rows], [r.ceq for r in rows],
                        yerr=[r.ceq_std for r in rows], marker="o", capsize=3,
                        label=f"{freq:g} Hz, {amp:.3g} {disp_unit}")
    ax_ceq.set_xlabel("current [A]")
    ax_ceq.set_ylabel(f"C_eq [{units['ceq']}]")
    ax_ceq.set_title("equivalent damping (seed Eq. 1)")
    if len(groups) <= 12:
        ax_ceq.legend(fontsize="small")
    ax_ceq.grid(alpha=0.3)
    if path is None:
        return fig
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=120)
    finally:
        plt.close(fig)
    return None


def _finish(fig: Any, path: str | os.PathLike[str] | None) -> Any:
    """Return the figure, or save it atomically (format from the suffix) and close it."""
    if path is None:
        return fig
    plt = _pyplot()
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=120)
    finally:
        plt.close(fig)
    return None


def plot_fit(result: Any, path: str | os.PathLike[str] | None = None, *, max_columns: int = 4) -> Any:
    """Measured and fitted loops, one panel per current.

    Parameters
    ----------
    result : mrid.fitting.FitResult or mrid.fitting.Prediction
        Anything with ``records`` of :class:`mrid.fitting.RecordFit`.
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    max_columns : int
        Panels per row.
    """
    import numpy as np

    plt = _pyplot()
    records = result.records
    currents = sorted({r.current for r in records})
    ncol = min(max_columns, len(currents))
    nrow = -(-len(currents) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 3.0 * nrow), squeeze=False,
                             layout="constrained")
    rotary = getattr(result, "kind", "rotary") == "rotary"
    for ax, cur in zip(axes.flat, currents, strict=False):
        for k, r in enumerate(rec for rec in records if np.isclose(rec.current, cur)):
            f = int(np.argmax(r.mask))
            ax.plot(r.displacement[f:], r.measured[f:], color="0.6", lw=0.6,
                    label="measured" if k == 0 else None)
            ax.plot(r.displacement[f:], r.predicted[f:], color="C3", lw=1.0,
                    label=f"model (NRMSE {r.nrmse:.2%})" if k == 0 else None)
        ax.set_title(f"{cur:g} A", fontsize="medium")
        ax.set_xlabel("displacement [rad]" if rotary else "displacement [m]")
        ax.set_ylabel("torque [N*m]" if rotary else "force [N]")
        ax.legend(fontsize="x-small", loc="upper left")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(currents):]:
        ax.set_visible(False)
    return _finish(fig, path)
