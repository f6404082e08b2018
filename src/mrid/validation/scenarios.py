"""The seed's four cases under the three modes, the Table 2 layout and the comparison with the seed.

:func:`run_scenarios` runs scenario x mode; :meth:`ScenarioResults.table2` formats the
seed's Table 2 (values and reduction proportions against PID);
:func:`compare_paper` sets mrid's numbers beside the seed's, with deviations and the
seed's three qualitative claims checked.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import seed
from ..envelope import TestedInput, inputs_tested, tested_input
from ..exceptions import InputError
from ..frozen import FrozenData
from ..jsonsafe import json_safe
from .controllers import MODES, Controller, normalise_mode
from .conventions import AUTO, choose_preset, preset_options, unit_scale
from .response import ArmResponse
from .simulate import simulate
from .trajectories import SCENARIOS, build

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

#: preset keys that say how the seed's Table 1 is read; not applied to a given table
TABLE_READING_KEYS = ("reading", "gearbox_units")

#: trajectory settings per preset and scenario (the choices the seed leaves open)
SCENARIO_SETTINGS: dict[str, dict[str, dict[str, Any]]] = {
    "si": {},
    "seed": {
        # every move 20 deg, like the stair default (see docs/reproduction.md)
        "pick-and-place": {"start_deg": -10.0},
        # the seed gives no pulse size: calibrated on Table 2's PID value (2.145 deg)
        "disturbance": {"pulse_torque": (20.0, -20.0), "pulse_duration": 0.05},
    },
}


def scenario_names(scenarios: str | Iterable[str]) -> list[str]:
    """``"all"`` -> every scenario; checks names (InputError for an unknown one)."""
    names = (
        list(SCENARIOS)
        if scenarios == "all"
        else ([scenarios] if isinstance(scenarios, str) else list(scenarios))
    )
    for name in names:
        if name not in SCENARIOS:
            raise InputError(
                f"unknown scenario {name!r} (expected one of {', '.join(SCENARIOS)}, all)"
            )
    return names


def _reduction(base: float, value: float) -> float:
    """Reduction proportion ``(base - value)/base`` (NaN if undefined)."""
    if not (math.isfinite(base) and math.isfinite(value)) or base == 0.0:
        return math.nan
    return (base - value) / base


@dataclass(frozen=True)
class ScenarioResults(FrozenData):
    """Responses of scenario x mode, with the settings they were run under (immutable:
    read-only mappings, :mod:`mrid.frozen`).

    Attributes
    ----------
    responses : dict
        (scenario, mode) -> ArmResponse.
    preset : str or None
        The preset in force (after resolving ``"auto"``).
    options : dict
        The options after applying the preset.
    preset_reason : str
        Why that preset is in force (:func:`~mrid.validation.conventions.choose_preset`).
    seed_gearbox : bool
        True when the gearbox is the seed's own Table 1 (no table was given): only then
        does :func:`compare_paper` grade the seed's claims.
    """

    responses: Mapping[tuple[str, str], ArmResponse]
    preset: str | None
    options: Mapping[str, Any] = field(default_factory=dict)
    preset_reason: str = ""
    seed_gearbox: bool = False

    @property
    def scenarios(self) -> list[str]:
        return list(dict.fromkeys(s for s, _ in self.responses))

    @property
    def modes(self) -> list[str]:
        return list(dict.fromkeys(m for _, m in self.responses))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: the preset and why, the options and :meth:`records`."""
        return json_safe({"preset": self.preset, "preset_reason": self.preset_reason,
                          "options": self.options, "records": self.records()})

    def to_pandas(self) -> pd.DataFrame:
        """One row per (scenario, mode): the metrics and reductions of :meth:`records`."""
        import pandas as pd

        return pd.DataFrame([{k: v for k, v in r.items() if k != "conventions"} for r in self.records()])

    def report(self) -> str:
        """The preset in force and why, the seed's Table 2 layout (:meth:`table2`), then a
        note per run whose move was not reached or whose oscillation grows."""
        lines = [f"preset: {self.preset} ({self.preset_reason})", self.table2()]
        notes = [f"  {s} {m}: {n}" for (s, m), r in self.responses.items() for n in r.metrics.describe()]
        if notes:
            lines += ["Notes:", *notes]
        return "\n".join(lines)

    def plot(self, path: str | os.PathLike[str] | None = None, **kwargs: Any) -> Figure | None:
        """The closed-loop responses (:func:`mrid.plotting.plot_closed_loop`)."""
        from ..plotting import plot_closed_loop

        return plot_closed_loop(self, path, **kwargs)

    def records(self) -> list[dict[str, Any]]:
        """One JSON-safe record per (scenario, mode), with reductions against PID."""
        out = []
        for (scen, _mode), resp in self.responses.items():
            rec = resp.to_dict()
            rec["preset"] = self.preset
            rec["preset_reason"] = self.preset_reason
            base = self.responses.get((scen, "PID"))
            if base is not None:
                rec["overshoot_reduction"] = _none(
                    _reduction(base.metrics.overshoot_deg, resp.metrics.overshoot_deg)
                )
                rec["settling_reduction"] = _none(
                    _reduction(base.metrics.settling_s, resp.metrics.settling_s)
                )
                rec["energy_reduction"] = _none(
                    _reduction(base.metrics.motor_energy, resp.metrics.motor_energy)
                )
            out.append(rec)
        return out

    def table2(self) -> str:
        """The seed's Table 2 layout for mrid's numbers (values and reduction proportions)."""
        modes = [m for m in MODES if m in self.modes]
        lines = [f"{'':16s}{'':24s}" + "".join(f"{m:>12s}" for m in modes)]
        for scen in self.scenarios:
            settle = "recovery time [s]" if scen == "disturbance" else "settling time [s]"
            rows = [
                ("overshoot [deg]", lambda r: r.metrics.overshoot_deg, "not reached"),
                (settle, lambda r: r.metrics.settling_s, "not settled"),
                ("motor energy [J]", lambda r: r.metrics.motor_energy, "-"),
            ]
            first = True
            for label, get, missing in rows:
                vals = [get(self.responses[(scen, m)]) for m in modes]
                lines.append(
                    f"{scen if first else '':16s}{label:24s}"
                    + "".join(f"{_fmt(v, missing):>12s}" for v in vals)
                )
                first = False
                if "PID" in modes:
                    base = vals[modes.index("PID")]
                    red = [
                        "NA" if m == "PID" else _pct(_reduction(base, v))
                        for m, v in zip(modes, vals, strict=True)
                    ]
                    lines.append(f"{'':16s}{'  reduction':24s}" + "".join(f"{x:>12s}" for x in red))
        return "\n".join(lines)


