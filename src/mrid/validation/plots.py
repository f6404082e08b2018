"""Figures of the validator (the seed's Fig. 7 and 8); matplotlib is imported lazily."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..units import DEG_PER_RAD

if TYPE_CHECKING:  # pragma: no cover
    from .response import ArmResponse
    from .scenarios import ScenarioResults

_COLORS = {"PID": "tab:blue", "PID+VD": "tab:orange", "PID+IVD": "tab:green"}


def plot_response(resp: ArmResponse, ax=None, *, show_reference: bool = True, **kwargs: Any):
    """Arm position [deg] against time [s] on ``ax`` (a new figure when omitted)."""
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


def draw_closed_loop(plt: Any, results: Any, scenarios: list[str]):
    """Arm position (with the reference) and VD/IVD currents, one column per scenario.

    ``results`` is a :class:`ScenarioResults` or one :class:`ArmResponse`; ``plt`` is
    :mod:`matplotlib.pyplot` (under whatever style the caller set).  Returns the figure.
    """
    responses = getattr(results, "responses", None)
    if responses is None:
        responses = {(results.scenario, results.mode): results}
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
    preset = getattr(results, "preset", None)
    if preset is not None:
        fig.suptitle(f"closed loop (preset: {preset})", fontsize=10)
    return fig


def plot_scenario(results: ScenarioResults, scenario: str):
    """Position of the three modes and the VD/IVD currents for one scenario (Fig. 7/8)."""
    import matplotlib.pyplot as plt

    return draw_closed_loop(plt, results, [scenario])


def save_scenario_figures(results: ScenarioResults, directory: str | Path) -> list[Path]:
    """Write one PNG per scenario into ``directory`` (created if needed); returns the paths."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .._atomic import atomic_path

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
