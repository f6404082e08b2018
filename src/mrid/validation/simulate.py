"""One closed-loop simulation: :func:`simulate` -> :class:`~mrid.validation.response.ArmResponse`.

Options are keyword arguments routed to :class:`~mrid.validation.plant.Arm`,
:class:`~mrid.validation.controllers.Controller`,
:class:`~mrid.validation.conventions.Conventions` or the numerical settings below;
an unknown keyword raises ``TypeError`` (never swallowed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..exceptions import InputError, SimulationError
from ..tables import ParameterTable, seed_table
from . import _kernel as K
from .controllers import CONTROLLER_FIELDS, Controller
from .conventions import CONVENTION_FIELDS, Conventions, unit_scale
from .plant import ARM_FIELDS, Arm, Gearbox, GearboxGrid, gearbox_grid
from .response import ArmMetrics, ArmResponse
from .trajectories import Trajectory, build

#: numerical settings and their defaults
NUMERICS: dict[str, Any] = {
    "dt": 1e-4,  # [s]: 10 kHz
    "record_every": 1,
    "clamp": False,
    "grid_points": 101,
    "max_position": 100.0,  # [rad]: beyond this the run is declared diverged
    "reading": "text-order",  # Table 1 reading when no table is given
}


def seed_gearbox_table(reading: str = "text-order") -> ParameterTable:
    """The seed's Table 1 as a parameter table (:func:`mrid.tables.seed_table`)."""
    return seed_table(reading)


@dataclass(frozen=True)
class Case:
    """Everything one kernel call needs, resolved from the options."""

    arm: Arm
    controller: Controller
    conventions: Conventions
    trajectory: Trajectory
    grid: GearboxGrid
    dt: float
    record_every: int
    max_position: float

    @property
    def n_steps(self) -> int:
        return int(round(self.trajectory.duration / self.dt))

    def parameter_vector(self) -> np.ndarray:
        """The kernel's scalar parameter vector ``p``, packed by the names of ``K.P_FIELDS``."""
        a, c, v = self.arm, self.controller, self.conventions
        values = {
            "dt": self.dt, "nsteps": self.n_steps, "inertia": a.inertia, "gear": a.gear_ratio,
            "friction": a.friction, "kp": c.kp, "ki": c.ki, "kd": c.kd, "kf": c.friction_comp_gain,
            "fc_max": c.friction_comp_limit, "tm_max": c.motor_torque_limit, "i_small": c.current_small,
            "i_large": c.current_large, "tau": c.coil_time_constant, "resistance": c.coil_resistance,
            "mode": c.mode_code, "pid_scale": unit_scale(v.pid_units),
            "fc_scale": unit_scale(v.fc_units_resolved), "gb_scale": unit_scale(v.gearbox_units),
            "literal": 1.0 if v.eq4 == "literal" else 0.0, "band_frac": v.settle_band,
            "band_mode": 0.0 if v.settle_reference == "target" else 1.0,
            "phi0": self.trajectory.start_position if a.initial_position is None else a.initial_position,
            "v0": a.initial_velocity, "phi_max": self.max_position, "grid_i0": self.grid.i0,
            "grid_di": self.grid.di,
        }
        if values.keys() != K.P_INDEX.keys():  # the one field list and this packing must agree
            raise RuntimeError(f"kernel fields differ: {sorted(set(values) ^ set(K.P_INDEX))}")
        return np.array([values[name] for name, _ in K.P_FIELDS], dtype=float)


def split_options(options: dict[str, Any]) -> tuple[dict, dict, dict, dict]:
    """Split keyword options into (arm, controller, conventions, numerics); TypeError if unknown."""
    arm, ctl, conv, num = {}, {}, {}, {}
    unknown = []
    for key, value in options.items():
        if key in ARM_FIELDS:
            arm[key] = value
        elif key in CONTROLLER_FIELDS:
            ctl[key] = value
        elif key in CONVENTION_FIELDS:
            conv[key] = value
        elif key in NUMERICS:
            num[key] = value
        else:
            unknown.append(key)
    if unknown:
        raise TypeError(f"unrecognised keyword argument(s): {', '.join(sorted(unknown))}")
    return arm, ctl, conv, num


