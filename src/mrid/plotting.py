"""Figures in one house style; matplotlib is imported inside the functions (Agg), never at import.

Every function takes the object it draws and an optional ``path``: without it the
figure is returned (for notebooks and further editing), with it the figure is
saved atomically (format from the suffix: .png, .pdf, .svg) and closed.  Axes are
labelled with their units; colours follow the current (viridis) wherever several
currents share an axis.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ._atomic import atomic_path
from .units import DEG_PER_RAD, KIND_UNITS, LOAD_NAME

#: measured data, model, and the secondary (law / reference) colours of the house style
MEASURED_COLOUR = "0.55"
MODEL_COLOUR = "C3"
LAW_COLOUR = "0.25"
DPI = 120


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def figure_png(fig: Any, dpi: int = 100) -> bytes:
    """PNG bytes of a matplotlib figure (the figure is closed); for embedding in reports."""
    import io

    plt = _pyplot()
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return buf.getvalue()


def _style() -> dict[str, Any]:
    """rcParams of the house style (applied with ``matplotlib.rc_context`` while drawing)."""
    return {
        "font.size": 9.5,
        "axes.titlesize": 10,
        "axes.labelsize": 9.5,
        "axes.grid": True,
        "grid.alpha": 0.3,
        "grid.linewidth": 0.6,
        "axes.spines.top": False,
        "axes.spines.right": False,
        "legend.fontsize": 8,
        "legend.frameon": False,
        "xtick.labelsize": 8.5,
        "ytick.labelsize": 8.5,
        "lines.linewidth": 1.0,
        "figure.dpi": 100,
        "savefig.dpi": DPI,
        # labels are literal text: a test named 'run $1' must not be parsed as mathtext
        "text.parse_math": False,
    }


@contextmanager
def _styled() -> Iterator[Any]:
    """``with _styled() as plt:`` draws in the house style."""
    plt = _pyplot()
    with plt.rc_context(_style()):
        yield plt


def _units(kind: str) -> tuple[str, str, str, str]:
    """(displacement, velocity, load name, load unit) labels of a device kind."""
    u = KIND_UNITS[kind]
    return u["displacement"], u["velocity"], LOAD_NAME[kind], u["load"]


def _command_unit(obj: Any) -> str:
    """``"A"`` or ``"V"``: what the currents of a table, result or record set hold."""
    unit = getattr(obj, "command_unit", None)
    if unit is None and isinstance(obj, (list, tuple)) and obj:
        unit = getattr(obj[0], "command_unit", None)
    return unit or "A"


def _command_label(obj: Any) -> str:
    """``"current [A]"`` or ``"command [V]"`` for axes."""
    from .units import command_label

    return command_label(_command_unit(obj))


def _current_colours(plt: Any, currents: Sequence[float]) -> Any:
    """A function current [A] -> colour on the viridis scale of ``currents``."""
    cmap = plt.get_cmap("viridis")
    lo, hi = (min(currents), max(currents)) if currents else (0.0, 1.0)
    span = hi - lo

    def colour(i: float) -> Any:
        return cmap((i - lo) / span) if span > 0 else "C0"

    return colour


def _grid(plt: Any, n: int, max_columns: int, size: tuple[float, float], **kwargs: Any) -> tuple[Any, Any]:
    ncol = max(1, min(max_columns, n))
    nrow = max(1, -(-n // ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(size[0] * ncol, size[1] * nrow), squeeze=False,
                             layout="constrained", **kwargs)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, axes


def _finish(fig: Any, path: str | os.PathLike[str] | None) -> Any:
    """Return the figure, or save it atomically (format from the suffix) and close it."""
    if path is None:
        return fig
    plt = _pyplot()
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=DPI)
    finally:
        plt.close(fig)
    return None


# ---- loops and damping --------------------------------------------------------------------
def plot_damping(table: Any, path: str | os.PathLike[str] | None = None, *,
                 max_loops: int = 1) -> Any:
    """Steady loops of every record, EDC and C_eq versus current with their spread.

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

    Notes
    -----
    Error bars are the standard deviation over the steady cycles of a record;
    records of one nominal test (:func:`mrid.energy.nominal_test`) are joined by a line (seed Eq. 1:
    C_eq = EDC / (2 pi^2 f A^2)).
    """
    units = table.units
    disp_unit, _, load_name, load_unit = _units(table.kind)
    with _styled() as plt:
        fig, (ax_loop, ax_edc, ax_ceq) = plt.subplots(1, 3, figsize=(14, 4.3), layout="constrained")
        currents = sorted({row.current for row in table.rows})
        colour = _current_colours(plt, currents)
        for seg in table.segmentations:
            for cyc in seg.steady[:max_loops]:
                _, x, y = seg.loop(cyc)
                ax_loop.plot(x, y, color=colour(seg.record.current), lw=0.9)
        ax_loop.set_xlabel(f"displacement [{disp_unit}]")
        ax_loop.set_ylabel(f"{load_name} [{load_unit}]")
        ax_loop.set_title("steady loops")
        if len(currents) > 1:
            sm = plt.cm.ScalarMappable(cmap=plt.get_cmap("viridis"), norm=plt.Normalize(currents[0], currents[-1]))
            fig.colorbar(sm, ax=ax_loop, label=_command_label(table))
        groups = table.groups()  # by nominal test: 1.99984 Hz and 2.00023 Hz are one series
        for label, rows in groups.items():
            cur = [r.current for r in rows]
            ax_edc.errorbar(cur, [r.edc for r in rows], yerr=[r.edc_std for r in rows], marker="o", ms=4,
                            capsize=3, label=label)
            ax_ceq.errorbar(cur, [r.ceq for r in rows], yerr=[r.ceq_std for r in rows], marker="o", ms=4,
                            capsize=3, label=label)
        ax_edc.set_xlabel(_command_label(table))
        ax_edc.set_ylabel(f"EDC [{units.get('edc', 'J')}]")
        ax_edc.set_title("energy dissipated per cycle")
        ax_ceq.set_xlabel(_command_label(table))
        ax_ceq.set_ylabel(f"C_eq [{units['ceq']}]")
        ax_ceq.set_title("equivalent damping (seed Eq. 1)")
        if len(groups) <= 12:
            ax_ceq.legend()
    return _finish(fig, path)


def plot_fit(result: Any, path: str | os.PathLike[str] | None = None, *, max_columns: int = 4,
             kind: str | None = None) -> Any:
    """Measured and fitted loops, one panel per current.

    Parameters
    ----------
    result : mrid.fitting.FitResult or mrid.fitting.Prediction
        Anything with ``records`` of :class:`mrid.fitting.RecordFit`.
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    max_columns : int
        Panels per row.
    kind : {"rotary", "linear"}, optional
        Device kind for the axis units; default the result's.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.
    """
    return _record_panels(result, path, max_columns=max_columns, x="displacement", kind=kind)


def plot_time_history(result: Any, records: Any, path: str | os.PathLike[str] | None = None, *,
                      window: float = 2.0) -> Any:
    """Load against time, measured and modelled, with the command beneath, for varying-command tests.

    Parameters
    ----------
    result : mrid.fitting.FitResult or mrid.fitting.Prediction
        Its ``records`` (RecordFit) in the order of ``records``.
    records : sequence of LoopRecord
        The loops (their ``command`` is drawn); only those with ``varying_command``.
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    window : float
        Seconds of each record drawn, from the end of its burn-in [s] (a random test is
        unreadable over minutes).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.
    """
    import numpy as np

    pairs = [(f, r) for f, r in zip(result.records, records, strict=False) if getattr(r, "varying_command", False)]
    kind = getattr(result, "kind", "rotary")
    _, _, load_name, load_unit = _units(kind)
    unit = getattr(result, "command_unit", "A")
    with _styled() as plt:
        fig, axes = plt.subplots(2 * len(pairs), 1, figsize=(7.0, 3.2 * len(pairs)), squeeze=False,
                                 gridspec_kw={"height_ratios": [3, 1] * len(pairs)}, sharex=False)
        for k, (fitted, rec) in enumerate(pairs):
            top, bottom = axes[2 * k, 0], axes[2 * k + 1, 0]
            t = np.asarray(fitted.time)
            first = int(np.argmax(fitted.mask))
            keep = (t >= t[first]) & (t <= t[first] + window)
            top.plot(t[keep], fitted.measured[keep], color=MEASURED_COLOUR, lw=0.6, label="measured")
            top.plot(t[keep], fitted.predicted[keep], color=MODEL_COLOUR, lw=0.9,
                     label=f"model (NRMSE {fitted.nrmse:.2%})")
            top.set_ylabel(f"{load_name} [{load_unit}]")
            top.set_title(fitted.test)
            top.legend(loc="upper right")
            command = np.asarray(rec.command)[:t.size]
            bottom.step(t[keep], command[keep], where="pre", color="0.3", lw=0.8)
            bottom.set_ylabel(f"command [{unit}]")
            bottom.set_xlabel("time [s]")
            bottom.sharex(top)
    return _finish(fig, path)


def plot_velocity_loops(result: Any, path: str | os.PathLike[str] | None = None, *,
                        max_columns: int = 4, kind: str | None = None) -> Any:
    """Torque (or force) against velocity, measured and modelled, one panel per current.

    Parameters
    ----------
    result : FitResult, Prediction or RecordSet
        A fit or a prediction (measured and model are drawn), or loops alone
        (records without a measured velocity use a central-difference derivative).
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    max_columns : int
        Panels per row.
    kind : {"rotary", "linear"}, optional
        Device kind for the axis units (default: the data's).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.
    """
    return _record_panels(result, path, max_columns=max_columns, x="velocity", kind=kind)


def _as_record_fits(result: Any, kind: str | None = None) -> tuple[list[Any], str, bool]:
    """(records with time/displacement/velocity/measured[/predicted/mask], kind, has model)."""
    import numpy as np

    from .fitting import FitResult, Prediction
    from .loops import RecordSet

    if isinstance(result, FitResult | Prediction):
        return list(result.records), kind or result.kind, True
    from types import SimpleNamespace

    out = []
    for r in result:
        v = r.velocity if r.velocity is not None else np.gradient(r.displacement, r.time)
        out.append(SimpleNamespace(test=r.test, current=r.current, time=r.time, displacement=r.displacement,
                                   velocity=v, measured=r.load, mask=np.ones(r.time.size, bool)))
    if kind is None:  # a record set knows its kind; so does each record of a plain sequence
        kind = result.kind if isinstance(result, RecordSet) else (result[0].kind if len(result) else "rotary")
    return out, kind, False


def _record_panels(result: Any, path: Any, *, max_columns: int, x: str, kind: str | None) -> Any:
    import numpy as np

    records, kind, with_model = _as_record_fits(result, kind)
    disp_unit, vel_unit, load_name, load_unit = _units(kind)
    currents = sorted({float(r.current) for r in records})
    with _styled() as plt:
        fig, axes = _grid(plt, len(currents), max_columns, (3.5, 3.0))
        for ax, cur in zip(axes.flat, currents, strict=False):
            for k, r in enumerate(rec for rec in records if np.isclose(rec.current, cur)):
                f = int(np.argmax(r.mask))
                xs = getattr(r, x)[f:]
                ax.plot(xs, r.measured[f:], color=MEASURED_COLOUR, lw=0.6,
                        label="measured" if k == 0 else None)
                if with_model:
                    ax.plot(xs, r.predicted[f:], color=MODEL_COLOUR, lw=1.0,
                            label=f"model (NRMSE {r.nrmse:.2%})" if k == 0 else None)
            ax.set_title(f"{cur:g} {_command_unit(result)}")
            ax.set_xlabel(f"displacement [{disp_unit}]" if x == "displacement" else f"velocity [{vel_unit}]")
            ax.set_ylabel(f"{load_name} [{load_unit}]")
            # a hysteresis loop encloses empty space: the legend goes there
            ax.legend(loc="center" if x == "displacement" else "upper left")
        if x == "velocity":
            fig.suptitle(f"{load_name}-velocity loops", fontsize=10)
    return _finish(fig, path)


# ---- identification -----------------------------------------------------------------------
def plot_parameters(table_or_result: Any, path: str | os.PathLike[str] | None = None, *,
                    names: Sequence[str] | None = None, method: str | None = None,
                    points: int = 201) -> Any:
    """Per-current parameters (e.g. alpha(I), c(I)) with standard errors and the current law.

    Parameters
    ----------
    table_or_result : ParameterTable or FitResult
        A parameter table (its ``stderr`` gives the error bars), or a fit (its
        table is used).
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    names : sequence of str, optional
        Parameters to draw; default every parameter that varies with current.
    method : str, optional
        Current law drawn through the points (default: the table's).
    points : int
        Currents at which the law is evaluated between the first and last row.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.

    Notes
    -----
    Error bars are one standard error from the fit's covariance; NaN (fixed or
    unknown) errors draw no bar.  Shared parameters are listed in the title.
    """
    import numpy as np

    from .fitting import FitResult

    table = table_or_result.table() if isinstance(table_or_result, FitResult) else table_or_result
    units = table.units
    varying = [n for n in table.parameter_names if n not in table.shared]
    names = list(names) if names is not None else (varying or table.parameter_names[:1])
    law_name = method or table.method
    i_fine = np.linspace(table.currents[0], table.currents[-1], points)
    with _styled() as plt:
        fig, axes = _grid(plt, len(names), 3, (3.8, 3.1))
        for ax, name in zip(axes.flat, names, strict=False):
            v = table.values[name]
            se = table.stderr.get(name)
            yerr = None if se is None or not np.any(np.isfinite(se)) else np.nan_to_num(se)
            if table.currents.size > 1:
                ax.plot(i_fine, table.parameters_at(i_fine, method=method, out_of_range="clamp")[name],
                        color=LAW_COLOUR, lw=1.0, label=f"law: {law_name}")
            ax.errorbar(table.currents, v, yerr=yerr, fmt="o", ms=4.5, capsize=3, color=MODEL_COLOUR,
                        label="fit +/- 1 s.e." if yerr is not None else "table")
            ax.set_xlabel(_command_label(table))
            ax.set_ylabel(f"{name} [{units[name]}]")
            ax.set_title(f"{name}(I)")
            ax.legend(loc="best")
        shared = [n for n in table.shared if n not in names]
        if shared:
            text = ", ".join(f"{n} = {table.values[n][0]:.4g} [{units[n]}]" for n in shared)
            fig.suptitle(f"{table.model_name}; shared: {text}", fontsize=9)
    return _finish(fig, path)


def plot_residuals(result: Any, path: str | os.PathLike[str] | None = None, *,
                   max_columns: int = 1, kind: str | None = None) -> Any:
    """Measured minus modelled load against time, one panel per current.

    Parameters
    ----------
    result : FitResult or Prediction
        Anything with ``records`` of :class:`mrid.fitting.RecordFit`.
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    max_columns : int
        Panels per row.
    kind : {"rotary", "linear"}, optional
        Device kind for the axis units; default the result's (pass it for a Prediction).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.

    Notes
    -----
    Time runs from each record's first sample; the burn-in (left out of the
    residual, see ``burn_in`` of :func:`mrid.fitting.fit_global`) is shaded.
    """
    import numpy as np

    records, kind, _ = _as_record_fits(result, kind)
    _, _, load_name, load_unit = _units(kind)
    currents = sorted({float(r.current) for r in records})
    with _styled() as plt:
        fig, axes = _grid(plt, len(currents), max_columns, (11.0 / max_columns, 1.55), sharex=True)
        for ax, cur in zip(axes.flat, currents, strict=False):
            group = [r for r in records if np.isclose(r.current, cur)]
            for k, r in enumerate(group):
                t = r.time - r.time[0]
                f = int(np.argmax(r.mask))
                ax.plot(t, r.measured - r.predicted, lw=0.5, color=f"C{k % 10}", label=r.test)
                if f > 0 and k == 0:
                    ax.axvspan(t[0], t[f], color="0.9", lw=0, zorder=0)
            ax.axhline(0.0, color="0.3", lw=0.6)
            rmse = math.sqrt(float(np.mean([r.rmse ** 2 for r in group])))
            ax.set_title(f"{cur:g} {_command_unit(result)} (RMSE {rmse:.3g} {load_unit}; shaded: burn-in)", loc="left")
            ax.set_ylabel(f"residual [{load_unit}]")
            if 1 < len(group) <= 8:
                ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("time from record start [s]")
        fig.suptitle(f"{load_name} residual: measured - model", fontsize=10)
    return _finish(fig, path)


# ---- closed loop --------------------------------------------------------------------------
def plot_closed_loop(results: Any, path: str | os.PathLike[str] | None = None, *,
                     scenarios: Sequence[str] | None = None) -> Any:
    """Arm position and coil current of the seed's scenarios, one column per scenario.

    Parameters
    ----------
    results : ScenarioResults or ArmResponse
        Output of :func:`mrid.validation.run_scenarios` (every mode of each
        scenario on one axis), or one :func:`mrid.validation.simulate` response.
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    scenarios : sequence of str, optional
        Which scenarios to draw (default: all in ``results``).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.

    Notes
    -----
    The position axes are drawn by :func:`plot_response` (the seed's Fig. 7 and 8),
    in degrees.
    """
    responses = _responses(results)
    names = list(scenarios) if scenarios is not None else list(dict.fromkeys(s for s, _ in responses))
    with _styled() as plt:
        fig = _draw_closed_loop(plt, results, names)
    return _finish(fig, path)


# ---- the validator's figures (the seed's Fig. 7 and 8) -----------------------------------
_COLORS = {"PID": "tab:blue", "PID+VD": "tab:orange", "PID+IVD": "tab:green"}


def plot_response(resp: Any, ax: Any = None, *, show_reference: bool = True, **kwargs: Any):
    """Arm position [deg] of an :class:`~mrid.validation.ArmResponse` against time [s] on
    ``ax`` (a new figure when omitted); returns the axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.5))
    if show_reference:
        ax.plot(resp.time, resp.reference * DEG_PER_RAD, color="0.6", lw=1, ls="--", label="reference")
    color = _COLORS.get(resp.mode)
    ax.plot(resp.time, resp.position * DEG_PER_RAD, label=resp.mode, color=color, **kwargs)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("arm position [deg]")
    ax.legend(loc="best", fontsize="small")
    return ax


