"""Metrics and the response object of one simulation (python-control's response pattern)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..units import DEG_PER_RAD
from . import _kernel as K

if TYPE_CHECKING:  # pragma: no cover
    from .simulate import Case
    from .trajectories import Trajectory



def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class ArmMetrics:
    """Performance metrics of one simulation.

    Per event (a move of the reference or a disturbance pulse), over its window (from
    its start to the next event or the end):

    - overshoot [rad]: for a move, ``max((phi - target)*sign(target - start), 0)``;
      for a pulse, the peak deviation ``max |phi - target|``;
    - settling time [s]: from the event's start until the position enters and stays
      within the band (+/-1 % of the target, see ``Conventions``) up to the end of the
      window; NaN when the arm is outside the band at the end of the window.

    The scenario figures average over the *primary* events: the pulses if there are
    any (disturbance case), otherwise the moves (the seed's "average overshoot").

    Attributes
    ----------
    event_kinds : tuple of str
    event_starts : numpy.ndarray
        [s]
    overshoot : numpy.ndarray
        Per event [rad].
    settling : numpy.ndarray
        Per event [s] (NaN: not settled in its window).
    motor_energy : float
        ``integral |T_m * gear_ratio * dphi/dt| dt`` over the run [J].
    coil_energy : float
        ``integral R * I^2 dt`` over the run [J].
    rms_error : float
        RMS of the tracking error ``phi_ref - phi`` over the run [rad].
    """

    event_kinds: tuple[str, ...]
    event_starts: np.ndarray
    overshoot: np.ndarray
    settling: np.ndarray
    motor_energy: float
    coil_energy: float
    rms_error: float

    @classmethod
    def from_kernel(cls, traj: Trajectory, ev_out: np.ndarray, scal: np.ndarray) -> ArmMetrics:
        return cls(
            event_kinds=tuple(e.kind for e in traj.events),
            event_starts=np.array([e.start for e in traj.events]),
            overshoot=np.array(ev_out[:, 0]),
            settling=np.array(ev_out[:, 1]),
            motor_energy=float(scal[K.S_EMOTOR]),
            coil_energy=float(scal[K.S_ECOIL]),
            rms_error=float(scal[K.S_RMS]),
        )

    @property
    def primary(self) -> np.ndarray:
        """Indices of the events the scenario figures average over."""
        kinds = np.array(self.event_kinds)
        pulses = np.flatnonzero(kinds == "pulse")
        return pulses if pulses.size else np.flatnonzero(kinds == "move")

    @property
    def overshoot_rad(self) -> float:
        """Average overshoot over the primary events [rad]."""
        return float(np.mean(self.overshoot[self.primary]))

    @property
    def overshoot_deg(self) -> float:
        """Average overshoot over the primary events [deg]."""
        return self.overshoot_rad * DEG_PER_RAD

    @property
    def settled(self) -> bool:
        """Whether every primary event settled within its window."""
        return bool(np.all(np.isfinite(self.settling[self.primary])))

    @property
    def settling_s(self) -> float:
        """Average settling time over the primary events [s]; NaN if one did not settle."""
        return float(np.mean(self.settling[self.primary]))

    @property
    def energy_j(self) -> float:
        """Motor energy [J] (the seed's "energy consumption")."""
        return self.motor_energy

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary (None for a settling time that was not reached)."""
        return {
            "overshoot_deg": self.overshoot_deg,
            "settling_s": _json_float(self.settling_s),
            "settled": self.settled,
            "energy_j": self.motor_energy,
            "coil_energy_j": self.coil_energy,
            "rms_error_deg": self.rms_error * DEG_PER_RAD,
            "events": [
                {
                    "kind": k,
                    "start_s": float(t),
                    "overshoot_deg": float(o * DEG_PER_RAD),
                    "settling_s": _json_float(s),
                }
                for k, t, o, s in zip(
                    self.event_kinds, self.event_starts, self.overshoot, self.settling, strict=True
                )
            ],
        }


@dataclass(frozen=True)
class ArmResponse:
    """Time response of the arm (SI arrays, one value per recorded sample).

    Attributes
    ----------
    time : numpy.ndarray
        [s]
    position, reference : numpy.ndarray
        Arm position and reference [rad].
    velocity : numpy.ndarray
        [rad/s]
    motor_torque : numpy.ndarray
        Saturated motor torque T_m, before the gear [N*m].
    current : numpy.ndarray
        Coil current [A].
    gearbox_torque : numpy.ndarray
        Gearbox torque acting against the arm in Eq. 4 (``T_VD``, or ``T_VD*sign(v)``
        for the literal form) [N*m].
    disturbance_torque : numpy.ndarray
        External torque on the arm [N*m].
    hysteretic : numpy.ndarray
        Bouc-Wen variable z, in the gearbox's displacement unit (``gearbox_units``)
        [rad] or [deg].
    metrics : ArmMetrics
    case : Case
        The resolved arm, controller, conventions, trajectory and numerics.
    success : bool
        True: a diverged run raises :class:`~mrid.exceptions.SimulationError` instead.
    message : str
        What the integrator did (steps and step size).
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    motor_torque: np.ndarray
    current: np.ndarray
    gearbox_torque: np.ndarray
    reference: np.ndarray
    disturbance_torque: np.ndarray
    hysteretic: np.ndarray
    metrics: ArmMetrics
    case: Case
    success: bool = True
    message: str = "ok"

    @classmethod
    def from_record(cls, rec: np.ndarray, metrics: ArmMetrics, case: Case) -> ArmResponse:
        return cls(
            time=rec[:, K.R_T].copy(),
            position=rec[:, K.R_PHI].copy(),
            velocity=rec[:, K.R_V].copy(),
            motor_torque=rec[:, K.R_TM].copy(),
            current=rec[:, K.R_I].copy(),
            gearbox_torque=rec[:, K.R_TGB].copy(),
            reference=rec[:, K.R_REF].copy(),
            disturbance_torque=rec[:, K.R_TEXT].copy(),
            hysteretic=rec[:, K.R_Z].copy(),
            metrics=metrics,
            case=case,
            success=True,
            message=f"completed {case.n_steps} steps of {case.dt:g} s",
        )

    @property
    def scenario(self) -> str:
        return self.case.trajectory.name

    @property
    def mode(self) -> str:
        return self.case.controller.mode

    @property
    def position_deg(self) -> np.ndarray:
        """Arm position [deg]."""
        return self.position * DEG_PER_RAD

    def summary(self) -> dict[str, Any]:
        """Deprecated alias of :meth:`to_dict`."""
        return self.to_dict()

    def report(self) -> str:
        """One line of text: scenario, mode and the metrics."""
        m = self.metrics
        return (f"{self.scenario} {self.mode}: overshoot {m.overshoot_deg:.4g} deg, settling "
                f"{m.settling_s:.4g} s, motor energy {m.motor_energy:.4g} J ({self.message})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe record: scenario, mode, conventions and metrics."""
        return {
            "scenario": self.scenario,
            "mode": self.mode,
            **self.metrics.to_dict(),
            "conventions": asdict(self.case.conventions),
            "dt_s": self.case.dt,
        }

    def to_pandas(self):
        """The time series as a pandas DataFrame indexed by time [s], SI columns with units."""
        import pandas as pd

        return pd.DataFrame(
            {
                "position[rad]": self.position,
                "reference[rad]": self.reference,
                "velocity[rad/s]": self.velocity,
                "motor_torque[N*m]": self.motor_torque,
                "current[A]": self.current,
                "gearbox_torque[N*m]": self.gearbox_torque,
                "disturbance_torque[N*m]": self.disturbance_torque,
                "z": self.hysteretic,
            },
            index=pd.Index(self.time, name="time[s]"),
        )

    def plot(self, ax=None, **kwargs: Any):
        """Position (and current) against time; matplotlib imported lazily."""
        from ..plotting import plot_response

        return plot_response(self, ax=ax, **kwargs)
