"""The seed paper's published numbers, as data, with the reading mrid chose.

Seed: J. Yang, Y. Zhang, S. Sun, "Development of an innovative magnetorheological
gearbox with variable damping for advanced positioning control", SMART 2023
(ECCOMAS Thematic Conference on Smart Structures and Materials).

Table 1 lists alpha(I) and c(I) at seven currents and, under "Constant
parameters", the row ``4.9999 26882.807 1`` without saying which number is A, beta
or gamma.  mrid's default reading, ``"text-order"``, takes them in the order the
text introduces them after Eq. 3 ("where A, beta and gamma are constant
parameters"): A = 4.9999, beta = 26882.807, gamma = 1.  The alternative
``"swapped"`` reading is A = 1, beta = 26882.807, gamma = 4.9999.  Neither
reproduces the paper's own Section 2.2 figures (see ``docs/conventions.md``); a
dataset synthesised from Table 1 is "a device with Table 1's parameters".

Units (not stated in the seed; mrid's choice): displacement of the output shaft in
rad, so that z has the unit of the displacement (A dimensionless, z = A*phi for
small motions), alpha is in N*m/rad, c in N*m*s/rad and beta, gamma in rad^-2.
The closed-loop ``seed`` preset reads the same numbers with the displacement in
degrees instead (``docs/validation.md``).
"""

from __future__ import annotations

import numpy as np

#: Table 1 currents [A]
TABLE1_CURRENT = np.array([0.0, 0.2, 0.4, 0.5, 0.7, 0.9, 1.0])
#: Table 1 alpha(I), the scaling factor of z [N*m/rad]
TABLE1_ALPHA = np.array([99.9961, 108.0971, 117.1873, 127.2899, 138.3746, 146.5392, 159.468])
#: Table 1 c(I), the viscous coefficient [N*m*s/rad]
TABLE1_C = np.array([0.1028, 0.1139, 0.1252, 0.1362, 0.1981, 0.2531, 0.322])
#: Table 1's unlabelled row of constants, as printed
TABLE1_CONSTANTS_AS_PRINTED = (4.9999, 26882.807, 1.0)

#: the readings of the unlabelled constants: name -> (A, beta, gamma)
TABLE1_READINGS: dict[str, tuple[float, float, float]] = {
    "text-order": (4.9999, 26882.807, 1.0),
    "swapped": (1.0, 26882.807, 4.9999),
}
DEFAULT_READING = "text-order"

#: Section 2.2 characterisation claims (not reproduced by Table 1, see NOTES)
SECTION22_MAX_TORQUE = {0.0: 4.58, 1.0: 9.55}  # [N*m]
SECTION22_CEQ = {0.0: 2.68, 1.0: 5.17}  # [N*m*s/rad]

#: Section 3 arm (Eq. 4-7)
ARM_INERTIA = 0.922  # J [kg*m^2]
GEAR_RATIO = 5.0
SYSTEM_FRICTION = 0.05  # T_f [N*m]
MOTOR_TORQUE_LIMIT = 1.91  # T_m,max [N*m]
PID_GAINS = (3.0, 1e-4, 1e-4)  # kp, ki, kd (error units not stated)
FRICTION_COMP_GAIN = 0.003  # k_f
FRICTION_COMP_LIMIT = 0.2  # T_fc,max [N*m]

#: Table 2 of the seed: scenario -> mode -> (overshoot [deg], settling time [s] or None)
TABLE2: dict[str, dict[str, tuple[float, float | None]]] = {
    "step": {"PID": (4.581, 0.663), "PID+VD": (4.042, 0.595), "PID+IVD": (4.042, 0.565)},
    "pick-and-place": {"PID": (9.53, 1.536), "PID+VD": (7.03, 1.225), "PID+IVD": (7.03, 0.997)},
    "stair": {"PID": (9.64, 1.392), "PID+VD": (7.59, 0.917), "PID+IVD": (7.59, 0.869)},
    "disturbance": {"PID": (2.145, None), "PID+VD": (1.968, None), "PID+IVD": (1.713, None)},
}


def table1_constants(reading: str = DEFAULT_READING) -> tuple[float, float, float]:
    """(A, beta, gamma) of Table 1 under a named reading (``"text-order"`` or ``"swapped"``)."""
    try:
        return TABLE1_READINGS[reading]
    except KeyError:
        from .exceptions import InputError

        raise InputError(
            f"unknown Table 1 reading {reading!r} (expected one of {', '.join(TABLE1_READINGS)})"
        ) from None