def _responses(results: Any) -> dict[tuple[str, str], Any]:
    """(scenario, mode) -> ArmResponse of a :class:`ScenarioResults` or of one :class:`ArmResponse`."""
    from .validation import ScenarioResults

    if isinstance(results, ScenarioResults):
        return dict(results.responses)
    return {(results.scenario, results.mode): results}


def _draw_closed_loop(plt: Any, results: Any, scenarios: list[str]) -> Any:
    """Arm position (with the reference) and VD/IVD currents, one column per scenario.

    ``results`` is a :class:`ScenarioResults` or one :class:`ArmResponse`; ``plt`` is
    :mod:`matplotlib.pyplot` (under whatever style the caller set).  Returns the figure.
    """
    responses = _responses(results)
    fig, axes = plt.subplots(2, len(scenarios), figsize=(4.2 * len(scenarios), 5.0), squeeze=False,
                             sharex="col", gridspec_kw={"height_ratios": [2, 1]}, layout="constrained")
    for col, scen in enumerate(scenarios):
        ax_pos, ax_cur = axes[0, col], axes[1, col]
        first = True
        for (s, mode), resp in responses.items():
            if s != scen:
                continue
            plot_response(resp, ax_pos, show_reference=first, lw=1.1)
            first = False
            if mode != "PID":  # PID alone holds the coil at its small current
                ax_cur.plot(resp.time, resp.current, color=_COLORS.get(mode), lw=0.9, label=mode)
        ax_pos.set_xlabel("")
        ax_pos.set_title(scen)
        ax_cur.set_xlabel("time [s]")
        ax_cur.set_ylabel("coil current [A]")
        if col > 0 and ax_pos.get_legend() is not None:
            ax_pos.get_legend().remove()
        elif ax_cur.lines:
            ax_cur.legend(loc="best")
    from .validation import ScenarioResults

    preset = results.preset if isinstance(results, ScenarioResults) else None
    if preset is not None:
        fig.suptitle(f"closed loop (preset: {preset})", fontsize=10)
    return fig


