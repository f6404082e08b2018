"""Figures of the validator (the seed's Fig. 7 and 8); matplotlib is imported lazily."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .response import ArmResponse
    from .scenarios import ScenarioResults

_DEG = 180.0 / math.pi
_COLORS = {"PID": "tab:blue", "PID+VD": "tab:orange", "PID+IVD": "tab:green"}


def plot_response(resp: ArmResponse, ax=None, *, show_reference: bool = True, **kwargs: Any):
    """Arm position [deg] against time [s] on ``ax`` (a new figure when omitted)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.5))
    if show_reference:
        ax.plot(resp.time, resp.reference * _DEG, color="0.6", lw=1, ls="--", label="reference")
    color = _COLORS.get(resp.mode)
    ax.plot(resp.time, resp.position * _DEG, label=resp.mode, color=color, **kwargs)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("arm position [deg]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_scenario(results: ScenarioResults, scenario: str):
    """Position of the three modes and the VD/IVD currents for one scenario (Fig. 7/8).

    The figure of :func:`mrid.plotting.plot_closed_loop` for this one scenario.
    """
    from ..plotting import plot_closed_loop

    return plot_closed_loop(results, scenarios=[scenario])


def save_scenario_figures(results: ScenarioResults, directory: str | Path) -> list[Path]:
    """Write one PNG per scenario into ``directory`` (created if needed); returns the paths."""
    from ..plotting import plot_closed_loop

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scen in results.scenarios:
        target = out_dir / f"validate_{scen}.png"
        plot_closed_loop(results, target, scenarios=[scen])  # saved atomically, then closed
        paths.append(target)
    return paths