def make_case(
    table_or_model: Gearbox | None,
    trajectory: Trajectory | str,
    controller: Controller | str = "PID+IVD",
    *,
    arm: Arm | None = None,
    conventions: Conventions | None = None,
    **options: Any,
) -> Case:
    """Resolve a table/model, trajectory, controller and options into a :class:`Case`."""
    o_arm, o_ctl, o_conv, o_num = split_options(options)
    num = {**NUMERICS, **o_num}
    traj = build(trajectory) if isinstance(trajectory, str) else trajectory
    if not isinstance(traj, Trajectory):
        raise InputError(
            f"trajectory must be a Trajectory or a scenario name, got {type(traj).__name__}"
        )
    ctl = Controller(mode=controller) if isinstance(controller, str) else controller
    if not isinstance(ctl, Controller):
        raise InputError(
            f"controller must be a Controller or a mode name, got {type(ctl).__name__}"
        )
    ctl = replace(ctl, **o_ctl) if o_ctl else ctl
    arm_ = replace(arm or Arm(), **o_arm) if o_arm else (arm or Arm())
    conv = (
        replace(conventions or Conventions(), **o_conv)
        if o_conv
        else (conventions or Conventions())
    )
    dt = float(num["dt"])
    if not (0.0 < dt <= 1e-4 + 1e-15):
        raise InputError(f"dt must be in (0, 1e-4] s (10 kHz or finer), got {dt!r}")
    rec_every = int(num["record_every"])
    if rec_every < 1:
        raise InputError(f"record_every must be >= 1, got {rec_every!r}")
    if table_or_model is not None and "reading" in o_num:
        raise InputError("the 'reading' option selects a reading of the seed's Table 1; "
                         "it cannot apply to a given table or model")
    source = seed_gearbox_table(num["reading"]) if table_or_model is None else table_or_model
    grid = gearbox_grid(
        source, ctl.currents, clamp=bool(num["clamp"]), points=int(num["grid_points"])
    )
    return Case(arm_, ctl, conv, traj, grid, dt, rec_every, float(num["max_position"]))


def run(case: Case) -> ArmResponse:
    """Run one resolved case; SimulationError if it diverges."""
    n = case.n_steps
    n_rec = n // case.record_every + 1
    rec = np.empty((n_rec, K.NREC))
    ev = case.trajectory.event_array(case.dt)
    ev_out = np.empty((ev.shape[0], K.NO))
    scal = np.empty(K.NS)
    K.run_case(case.parameter_vector(), ev, case.grid.values, rec, case.record_every, ev_out, scal)
    if scal[K.S_STATUS] != 0.0:
        raise SimulationError(
            f"the {case.trajectory.name} simulation ({case.controller.mode}, "
            f"{case.conventions.label()}) diverged at t = {scal[K.S_TFAIL]:.4g} s "
            f"(|position| > {case.max_position:g} rad or non-finite state)"
        )
    metrics = ArmMetrics.from_kernel(case.trajectory, ev_out, scal)
    return ArmResponse.from_record(rec, metrics, case)


def simulate(
    table_or_model: Gearbox | None,
    trajectory: Trajectory | str,
    controller: Controller | str = "PID+IVD",
    *,
    arm: Arm | None = None,
    conventions: Conventions | None = None,
    **options: Any,
) -> ArmResponse:
    """Simulate the seed's arm with the MR gearbox under closed-loop control.

    Parameters
    ----------
    table_or_model : ParameterTable, BoucWen or None
        The gearbox: a Bouc-Wen parameter table (parameters interpolated between its
        currents), one :class:`~mrid.models.BoucWen` (used at every current), or
        ``None`` for the seed's Table 1 (``reading`` option).
    trajectory : Trajectory or str
        A trajectory, or a scenario name ("step", "pick-and-place", "stair",
        "disturbance") with default settings.
    controller : Controller or str
        A controller, or a mode name ("PID", "PID+VD", "PID+IVD").
    arm : Arm, optional
        The arm; the seed's by default.
    conventions : Conventions, optional
        Unit and form conventions; SI and the dissipative Eq. 4 by default.
    **options
        Any field of Arm, Controller or Conventions, or: ``dt`` (step [s], <= 1e-4),
        ``record_every`` (keep every n-th sample), ``clamp`` (clamp currents outside
        the table's range), ``grid_points`` (current grid size), ``max_position``
        (divergence threshold [rad]), ``reading`` (Table 1 reading when no table).

    Returns
    -------
    ArmResponse
        Time series, metrics and the resolved settings.

    Raises
    ------
    TypeError
        An unknown keyword argument.
    InputError, ExtrapolationError
        Bad options, or controller currents outside the table's range without ``clamp``.
    SimulationError
        The simulation diverged.

    Warns
    -----
    EnvelopeWarning
        The gearbox's angle range or peak speed leaves the table's fitted operating
        envelope (at the run's mean current) by more than 10 % (one line per run).
    """
    case = make_case(table_or_model, trajectory, controller, arm=arm, conventions=conventions, **options)
    response = run(case)
    if isinstance(table_or_model, ParameterTable):  # a fitted table knows what it was fitted on
        from ..envelope import warn_outside

        scale = unit_scale(case.conventions.gearbox_units)
        excess = table_or_model.envelope_excess(float(np.mean(response.current)), response.position * scale,
                                                response.velocity * scale)
        warn_outside(f"closed loop {case.trajectory.name} ({case.controller.mode})", excess)
    return response
