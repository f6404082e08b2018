"""The motor controller (PID + friction compensation, Eq. 5-7) and the current laws (VD, IVD).

Modes (Section 3.3 of the seed):

- ``"PID"``: the gearbox is not controlled, the coil carries the small current (0 A);
- ``"PID+VD"``: variable damping, the large current (1 A) is applied once the arm
  reaches the target of the current move and held until the next move begins;
- ``"PID+IVD"``: improved variable damping, Eq. 8: the large current while
  ``dphi/dt * (phi - phi_target) > 0`` (the arm leaves the target), the small one
  otherwise (including the boundary ``= 0``, e.g. at rest).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from .. import seed
from ..exceptions import InputError

MODES = ("PID", "PID+VD", "PID+IVD")
_ALIASES = {
    "pid": "PID",
    "vd": "PID+VD",
    "pid+vd": "PID+VD",
    "ivd": "PID+IVD",
    "pid+ivd": "PID+IVD",
}

#: coil resistance assumed when none is given [ohm] (not stated in the seed)
DEFAULT_COIL_RESISTANCE = 10.0


def normalise_mode(mode: str) -> str:
    """``"ivd"`` -> ``"PID+IVD"`` etc.; InputError for an unknown mode."""
    key = str(mode).strip().lower()
    if key in _ALIASES:
        return _ALIASES[key]
    raise InputError(f"unknown controller mode {mode!r} (expected one of {', '.join(MODES)})")


@dataclass(frozen=True)
class Controller:
    """Motor PID with friction compensation and a gearbox current law.

    Parameters
    ----------
    mode : {"PID", "PID+VD", "PID+IVD"}
        Current law (aliases "pid", "vd", "ivd" accepted).
    kp, ki, kd : float
        PID gains (Eq. 6), per unit of the error in ``Conventions.pid_units``
        [N*m/rad, N*m/(rad*s), N*m*s/rad or per deg].  Seed: 3, 1e-4, 1e-4.
    friction_comp_gain : float
        k_f of Eq. 7 [N*m*s/rad or per deg/s, see ``Conventions.fc_units``].  Seed: 0.003.
    friction_comp_limit : float
        |T_fc| limit [N*m].  Seed: 0.2.
    motor_torque_limit : float
        |T_m| limit (symmetric) [N*m].  Seed: 1.91.
    current_small, current_large : float
        Coil currents of small and large damping [A].  Seed: 0 and 1.
    coil_time_constant : float
        First-order lag of the coil current (MR response time) [s]; 0 (default, as in
        the seed) switches instantly.
    coil_resistance : float
        Resistance of the coils, for the coil energy ``R*I^2`` [ohm].  Not given in the
        seed; default 10 ohm.  The coil energy scales linearly with it.
    """

    mode: str = "PID+IVD"
    kp: float = seed.PID_GAINS[0]
    ki: float = seed.PID_GAINS[1]
    kd: float = seed.PID_GAINS[2]
    friction_comp_gain: float = seed.FRICTION_COMP_GAIN
    friction_comp_limit: float = seed.FRICTION_COMP_LIMIT
    motor_torque_limit: float = seed.MOTOR_TORQUE_LIMIT
    current_small: float = 0.0
    current_large: float = 1.0
    coil_time_constant: float = 0.0
    coil_resistance: float = DEFAULT_COIL_RESISTANCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", normalise_mode(self.mode))
        for name in ("friction_comp_limit", "motor_torque_limit"):
            if not getattr(self, name) > 0.0:
                raise InputError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("coil_time_constant", "coil_resistance"):
            if not getattr(self, name) >= 0.0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.current_large < self.current_small:
            raise InputError(
                f"current_large ({self.current_large} A) must be >= current_small "
                f"({self.current_small} A)"
            )

    @property
    def mode_code(self) -> int:
        """0 (PID), 1 (PID+VD) or 2 (PID+IVD), as the kernel expects."""
        return MODES.index(self.mode)

    @property
    def currents(self) -> tuple[float, float]:
        """(small, large) current [A]."""
        return (self.current_small, self.current_large)


CONTROLLER_FIELDS = tuple(f.name for f in fields(Controller))