def plot_scenario(results: Any, scenario: str) -> Any:
    """Position of the three modes and the VD/IVD currents for one scenario of a
    :class:`~mrid.validation.ScenarioResults` (the seed's Fig. 7/8); returns the figure."""
    import matplotlib.pyplot as plt

    return _draw_closed_loop(plt, results, [scenario])


def save_scenario_figures(results: Any, directory: str | Path) -> list[Path]:
    """Write one PNG per scenario into ``directory`` (created if needed); returns the paths."""
    plt = _pyplot()
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scen in results.scenarios:
        fig = plot_scenario(results, scen)
        target = out_dir / f"validate_{scen}.png"
        try:
            with atomic_path(target) as tmp:
                fig.savefig(tmp, dpi=120, format="png")
        finally:
            plt.close(fig)
        paths.append(target)
    return paths


def plot_ensemble(ensemble: Any, path: str | os.PathLike[str] | None = None, *, traces: int = 200,
                  record_every: int = 10) -> Any:
    """The closed loop of an :class:`~mrid.validation.ArmEnsemble` with its uncertainty.

    Top: the nominal arm position [deg] with the p05-p95 band of the drawn parameter
    sets (from the first ``traces`` draws, simulated again with traces every
    ``record_every`` samples) and the reference.  Bottom: histograms of the samples'
    overshoot [deg], settling time [s] and motor energy [J], with the nominal value
    (solid) and the p05 / p95 of the samples (dashed).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None (saved atomically).
    """
    import numpy as np

    band = ensemble.position_band(traces=traces, record_every=record_every)
    pct = ensemble.percentiles()
    counts = ensemble.counts()
    colour = _COLORS.get(ensemble.mode, MODEL_COLOUR)
    with _styled() as plt:
        fig = plt.figure(figsize=(10.0, 6.0), layout="constrained")
        grid = fig.add_gridspec(2, 3, height_ratios=[1.4, 1.0])
        ax = fig.add_subplot(grid[0, :])
        t = band["time"]
        ax.plot(t, band["reference"] * DEG_PER_RAD, color=LAW_COLOUR, lw=1, ls="--", label="reference")
        ax.fill_between(t, band["p05"] * DEG_PER_RAD, band["p95"] * DEG_PER_RAD, color=colour, alpha=0.3,
                        lw=0, label=f"p05-p95 of {min(traces, counts['samples'])} draws")
        ax.plot(t, band["nominal"] * DEG_PER_RAD, color=colour, lw=1.1, label=f"{ensemble.mode}, nominal")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("arm position [deg]")
        ax.set_title(f"{ensemble.scenario}: {counts['samples']} parameter sets from the fit's covariance")
        ax.legend(loc="best")
        hists = (("overshoot_deg", "overshoot [deg]", "reached"), ("settling_s", "settling time [s]", "settled"),
                 ("energy_j", "motor energy [J]", None))
        for col, (metric, label, counted) in enumerate(hists):
            axh = fig.add_subplot(grid[1, col])
            values = ensemble.samples[metric].to_numpy(float)
            values = values[np.isfinite(values)]
            if values.size:
                axh.hist(values, bins=30, color=colour, alpha=0.6)
            axh.axvline(ensemble.nominal[metric], color="k", lw=1.2, label="nominal")
            for q in ("p05", "p95"):
                axh.axvline(pct[f"{metric}_{q}"], color="k", lw=0.9, ls="--", label="p05 / p95" if q == "p05" else None)
            axh.set_xlabel(label)
            axh.set_ylabel("samples [1]")
            if counted is not None:
                axh.set_title(f"{counts[counted + '_samples']}/{counts['samples']} {counted}", fontsize=9)
            if col == 0:
                axh.legend(loc="best")
    return _finish(fig, path)