@inputs_tested.register(ScenarioResults)
def _closed_loop_inputs(source: ScenarioResults, table: Any, kind: str) -> list[TestedInput]:
    """Each run at its mean current [A], angles in the units the table reads (as the validator
    checks), against ``table``'s envelope (:func:`mrid.envelope.tested_inputs`)."""
    out = []
    for (scenario, mode), resp in source.responses.items():
        scale = unit_scale(resp.case.conventions.gearbox_units)
        out.append(tested_input(table, f"{scenario} ({mode})", float(np.mean(resp.current)),
                                resp.position * scale, resp.velocity * scale, None, None, "closed loop"))
    return out


def _fmt(x: float, missing: str = "not settled") -> str:
    return missing if not math.isfinite(x) else f"{x:.3f}"


def _pct(x: float) -> str:
    return "NA" if not math.isfinite(x) else f"{100 * x:.2f}%"


def _none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def run_scenarios(
    table_or_model: Any = None,
    scenarios: str | Iterable[str] = "all",
    modes: Sequence[str] = MODES,
    *,
    preset: str | None = AUTO,
    controller: Controller | None = None,
    scenario_settings: Mapping[str, Mapping[str, Any]] | None = None,
    **options: Any,
) -> ScenarioResults:
    """Run the seed's scenarios under the given modes.

    Parameters
    ----------
    table_or_model : ParameterTable, model or None
        The gearbox; ``None`` for the seed's Table 1 under the preset's reading.
    scenarios : "all", str or sequence of str
        Scenario names ("step", "pick-and-place", "stair", "disturbance").
    modes : sequence of str
        Controller modes.
    preset : str or None
        Named set of conventions and scenario settings (``"seed"``: the reading
        closest to the seed's Table 2; ``"si"``: every unit in rad); ``"auto"``
        (default): ``"seed"`` for the seed's own Table 1 (no table), ``"si"`` for a
        given table or model (:func:`~mrid.validation.conventions.choose_preset`);
        ``None``: the defaults of :func:`~mrid.validation.simulate`.  With a table,
        the preset's ``reading`` and ``gearbox_units`` (how Table 1 is read) are not
        applied: a parameter table is SI (displacement in rad) unless
        ``gearbox_units`` is given.
    controller : Controller, optional
        Base controller (its mode is replaced by each of ``modes``).
    scenario_settings : mapping, optional
        Per-scenario trajectory arguments, overriding the preset's.
    **options
        Options of :func:`~mrid.validation.simulate`, overriding the preset's.
    """
    preset, reason = choose_preset(table_or_model, preset)
    pre = preset_options(preset)
    if table_or_model is not None:
        # a given table is SI (displacement in rad): the preset's reading of Table 1
        # (which constants, which unit it was identified in) does not apply to it
        for key in TABLE_READING_KEYS:
            pre.pop(key, None)
    opts = {**pre, **options}
    settings = {k: dict(v) for k, v in SCENARIO_SETTINGS.get(preset or "", {}).items()}
    for k, v in (scenario_settings or {}).items():
        settings.setdefault(k, {}).update(v)
    base = controller or Controller()
    responses = {}
    mode_names = [normalise_mode(m) for m in modes]
    for scen in scenario_names(scenarios):
        traj = build(scen, **settings.get(scen, {}))
        for mode in mode_names:
            ctl = Controller(**{**base.__dict__, "mode": mode})
            responses[(scen, mode)] = simulate(table_or_model, traj, ctl, **opts)
    return ScenarioResults(responses, preset, opts, reason, table_or_model is None)


