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
    """Position of the three modes and the VD/IVD currents for one scenario (Fig. 7/8)."""
    import matplotlib.pyplot as plt

    fig, (ax_pos, ax_cur) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5),
                                         gridspec_kw={"height_ratios": [2, 1]})
    first = True
    for (scen, mode), resp in results.responses.items():
        if scen != scenario:
            continue
        plot_response(resp, ax_pos, show_reference=first, lw=1.2)
        first = False
        if mode != "PID":
            ax_cur.plot(resp.time, resp.current, label=mode, color=_COLORS.get(mode), lw=1)
    ax_pos.set_xlabel("")
    ax_pos.set_title(f"{scenario} (preset: {results.preset})")
    ax_cur.set_xlabel("time [s]")
    ax_cur.set_ylabel("coil current [A]")
    ax_cur.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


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
        with atomic_path(target) as tmp:
            fig.savefig(tmp, dpi=120, format="png")
        plt.close(fig)
        paths.append(target)
    return paths