# ---- operating envelope -------------------------------------------------------------------
#: marker of each kind of tested input (mrid.envelope.TestedInput.source)
_INPUT_MARKERS = {"fitted": "o", "test": "D", "closed loop": "^", "planned": "*"}
INSIDE_COLOUR = "C0"


def _envelope_grid(currents: Any, extra: Sequence[float]) -> Any:
    """Currents [A] at which the envelope is drawn: every row, just inside each interval, and the ends.

    Between two tabulated currents the envelope is the union of the two rows
    (:func:`mrid.envelope.envelope_at`), so it steps at each row; evaluating just
    inside each interval draws those steps as they are checked.
    """
    import numpy as np

    cur = np.asarray(currents, float)
    lo, hi = min([cur[0], *extra]), max([cur[-1], *extra])
    pad = 0.05 * (hi - lo) if hi > lo else 0.1
    points = [lo - pad, hi + pad, *cur]
    for a, b in zip(cur[:-1], cur[1:], strict=True):
        d = 1e-6 * (b - a)
        points += [a + d, b - d]
    return np.unique(points)


def plot_envelope(table: Any, inputs: Sequence[Any] = (), path: str | os.PathLike[str] | None = None, *,
                  annotate: int = 8) -> Any:
    """The fitted operating envelope per current, with tested inputs drawn over it.

    Panels against current [A]: the peak |velocity| [rad/s or m/s]; the displacement
    range [m] (linear) or the angle span [rad] (rotary, where only the span is
    checked); the excitation-frequency range [Hz] when the table has one.  Grey
    squares are the fitted values per current, the grey line the envelope as the
    check reads it (between tabulated currents the union of the neighbouring rows,
    outside the table the end row), the shaded band the 10 % margin before a warning.

    Parameters
    ----------
    table : ParameterTable
        A table with an operating envelope.
    inputs : sequence of TestedInput
        Inputs to draw over it (:func:`mrid.envelope.tested_inputs`): blue inside,
        red outside; marker by kind (circle: fitted records, diamond: tests, triangle:
        closed-loop runs, star: planned tests, :func:`mrid.planning.planned_inputs`,
        always named).
    path : path-like, optional
        Save there (atomically) and close; else return the figure.
    annotate : int
        Name at most this many inputs outside the envelope next to their marker.

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure when ``path`` is None, else None.

    Raises
    ------
    InputError
        The table carries no envelope.
    """
    import numpy as np

    from .envelope import ENVELOPE_TOLERANCE, envelope_at
    from .exceptions import InputError

    if table.envelope is None:
        raise InputError("this parameter table carries no operating envelope (it was not written by a fit)")
    env, cur, tol = table.envelope, table.currents, ENVELOPE_TOLERANCE
    inputs = list(inputs)
    grid = _envelope_grid(cur, [p.current for p in inputs])
    rows = [envelope_at(env, cur, float(i)) for i in grid]

    def limits_at(current: float) -> dict[str, float]:
        return envelope_at(env, cur, float(current))

    def along(name: str) -> Any:
        return np.array([r[name] for r in rows])

    xu, vu, _, _ = _units(table.kind)
    rotary = table.kind == "rotary"
    with_frequency = bool(np.any(np.isfinite(env["envelope_frequency_min"])))
    with _styled() as plt:
        fig, axes = _grid(plt, 3 if with_frequency else 2, 3, (3.9, 3.2))
        ax_v, ax_x = axes.flat[0], axes.flat[1]
        v_peak = along("envelope_velocity_peak")
        _envelope_band(ax_v, grid, 0 * v_peak, (1 + tol) * v_peak, [v_peak], cur, [env["envelope_velocity_peak"]])
        _inputs_over(ax_v, inputs, lambda p: [p.velocity_peak], annotate, limits_at,
                     lambda p, e: p.velocity_peak > (1 + tol) * e["envelope_velocity_peak"])
        ax_v.set_ylabel(f"peak |velocity| [{vu}]")
        ax_v.set_title("peak velocity")
        if rotary:
            span = along("envelope_displacement_max") - along("envelope_displacement_min")
            fitted = env["envelope_displacement_max"] - env["envelope_displacement_min"]
            _envelope_band(ax_x, grid, 0 * span, (1 + tol) * span, [span], cur, [fitted])
            _inputs_over(ax_x, inputs, lambda p: [p.displacement_max - p.displacement_min], annotate, limits_at,
                         lambda p, e: p.displacement_max - p.displacement_min
                         > (1 + tol) * (e["envelope_displacement_max"] - e["envelope_displacement_min"]))
            ax_x.set_ylabel(f"angle span (max - min) [{xu}]")
            ax_x.set_title("angle span")
        else:
            lo, hi = along("envelope_displacement_min"), along("envelope_displacement_max")
            _envelope_band(ax_x, grid, lo - tol * (hi - lo), hi + tol * (hi - lo), [lo, hi], cur,
                           [env["envelope_displacement_min"], env["envelope_displacement_max"]])
            _inputs_over(ax_x, inputs, lambda p: [p.displacement_min, p.displacement_max], annotate, limits_at,
                         lambda p, e: _beyond_range(p.displacement_min, p.displacement_max,
                                                    e["envelope_displacement_min"], e["envelope_displacement_max"],
                                                    tol))
            ax_x.set_ylabel(f"displacement [{xu}]")
            ax_x.set_title("displacement range")
        if with_frequency:
            ax_f = axes.flat[2]
            f_lo, f_hi = along("envelope_frequency_min"), along("envelope_frequency_max")
            _envelope_band(ax_f, grid, f_lo / (1 + tol), (1 + tol) * f_hi, [f_lo, f_hi], cur,
                           [env["envelope_frequency_min"], env["envelope_frequency_max"]])
            _inputs_over(ax_f, [p for p in inputs if p.frequency], lambda p: [p.frequency], annotate, limits_at,
                         lambda p, e: not e["envelope_frequency_min"] / (1 + tol) <= p.frequency
                         <= (1 + tol) * e["envelope_frequency_max"])
            ax_f.set_ylabel("excitation frequency [Hz]")
            ax_f.set_title("frequency range")
        for ax in list(axes.flat)[: 3 if with_frequency else 2]:
            ax.set_xlabel("current [A]")
        fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="outside right upper")
        outside = sum(not p.inside for p in inputs)
        tested = f"; {outside} of {len(inputs)} inputs outside" if inputs else ""
        fig.suptitle(f"{table.model_name}: operating envelope of the fitted data (margin +{tol:.0%}){tested}",
                     fontsize=9)
    return _finish(fig, path)