# --- comparison with the seed ----------------------------------------------------------


@dataclass(frozen=True)
class PaperComparison:
    """mrid's numbers beside the seed's Table 2.

    Attributes
    ----------
    rows : list of dict
        scenario, mode, metric ("overshoot_deg" or "settling_s"), paper, mrid,
        deviation (relative, mrid/paper - 1).
    claims : list of dict
        scenario, claim, holds (bool or None when undecidable), detail.
    """

    rows: list[dict[str, Any]]
    claims: list[dict[str, Any]]
    preset: str | None
    claims_note: str = ""

    @property
    def mean_abs_deviation(self) -> float:
        """Mean |relative deviation| over the comparable entries (unsettled entries count 1)."""
        devs = [
            min(abs(r["deviation"]), 1.0) if r["deviation"] is not None else 1.0
            for r in self.rows
            if r["paper"] is not None
        ]
        return sum(devs) / len(devs) if devs else math.nan

    def to_text(self) -> str:
        """Deprecated alias of :meth:`report`."""
        return self.report()

    def report(self) -> str:
        """Text: every compared entry, the mean deviation and the seed's claims."""
        lines = [
            f"Seed Table 2 vs mrid (preset: {self.preset})",
            f"{'scenario':16s}{'mode':9s}{'metric':16s}{'seed':>9s}{'mrid':>12s}{'deviation':>11s}",
        ]
        for r in self.rows:
            paper = "-" if r["paper"] is None else f"{r['paper']:.3f}"
            missing = "not reached" if r["metric"] == "overshoot_deg" else "not settled"
            mrid = missing if r["mrid"] is None else f"{r['mrid']:.3f}"
            dev = "-" if r["deviation"] is None else f"{100 * r['deviation']:+.1f}%"
            lines.append(
                f"{r['scenario']:16s}{r['mode']:9s}{r['metric']:16s}{paper:>9s}{mrid:>12s}{dev:>11s}"
            )
        lines.append(
            f"mean |deviation|: {100 * self.mean_abs_deviation:.1f}% "
            "(entries not reached, not settled or missing count as 100%)"
        )
        lines.append("Claims of the seed:" + (f" {self.claims_note}" if self.claims_note else ""))
        for c in self.claims:
            mark = {True: "holds", False: "fails", None: "undecided"}[c["holds"]]
            lines.append(f"  [{mark:9s}] {c['scenario']:16s}{c['claim']}: {c['detail']}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "rows": self.rows,
            "claims": self.claims,
            "claims_note": self.claims_note,
            "mean_abs_deviation": self.mean_abs_deviation,
        }


def _decided(holds: bool, *values: float) -> bool | None:
    """``holds``, or None when one of the compared figures is undefined (not reached, not settled)."""
    return bool(holds) if all(math.isfinite(v) for v in values) else None


