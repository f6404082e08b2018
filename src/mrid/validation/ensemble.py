"""The fit's uncertainty in the closed loop: the seed's arm run with parameter sets drawn
from a table's covariance.

>>> from mrid.validation import simulate_ensemble
>>> ens = simulate_ensemble(table, "step", "PID+IVD", samples=1000, seed=1)
>>> ens.percentiles()["overshoot_deg_p95"]

The draws (:meth:`mrid.tables.ParameterTable.sample`, admissible multivariate-normal
parameter sets) run as the cases of one :func:`~mrid.validation.sweep`, so their
metrics come from the same kernel and the same metric function as every other run,
and 1000 samples of the 5 s step cost about a 1000-case sweep (seconds, no traces
kept).  With ``client=`` the sweep is spread over a Dask cluster
(:func:`mrid.validation.batch.sweep_on`); the metrics equal the serial run's.

A metric a sample does not have (overshoot of a move the arm never reached, settling
time of an arm that did not settle) is NaN for that sample; the percentiles of a
metric are taken over the samples that have it, and the counts say how many did.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import InputError, SimulationError
from ..jsonsafe import json_safe
from ..tables import ParameterTable
from .batch import sweep
from .controllers import Controller
from .trajectories import Trajectory, build

#: the metrics an ensemble summarises (the sweep's column names; units in the names)
METRICS = ("overshoot_deg", "settling_s", "energy_j", "coil_energy_j", "rms_error_deg")

#: the percentiles reported next to each nominal metric [%]
PERCENTILES = (5, 50, 95)

#: text labels of the metrics shown by :meth:`ArmEnsemble.report`, in the seed's Table 2 order
_REPORTED = (("overshoot_deg", "overshoot [deg]"), ("settling_s", "settling time [s]"),
             ("energy_j", "motor energy [J]"))


def percentile_key(metric: str, q: float) -> str:
    """The name of a percentile of a metric: ``percentile_key("settling_s", 95) == "settling_s_p95"``."""
    return f"{metric}_p{int(q):02d}"


def draw_parameter_sets(table: Any, samples: int, seed: int | None = None) -> list[ParameterTable]:
    """``samples`` admissible parameter sets drawn from ``table``'s covariance.

    Raises
    ------
    InputError
        ``samples`` is not a whole number >= 1, ``table`` is not a parameter table, or
        it carries no covariance (:class:`~mrid.exceptions.TableError`).
    """
    if not isinstance(samples, (int, np.integer)) or isinstance(samples, bool) or samples < 1:
        raise InputError(f"samples must be a whole number >= 1, got {samples!r}")
    if not isinstance(table, ParameterTable):
        raise InputError("an ensemble needs a fitted parameter table (its covariance), got "
                         f"{'the seed Table 1 (no table)' if table is None else type(table).__name__}")
    return table.sample(int(samples), seed)


@dataclass(frozen=True)
class ArmEnsemble:
    """Closed-loop metrics of a table and of parameter sets drawn from its covariance.

    Attributes
    ----------
    table : ParameterTable
        The nominal (fitted) table.
    draws : tuple of ParameterTable
        The drawn parameter sets, in sample order.
    trajectory : Trajectory
    controller : Controller or str
    seed : int or None
        Seed of the draws.
    nominal : dict
        The nominal table's metrics (:data:`METRICS`, NaN where undefined).
    samples : pandas.DataFrame
        One row per draw: ``sample``, ``status`` (``ok``/``diverged``), the sweep's
        metric columns (NaN where a sample has no value), per-event columns, and the
        drawn value of each parameter of the covariance, named by its label
        (``alpha[0]``: alpha at the table's first current; units in ``table.units``).
    options : dict
        The simulation options shared by every run.
    """

    table: ParameterTable
    draws: tuple[ParameterTable, ...]
    trajectory: Trajectory
    controller: Controller | str
    seed: int | None
    nominal: dict[str, float]
    samples: Any
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def scenario(self) -> str:
        return self.trajectory.name

    @property
    def mode(self) -> str:
        return self.controller if isinstance(self.controller, str) else self.controller.mode

    @property
    def n_samples(self) -> int:
        return len(self.draws)

    def counts(self) -> dict[str, int]:
        """``samples``; ``reached_samples`` (a finite overshoot), ``settled_samples`` (a finite
        settling time) and ``diverged_samples`` among them."""
        df = self.samples
        return {"samples": self.n_samples,
                "reached_samples": int(np.isfinite(df["overshoot_deg"].to_numpy(float)).sum()),
                "settled_samples": int(np.isfinite(df["settling_s"].to_numpy(float)).sum()),
                "diverged_samples": int((df["status"] != "ok").sum())}

    def percentiles(self, q: Sequence[float] = PERCENTILES) -> dict[str, float]:
        """``<metric>_pNN`` of every metric over the samples that have it (NaN if none has)."""
        out = {}
        for metric in METRICS:
            values = self.samples[metric].to_numpy(float)
            values = values[np.isfinite(values)]
            for p in q:
                out[percentile_key(metric, p)] = float(np.percentile(values, p)) if values.size else math.nan
        return out

    def summary(self) -> dict[str, Any]:
        """One flat record: each nominal metric followed by its percentiles, the counts and the seed."""
        pct = self.percentiles()
        out: dict[str, Any] = {"scenario": self.scenario, "mode": self.mode}
        for metric in METRICS:
            out[metric] = self.nominal[metric]
            out.update({percentile_key(metric, p): pct[percentile_key(metric, p)] for p in PERCENTILES})
        return {**out, **self.counts(), "seed": self.seed}

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe :meth:`summary` (NaN as None)."""
        return json_safe(self.summary())

    def to_pandas(self):
        """The per-sample metrics (a copy of :attr:`samples`)."""
        return self.samples.copy()

    def report(self) -> str:
        """Text: nominal, p05, p50 and p95 of overshoot, settling time and motor energy."""
        return "\n".join(ensemble_lines([self]))

    def position_band(self, traces: int = 200, record_every: int = 10,
                      q: Sequence[float] = (5, 50, 95)) -> dict[str, np.ndarray]:
        """Percentiles of the arm position over time, from the first ``traces`` draws.

        The sweep keeps no time series, so the draws are simulated again with traces
        (one :func:`~mrid.validation.simulate` each, every ``record_every``-th sample).

        Returns
        -------
        dict
            ``time`` [s], ``reference`` and ``nominal`` position [rad], and ``pNN``
            (one per percentile in ``q``) [rad]; draws that diverge are left out.
        """
        from .simulate import simulate

        opts = {**self.options, "record_every": int(record_every)}
        nominal = simulate(self.table, self.trajectory, self.controller, **opts)
        positions = []
        for draw in self.draws[:max(int(traces), 1)]:
            try:
                positions.append(simulate(draw, self.trajectory, self.controller, **opts).position)
            except SimulationError:
                continue
        band = np.percentile(np.array(positions), list(q), axis=0) if positions else None
        out = {"time": nominal.time, "reference": nominal.reference, "nominal": nominal.position}
        for k, p in enumerate(q):
            out[f"p{int(p):02d}"] = band[k] if band is not None else np.full_like(nominal.time, np.nan)
        return out

    def plot(self, path=None, **kwargs: Any):
        """The position band and the metric histograms (:func:`mrid.plotting.plot_ensemble`)."""
        from ..plotting import plot_ensemble

        return plot_ensemble(self, path, **kwargs)


def _fmt(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.3f}"


def ensemble_lines(ensembles: Sequence[ArmEnsemble]) -> list[str]:
    """The text table of several ensembles (one block of rows per scenario and mode)."""
    if not ensembles:
        return []
    first = ensembles[0]
    seed = "no seed" if first.seed is None else f"seed {first.seed}"
    lines = [f"Ensemble: {first.n_samples} parameter sets drawn from the fit's covariance ({seed}); "
             "percentiles over the samples that have the metric",
             f"{'scenario':16s}{'mode':9s}{'metric':20s}{'nominal':>10s}{'p05':>10s}{'p50':>10s}{'p95':>10s}"
             "  samples"]
    for ens in ensembles:
        row = ens.summary()
        counts = {"overshoot_deg": f"{row['reached_samples']}/{row['samples']} reached",
                  "settling_s": f"{row['settled_samples']}/{row['samples']} settled",
                  "energy_j": (f"{row['diverged_samples']} diverged" if row["diverged_samples"] else "")}
        for k, (metric, label) in enumerate(_REPORTED):
            values = [row[metric]] + [row[percentile_key(metric, p)] for p in PERCENTILES]
            lead = f"{ens.scenario:16s}{ens.mode:9s}" if k == 0 else " " * 25
            lines.append(f"{lead}{label:20s}" + "".join(f"{_fmt(v):>10s}" for v in values)
                         + f"  {counts[metric]}".rstrip())
    return lines


def ensemble_from_draws(table: ParameterTable, draws: Sequence[ParameterTable], trajectory: Trajectory | str,
                        controller: Controller | str = "PID+IVD", *, seed: int | None = None,
                        client: Any = None, chunk: int | None = None, **options: Any) -> ArmEnsemble:
    """The ensemble of given parameter sets (see :func:`simulate_ensemble`).

    The nominal table is case 0 of the same sweep as the draws; a nominal run that
    diverges raises :class:`~mrid.exceptions.SimulationError`, a draw that diverges
    is kept with ``status = "diverged"`` and NaN metrics.
    """
    traj = build(trajectory) if isinstance(trajectory, str) else trajectory
    cases = [{"table": t} for t in (table, *draws)]
    spread = {} if client is None or chunk is None else {"chunk": int(chunk)}  # cases per Dask task
    rows = sweep(None, traj, controller, cases=cases, errors="flag", client=client, **spread, **options)
    rows = rows.drop(columns=["table"])
    if rows["status"].iloc[0] != "ok":
        sweep(None, traj, controller, cases=cases[:1], **options)  # raises with the time of failure
    nominal = {m: float(rows[m].iloc[0]) for m in METRICS}
    samples = rows.iloc[1:].reset_index(drop=True)
    samples.insert(0, "sample", np.arange(len(samples)))
    for label, values in _drawn_values(table, draws).items():
        samples[label] = values
    return ArmEnsemble(table, tuple(draws), traj, controller, seed, nominal, samples, dict(options))


def _drawn_values(table: ParameterTable, draws: Sequence[ParameterTable]) -> dict[str, np.ndarray]:
    """Each covariance label (``alpha[0]``: row 0 of alpha; ``beta``: a shared value) -> its drawn values."""
    out = {}
    for label in (table.covariance or {}).get("parameters", []):
        name, _, row = label.partition("[")
        k = int(row[:-1]) if row else 0
        out[label] = np.array([d.values[name][k] for d in draws], dtype=float)
    return out


def simulate_ensemble(table: ParameterTable, trajectory: Trajectory | str, controller: Controller | str = "PID+IVD",
                      *, samples: int, seed: int | None = None, client: Any = None, chunk: int | None = None,
                      **options: Any) -> ArmEnsemble:
    """Run the seed's arm with ``samples`` parameter sets drawn from the table's covariance.

    Parameters
    ----------
    table : ParameterTable
        A fitted Bouc-Wen table with its covariance (``fit_global(...).table()`` or a
        file it wrote).
    trajectory : Trajectory or str
        The trajectory, or a scenario name with default settings.
    controller : Controller or str
        The controller, or a mode name.
    samples : int
        Number of parameter sets (>= 1).
    seed : int, optional
        Seed of the draws: the same seed gives the same draws and percentiles.
    client : distributed.Client, optional
        Run the sweep on this Dask cluster (:func:`mrid.validation.batch.sweep_on`); the result
        equals the serial one.
    chunk : int, optional
        Cases per Dask task (default: :func:`mrid.validation.batch.sweep_on`'s); only with ``client``.
    **options
        Options of :func:`~mrid.validation.simulate`, shared by every run.

    Returns
    -------
    ArmEnsemble
        ``nominal``, ``percentiles()``, per-sample ``to_pandas()``, ``report()``,
        ``to_dict()``, ``plot()``.

    Raises
    ------
    InputError
        Bad ``samples``, no table or a table without covariance, bad options.
    SimulationError
        The nominal table's run diverged.
    """
    draws = draw_parameter_sets(table, samples, seed)
    return ensemble_from_draws(table, draws, trajectory, controller, seed=seed, client=client, chunk=chunk,
                               **options)


def scenario_ensembles(results: Any, table: ParameterTable, *, samples: int | None = None,
                       seed: int | None = None, draws: Sequence[ParameterTable] | None = None,
                       client: Any = None) -> dict[tuple[str, str], ArmEnsemble]:
    """An ensemble for each (scenario, mode) of a :class:`~mrid.validation.ScenarioResults`.

    Every case runs under its own trajectory, controller and the results' options, with
    one set of draws (given, or ``samples`` drawn with ``seed``) shared by all cases.
    """
    draws = list(draws) if draws is not None else draw_parameter_sets(table, samples, seed)
    out = {}
    for key, resp in results.responses.items():
        out[key] = ensemble_from_draws(table, draws, resp.case.trajectory, resp.case.controller, seed=seed,
                                       client=client, **results.options)
    return out


def add_percentiles(records: Sequence[Mapping[str, Any]],
                    ensembles: Mapping[tuple[str, str], ArmEnsemble]) -> list[dict[str, Any]]:
    """The records of :meth:`ScenarioResults.records` with each ensemble's percentiles and counts."""
    out = []
    for rec in records:
        ens = ensembles.get((rec["scenario"], rec["mode"]))
        extra = {} if ens is None else {k: v for k, v in ens.to_dict().items() if k not in rec}
        out.append({**rec, **extra})
    return out


__all__ = ["METRICS", "PERCENTILES", "ArmEnsemble", "add_percentiles", "draw_parameter_sets", "ensemble_from_draws",
           "ensemble_lines", "percentile_key", "scenario_ensembles", "simulate_ensemble"]
