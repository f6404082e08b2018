"""Metrics and the response object of one simulation (python-control's response pattern)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..frozen import FrozenData
from ..jsonsafe import json_safe
from ..units import DEG_PER_RAD
from . import _kernel as K

if TYPE_CHECKING:  # pragma: no cover
    from .simulate import Case
    from .trajectories import Trajectory



def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


#: successive growing error peaks (each ``K.GROWTH_RATIO`` times the previous) that flag
#: a growing oscillation
GROWING_PEAKS = 3


@dataclass(frozen=True)
class ArmMetrics:
    """Performance metrics of one simulation.

    Per event (a move of the reference or a disturbance pulse), over its window (from
    its start to the next event or the end):

    - closest approach [rad]: for a move, ``max((phi - target)*sign(target - start))``
      (negative: the arm stopped short of the target); for a pulse, the peak deviation
      ``max |phi - target|``;
    - reached: a move is reached when its closest approach comes within the settling
      band (``>= -band``); pulses are always "reached";
    - overshoot [rad]: ``max(closest approach, 0)`` of a reached move (NaN when the
      move was not reached: an arm that stops short has no overshoot, not zero); for a
      pulse, the peak deviation;
    - settling time [s]: from the event's start until the position enters and stays
      within the band (+/-1 % of the target, see ``Conventions``) up to the end of the
      window; NaN when the arm is outside the band at the end of the window;
    - growing oscillation: at each turning point of the arm (the velocity changes sign,
      samples at rest skipped) the error ``|phi - target|`` is a peak; the window ends
      with ``GROWING_PEAKS`` (3) successive peaks each more than ``GROWTH_RATIO`` (1.01)
      times the one before, and the last peak outside the band.

    The scenario figures average over the *primary* events: the pulses if there are
    any (disturbance case), otherwise the moves (the seed's "average overshoot"); the
    scenario's overshoot is NaN unless every move was reached.

    Attributes
    ----------
    event_kinds : tuple of str
    event_starts : numpy.ndarray
        [s]
    event_moves : numpy.ndarray
        ``|target - start|`` per event [rad] (0 for a pulse).
    overshoot : numpy.ndarray
        Per event [rad] (NaN: a move not reached).
    settling : numpy.ndarray
        Per event [s] (NaN: not settled in its window).
    closest : numpy.ndarray
        Closest approach per event [rad] (see above).
    band : numpy.ndarray
        Half-width of the settling band per event [rad].
    growing_peaks : numpy.ndarray
        Successive growing error peaks at the end of each window [1].
    last_peak : numpy.ndarray
        Last error peak of each window [rad] (0: no turning point).
    motor_energy : float
        ``integral |T_m * gear_ratio * dphi/dt| dt`` over the run [J].
    coil_energy : float
        ``integral R * I^2 dt`` over the run [J].
    rms_error : float
        RMS of the tracking error ``phi_ref - phi`` over the run [rad].
    """

    event_kinds: tuple[str, ...]
    event_starts: np.ndarray
    event_moves: np.ndarray
    overshoot: np.ndarray
    settling: np.ndarray
    closest: np.ndarray
    band: np.ndarray
    growing_peaks: np.ndarray
    last_peak: np.ndarray
    motor_energy: float
    coil_energy: float
    rms_error: float

    @classmethod
    def from_kernel(cls, traj: Trajectory, ev_out: np.ndarray, scal: np.ndarray) -> ArmMetrics:
        """The metrics of one kernel run (its ``ev_out`` rows and ``scal`` entries)."""
        kinds = tuple(e.kind for e in traj.events)
        closest, band = np.array(ev_out[:, K.O_CLOSEST]), np.array(ev_out[:, K.O_BAND])
        is_move = np.array([k == "move" for k in kinds], dtype=bool)
        short = is_move & ~(closest >= -band)
        return cls(
            event_kinds=kinds,
            event_starts=np.array([e.start for e in traj.events]),
            event_moves=np.array([abs(e.target - e.origin) for e in traj.events]),
            overshoot=np.where(short, np.nan, ev_out[:, K.O_OS]),
            settling=np.array(ev_out[:, K.O_SETTLE]),
            closest=closest,
            band=band,
            growing_peaks=np.array(ev_out[:, K.O_NGROW]).astype(int),
            last_peak=np.array(ev_out[:, K.O_PEAK]),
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
    def moves(self) -> np.ndarray:
        """Indices of the moves."""
        return np.flatnonzero(np.array(self.event_kinds) == "move")

    @property
    def event_reached(self) -> np.ndarray:
        """Per event: the move's closest approach came within the band (pulses: True)."""
        return np.array([k != "move" or bool(c >= -b) for k, c, b in
                         zip(self.event_kinds, self.closest, self.band, strict=True)], dtype=bool)

    @property
    def event_growing(self) -> np.ndarray:
        """Per event: the window ends in a growing oscillation (see the class notes)."""
        return (self.growing_peaks >= GROWING_PEAKS) & (self.last_peak > self.band)

    @property
    def reached(self) -> bool:
        """Whether every move reached its target (within the band)."""
        return bool(np.all(self.event_reached[self.moves]))

    @property
    def growing_oscillation(self) -> bool:
        """Whether any event's window ends in a growing oscillation."""
        return bool(np.any(self.event_growing))

    @property
    def reach_fraction(self) -> float:
        """How far the worst move got, as a fraction of the move [1] (1: the target; NaN: no move)."""
        m = self.moves
        m = m[self.event_moves[m] > 0.0]
        if not m.size:
            return math.nan
        return float(np.min(1.0 + self.closest[m] / self.event_moves[m]))

    @property
    def shortfall_rad(self) -> float:
        """How far short of its target the worst move's closest approach stayed [rad] (0: crossed it)."""
        m = self.moves
        return float(np.max(np.maximum(-self.closest[m], 0.0))) if m.size else math.nan

    @property
    def overshoot_rad(self) -> float:
        """Average overshoot over the primary events [rad]; NaN unless every move was reached."""
        if not self.reached:
            return math.nan
        return float(np.mean(self.overshoot[self.primary]))

    @property
    def overshoot_deg(self) -> float:
        """Average overshoot over the primary events [deg]; NaN unless every move was reached."""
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

    def scalars(self) -> dict[str, float | bool]:
        """The scenario's metrics as one flat mapping (NaN where undefined).

        The one place the scenario figures are computed: records, sweeps and
        ensembles (one call per sample) all read them from here.  Keys:
        ``overshoot_deg`` [deg], ``reached``, ``reach_fraction`` [1],
        ``shortfall_deg`` [deg], ``settling_s`` [s], ``settled``,
        ``growing_oscillation``, ``energy_j``, ``coil_energy_j`` [J],
        ``rms_error_deg`` [deg].
        """
        return {
            "overshoot_deg": self.overshoot_deg,
            "reached": self.reached,
            "reach_fraction": self.reach_fraction,
            "shortfall_deg": self.shortfall_rad * DEG_PER_RAD,
            "settling_s": self.settling_s,
            "settled": self.settled,
            "growing_oscillation": self.growing_oscillation,
            "energy_j": self.motor_energy,
            "coil_energy_j": self.coil_energy,
            "rms_error_deg": self.rms_error * DEG_PER_RAD,
        }

    def events(self) -> list[dict[str, Any]]:
        """One JSON-safe record per event (overshoot null when not reached)."""
        out = []
        for k, e in enumerate(self.event_kinds):
            rec: dict[str, Any] = {"kind": e, "start_s": float(self.event_starts[k]),
                                   "overshoot_deg": _json_float(self.overshoot[k] * DEG_PER_RAD),
                                   "settling_s": _json_float(self.settling[k])}
            if e == "move":
                move = self.event_moves[k]
                rec["reached"] = bool(self.event_reached[k])
                rec["reach_fraction"] = _json_float(1.0 + self.closest[k] / move) if move > 0 else None
                rec["shortfall_deg"] = float(max(-self.closest[k], 0.0) * DEG_PER_RAD)
            rec["growing_oscillation"] = bool(self.event_growing[k])
            out.append(rec)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary: :meth:`scalars` (None where undefined) and :meth:`events`."""
        return {**json_safe(self.scalars()), "events": self.events()}

    def describe(self) -> list[str]:
        """Plain-text notes on what the figures cannot say: moves not reached, growing oscillations."""
        notes = []
        if not self.reached:
            n = int(np.count_nonzero(~self.event_reached[self.moves]))
            worst = f" (worst of {n} moves not reached)" if n > 1 else ""
            notes.append(f"not reached: closest approach {self.reach_fraction:.3f} of the move, "
                         f"{self.shortfall_rad * DEG_PER_RAD:.3f} deg short of the target{worst}")
        for k in np.flatnonzero(self.event_growing):
            notes.append(f"growing oscillation after the {self.event_kinds[k]} at {self.event_starts[k]:g} s "
                         f"({self.growing_peaks[k]} successive growing error peaks, last "
                         f"{self.last_peak[k] * DEG_PER_RAD:.3g} deg)")
        return notes


@dataclass(frozen=True)
class ArmResponse(FrozenData):
    """Time response of the arm (SI arrays, one value per recorded sample; read-only).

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
        """Text: scenario, mode and the metrics ("not reached", "not settled" where they are
        undefined), then any note of :meth:`ArmMetrics.describe`."""
        m = self.metrics
        over = f"{m.overshoot_deg:.4g} deg" if m.reached else "not reached"
        settle = f"{m.settling_s:.4g} s" if m.settled else "not settled"
        line = (f"{self.scenario} {self.mode}: overshoot {over}, settling {settle}, "
                f"motor energy {m.motor_energy:.4g} J ({self.message})")
        return "\n".join([line, *(f"  {n}" for n in m.describe())])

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