def _claims(results: ScenarioResults, rel_tol: float = 0.01) -> list[dict[str, Any]]:
    out = []
    for scen in results.scenarios:
        if any((scen, mode) not in results.responses for mode in MODES):
            continue
        m = {k: results.responses[(scen, k)].metrics for k in MODES}
        os_pid, os_vd, os_ivd = (m[k].overshoot_deg for k in MODES)
        if scen != "disturbance":
            equal = abs(os_vd - os_ivd) <= rel_tol * max(abs(os_vd), 1e-12) and os_vd < os_pid
            out.append(
                {
                    "scenario": scen,
                    "claim": "VD and IVD reduce overshoot equally",
                    "holds": _decided(equal, os_pid, os_vd, os_ivd),
                    "detail": "PID {}, VD {}, IVD {} deg".format(
                        *(_fmt(x, "not reached") for x in (os_pid, os_vd, os_ivd))),
                }
            )
            ts = [m[k].settling_s for k in MODES]
            # IVD settles, and before every mode that settles at all
            holds: bool | None = math.isfinite(ts[2]) and all(
                (not math.isfinite(t)) or ts[2] < t for t in ts[:2]
            )
            out.append(
                {
                    "scenario": scen,
                    "claim": "IVD settles fastest",
                    "holds": holds,
                    "detail": "PID {}, VD {}, IVD {} s".format(*(_fmt(x) for x in ts)),
                }
            )
        else:
            out.append(
                {
                    "scenario": scen,
                    "claim": "IVD resists the disturbance best",
                    "holds": _decided(os_ivd < os_vd and os_ivd < os_pid, os_pid, os_vd, os_ivd),
                    "detail": "PID {}, VD {}, IVD {} deg".format(
                        *(_fmt(x, "not reached") for x in (os_pid, os_vd, os_ivd))),
                }
            )
        e = [m[k].motor_energy for k in MODES]
        out.append(
            {
                "scenario": scen,
                "claim": "IVD uses less motor energy than VD",
                "holds": bool(e[2] < e[1]),
                "detail": "PID {:.3f}, VD {:.3f}, IVD {:.3f} J".format(*e),
            }
        )
    return out


def compare_paper(results: ScenarioResults | None = None, *, grade_claims: bool | None = None,
                  **kwargs: Any) -> PaperComparison:
    """Set mrid's results beside the seed's Table 2 and check the seed's claims.

    Parameters
    ----------
    results : ScenarioResults, optional
        From :func:`run_scenarios`; run with ``**kwargs`` (all scenarios, all modes)
        when omitted.
    grade_claims : bool, optional
        Grade the seed's claims; by default only on the seed's own Table 1.  True
        grades them on any gearbox (for experiments on variants of Table 1).

    Notes
    -----
    The seed's claims (VD and IVD reduce overshoot equally, IVD settles fastest, IVD
    uses less energy than VD, IVD resists the disturbance best) are statements about
    its own gearbox, so they are graded only when ``results`` ran the seed's Table 1
    (``results.seed_gearbox``); for a given table ``claims`` is empty and
    ``claims_note`` says why.  A claim whose figures are undefined (a move not
    reached, a mode not settled) is undecided (``holds`` None).
    """
    if results is None:
        results = run_scenarios(**kwargs)
    rows = []
    for scen in results.scenarios:
        for mode in MODES:
            resp = results.responses.get((scen, mode))
            if resp is None:
                continue
            paper_os, paper_ts = seed.TABLE2[scen][mode]
            ours = {
                "overshoot_deg": resp.metrics.overshoot_deg,
                "settling_s": resp.metrics.settling_s,
            }
            for metric, paper in (("overshoot_deg", paper_os), ("settling_s", paper_ts)):
                val = ours[metric]
                mrid = val if math.isfinite(val) else None
                dev = (val / paper - 1.0) if (paper is not None and mrid is not None) else None
                rows.append(
                    {
                        "scenario": scen,
                        "mode": mode,
                        "metric": metric,
                        "paper": paper,
                        "mrid": mrid,
                        "deviation": dev,
                    }
                )
    if results.seed_gearbox if grade_claims is None else grade_claims:
        return PaperComparison(rows, _claims(results), results.preset)
    note = ("not graded: they concern the seed's own gearbox (Table 1); run without a table to grade "
            "them")
    return PaperComparison(rows, [], results.preset, note)