def _envelope_band(ax: Any, grid: Any, lower: Any, upper: Any, edges: Sequence[Any], currents: Any,
                   fitted: Sequence[Any]) -> None:
    """The margin band, the envelope's edges along ``grid`` and the fitted values at each row."""
    ax.fill_between(grid, lower, upper, color=LAW_COLOUR, alpha=0.12, lw=0, label="envelope + margin")
    for k, edge in enumerate(edges):
        ax.plot(grid, edge, color=LAW_COLOUR, lw=1.0, label="envelope" if k == 0 else None)
    for k, values in enumerate(fitted):
        ax.plot(currents, values, "s", ms=4.5, color=LAW_COLOUR, label="fitted, per current" if k == 0 else None)


def _beyond_range(lo: float, hi: float, fitted_lo: float, fitted_hi: float, tol: float) -> bool:
    """True when [lo, hi] reaches beyond the fitted range by more than ``tol`` of its width."""
    margin = tol * (fitted_hi - fitted_lo)
    return lo < fitted_lo - margin or hi > fitted_hi + margin


def _inputs_over(ax: Any, inputs: Sequence[Any], values: Any, annotate: int, limits_at: Any, beyond: Any) -> None:
    """Each input's value(s) at its current: a marker per value, a segment joining a range.

    Inputs outside the envelope are red in every panel; ``beyond(input, limits)`` picks
    those this panel's quantity puts outside (``limits_at(current)``: the envelope
    there), which are named (at most ``annotate``).
    """
    groups: dict[tuple[str, bool], list[Any]] = {}
    for p in inputs:
        groups.setdefault((p.source, p.inside), []).append(p)
    for (source, inside), members in groups.items():
        colour = INSIDE_COLOUR if inside else MODEL_COLOUR
        marker = _INPUT_MARKERS.get(source, "D")
        xs = [p.current for p in members for _ in values(p)]
        ys = [y for p in members for y in values(p)]
        ax.plot(xs, ys, marker, ls="none", ms=4.0 if source == "fitted" else 5.0, mfc="none" if inside else colour,
                color=colour, label=f"{source}: {'inside' if inside else 'outside'}")
        for p in members:
            if len(values(p)) == 2:
                ax.plot([p.current] * 2, values(p), color=colour, lw=0.8, alpha=0.7)
    named = [p for p in inputs if (not p.inside and beyond(p, limits_at(p.current))) or p.source == "planned"]
    for p in named[:annotate]:
        ax.annotate(p.label, (p.current, max(values(p))), xytext=(4, 2), textcoords="offset points",
                    fontsize=7, color=MODEL_COLOUR)


__all__ = ["figure_png", "plot_closed_loop", "plot_damping", "plot_ensemble", "plot_envelope", "plot_fit",
           "plot_parameters", "plot_residuals", "plot_response", "plot_scenario", "plot_velocity_loops",
           "save_scenario_figures"]
