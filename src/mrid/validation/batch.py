"""Sweeps: many cases of one trajectory in one parallel kernel call.

>>> from mrid.validation import sweep
>>> df = sweep(None, "step", "PID+IVD", grid={"kp": [1, 2, 3], "current_large": [0.5, 1.0]})

Each case is a set of :func:`~mrid.validation.simulate` options (gains, currents,
inertia, conventions, even ``table`` or ``mode``); the grid is expanded as a
Cartesian product and appended to ``cases``.  No time series are kept, only the
metrics, so 1000 cases of 5 s run in about a second on two cores.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InputError, SimulationError
from ..parallel import TASKS_PER_WORKER, map_tasks, n_workers, warm_up_on_workers
from ..units import DEG_PER_RAD
from . import _kernel as K
from .controllers import Controller
from .plant import Gearbox
from .response import ArmMetrics
from .simulate import Case, make_case
from .trajectories import Trajectory, build, step

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: fewest sweep cases per task (below this, scheduling costs more than the cases)
MIN_SWEEP_CHUNK = 200


def expand_grid(grid: Mapping[str, Sequence[Any]] | None) -> list[dict[str, Any]]:
    """Cartesian product of option values: ``{"kp": [1, 2], "mode": ["PID"]}`` -> 2 cases."""
    if not grid:
        return []
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*grid.values())]


def sweep(
    table_or_model: Gearbox | None,
    trajectory: Trajectory | str,
    controller: Controller | str = "PID+IVD",
    *,
    grid: Mapping[str, Sequence[Any]] | None = None,
    cases: Sequence[Mapping[str, Any]] | None = None,
    errors: str = "raise",
    client: Any = None,
    **options: Any,
) -> pd.DataFrame:
    """Run many variants of one scenario in parallel and tabulate their metrics.

    Parameters
    ----------
    table_or_model : ParameterTable, BoucWen or None
        Default gearbox (``None``: the seed's Table 1); a case may override it with
        the key ``"table"``.
    trajectory : Trajectory or str
        The trajectory shared by all cases.
    controller : Controller or str
        Default controller; a case may override its fields or ``"mode"``.
    grid : mapping of str to sequence, optional
        Option values to combine (Cartesian product).
    cases : sequence of mapping, optional
        Explicit cases (option overrides), run before the grid's.
    errors : {"raise", "flag"}
        On a diverged case: raise :class:`~mrid.exceptions.SimulationError`, or keep
        it with ``status = "diverged"`` and NaN metrics (flagged, never silent).
    client : distributed.Client, optional
        Spread the cases over this Dask cluster in chunks (:func:`sweep_on`);
        the rows equal the serial sweep's.
    **options
        Options common to every case (as for :func:`~mrid.validation.simulate`).

    Returns
    -------
    pandas.DataFrame
        One row per case: the case's options, ``status`` and the metrics of
        :meth:`ArmMetrics.scalars` (``overshoot_deg`` NaN when a move was not reached,
        ``reached``, ``reach_fraction``, ``shortfall_deg``, ``settling_s``, ``settled``,
        ``growing_oscillation``, ``energy_j``, ``coil_energy_j``, ``rms_error_deg``),
        and per-event ``overshoot_deg_<i>`` / ``settling_s_<i>``.
    """
    import pandas as pd

    if client is not None:  # chunks of cases on the cluster (mrid.parallel); each comes back here
        return sweep_on(client, table_or_model, trajectory, controller, grid=grid, cases=cases,
                        errors=errors, **options)
    if errors not in ("raise", "flag"):
        raise InputError(f"errors must be 'raise' or 'flag', got {errors!r}")
    all_cases = [dict(c) for c in (cases or [])] + expand_grid(grid) or [{}]
    traj = build(trajectory) if isinstance(trajectory, str) else trajectory
    resolved = [_resolve(table_or_model, traj, controller, {**options, **case}) for case in all_cases]
    P, G = _pack(resolved)
    ev = traj.event_array(resolved[0].dt)
    ev_out = np.empty((len(resolved), ev.shape[0], K.NO))
    scal = np.empty((len(resolved), K.NS))
    K.run_batch(P, ev, G, ev_out, scal)
    rows = [_row(i, case, c, traj, ev_out[i], scal[i], errors)
            for i, (case, c) in enumerate(zip(all_cases, resolved, strict=True))]
    return pd.DataFrame(rows)


def _resolve(table_or_model: Any, traj: Trajectory, controller: Controller | str, opts: dict[str, Any]) -> Case:
    """One case of a sweep: its ``table`` and ``mode`` overrides applied, resolved by make_case."""
    table = opts.pop("table", table_or_model)
    mode = opts.pop("mode", None)
    ctl = controller
    if mode is not None:
        ctl = (Controller(mode=mode) if isinstance(controller, str)
               else Controller(**{**controller.__dict__, "mode": mode}))
    return make_case(table, traj, ctl, **opts)


def _pack(resolved: list) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's parameter vectors (n_cases, NP) and gearbox grids (n_cases, 5, n_grid)."""
    if len({c.dt for c in resolved}) != 1:
        raise InputError("all cases of a sweep must share one dt")
    n_grid = max(c.grid.values.shape[1] for c in resolved)
    P = np.empty((len(resolved), K.NP))
    G = np.empty((len(resolved), 5, n_grid))
    for i, c in enumerate(resolved):
        P[i] = c.parameter_vector()
        if c.grid.values.shape[1] not in (1, n_grid):  # 1: a constant (model) grid, broadcast
            raise InputError("cases of a sweep must use the same grid_points")
        G[i] = c.grid.values
    return P, G


#: the metrics of a diverged case: NaN, the flags too (a run cut short decides neither)
_DIVERGED = {"status": "diverged", "overshoot_deg": math.nan, "reached": math.nan, "reach_fraction": math.nan,
             "shortfall_deg": math.nan, "settling_s": math.nan, "settled": False,
             "growing_oscillation": math.nan, "energy_j": math.nan, "coil_energy_j": math.nan,
             "rms_error_deg": math.nan}


def _row(i: int, case: Mapping[str, Any], c: Any, traj: Trajectory, ev_out: np.ndarray, scal: np.ndarray,
         errors: str) -> dict[str, Any]:
    """One row of the sweep's table: the case's options (non-scalars as their repr) and metrics."""
    row: dict[str, Any] = {k: (v if np.isscalar(v) or v is None else repr(v)) for k, v in case.items()}
    row["mode"] = c.controller.mode
    if scal[K.S_STATUS] != 0.0:
        if errors == "raise":
            raise SimulationError(f"case {i} ({case}) of the {traj.name} sweep diverged at "
                                  f"t = {scal[K.S_TFAIL]:.4g} s")
        row.update(_DIVERGED)
        return row
    m = ArmMetrics.from_kernel(traj, ev_out, scal)
    row.update(status="ok", **m.scalars())
    for j in range(ev_out.shape[0]):
        row[f"overshoot_deg_{j}"] = m.overshoot[j] * DEG_PER_RAD
        row[f"settling_s_{j}"] = m.settling[j]
    return row


# ---- distributed closed-loop sweeps --------------------------------------------------------
@warm_up_on_workers
def _warm_up() -> None:
    """Load the validator's numba kernels (from the cache) on a worker."""
    sweep(None, step(duration=0.05), "PID")


def _sweep_chunk(cases: list[dict[str, Any]], *, table_or_model: Any, trajectory: Any, controller: Any,
                 options: Mapping[str, Any]) -> pd.DataFrame:
    return sweep(table_or_model, trajectory, controller, cases=cases, **options)


def sweep_on(client: Any, table_or_model: Any, trajectory: Any, controller: Any = "PID+IVD", *,
             grid: Mapping[str, Sequence[Any]] | None = None, cases: Sequence[Mapping[str, Any]] | None = None,
             chunk: int | None = None, **options: Any) -> pd.DataFrame:
    """:func:`sweep` with its cases spread over a Dask cluster (:func:`mrid.parallel.map_tasks`).

    The cases (explicit ones first, then the grid's) are cut into chunks of at least
    :data:`MIN_SWEEP_CHUNK`, about :data:`mrid.parallel.TASKS_PER_WORKER` per worker; each
    chunk is one serial sweep on a worker.  The rows come back in the serial order and equal
    the serial sweep's.  ``client=None`` runs the chunks in this process.

    Returns
    -------
    pandas.DataFrame
        As :func:`sweep`.
    """
    import pandas as pd

    all_cases = [dict(c) for c in (cases or [])] + expand_grid(grid)
    if not all_cases:
        all_cases = [{}]
    errors = options.pop("errors", "raise")
    workers = n_workers(client) if client is not None else 1
    size = chunk or max(MIN_SWEEP_CHUNK, math.ceil(len(all_cases) / (TASKS_PER_WORKER * workers)))
    chunks = [all_cases[s:s + size] for s in range(0, len(all_cases), size)]
    # chunks flag divergence; raising is done here, so the message numbers the case in the whole sweep
    common = {"table_or_model": table_or_model, "trajectory": trajectory, "controller": controller,
              "options": {**options, "errors": "flag" if errors == "raise" else errors}}
    frames = map_tasks(_sweep_chunk, chunks, client=client, chunk=1, common=common)
    rows = pd.concat(frames, ignore_index=True)
    diverged = np.flatnonzero(rows["status"].to_numpy() != "ok")
    if errors == "raise" and diverged.size:
        first = int(diverged[0])
        try:  # the serial sweep of that one case gives the exact message (time of failure)
            _sweep_chunk([all_cases[first]], **{**common, "options": {**options, "errors": "raise"}})
        except SimulationError as exc:
            raise SimulationError(str(exc).replace("case 0 ", f"case {first} ", 1)) from None
    return rows
