"""The Dahl model of an MR damper (viscous + stiffness + Dahl friction)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ._sensitivities import dahl_sensitivities
from .base import HysteresisModel, ParameterSpec, scale_warning


class Dahl(HysteresisModel):
    r"""Dahl model for MR dampers.

    Parameters
    ----------
    k : float
        Stiffness [N*m/rad] (linear: [N/m]).
    c : float
        Viscous coefficient [N*m*s/rad] (linear: [N*s/m]).
    f_d : float
        Dahl (Coulomb-like) friction torque [N*m] (linear: [N]).
    f0 : float
        Offset torque [N*m] (linear: [N]).
    sigma : float
        Rate of the Dahl variable per unit displacement [1/rad] (linear: [1/m]).

    Notes
    -----
    P.R. Dahl's friction model (1968/1976) as adapted to MR dampers by Zhou, Qu and
    co-workers (e.g. Q. Zhou, S.R.K. Nielsen, W.L. Qu, "Semi-active control of
    three-dimensional vibrations of an inclined sag cable with magnetorheological
    dampers", J. Sound Vib. 296:1-22, 2006; bibliographic details not checked here):

    .. math::

        F = k x + c\dot x + f_d z + f_0, \qquad \dot z = \sigma(\dot x - |\dot x| z)

    z is dimensionless and bounded by 1 in magnitude when it starts there.  It
    depends only on the displacement path: along a step of sign s,
    ``d(s z)/dxi = sigma (1 - s z)``, which is solved exactly between samples
    (:mod:`mrid.models._dahl_kernels`).  ``sigma`` here is per unit displacement,
    as in Zhou & Qu (some authors write ``sigma*|v|`` with sigma in [1/m] too).
    """

    name: ClassVar[str] = "dahl"
    equations: ClassVar[str] = "Dahl: F = k*x + c*v + f_d*z + f0, dz/dt = sigma*(v - |v|*z)"
    parameters: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("k", "N*m/rad", 0.0, -1e9, 1e9, 1.0, False, "stiffness"),
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("f_d", "N*m", 1.0, 0.0, 1e9, 1.0, True, "Dahl friction torque"),
        ParameterSpec("f0", "N*m", 0.0, -1e9, 1e9, 1.0, False, "offset torque"),
        ParameterSpec("sigma", "1/rad", 100.0, 1e-9, 1e12, 100.0, False,
                      "rate of the Dahl variable per unit displacement"),
    )
    linear: ClassVar[tuple[str, ...]] = ("k", "c", "f_d", "f0")
    load_offset: ClassVar[str | None] = "f0"
    displacement_zero: ClassVar[str] = "load"
    state_names: ClassVar[tuple[str, ...]] = ("z",)
    step_parameters: ClassVar[tuple[str, ...]] = ("k", "c", "f_d", "f0", "sigma")

    @classmethod
    def step_kernel(cls) -> Any:
        """The exact exponential step of z (:mod:`mrid.models._dahl_kernels`)."""
        from ._dahl_kernels import dahl_step

        return dahl_step

    @classmethod
    def state_rates(cls, params: Any, state: Any, displacement: float, velocity: float) -> np.ndarray:
        """dz/dt = sigma (v - |v| z) [1/s]."""
        v = float(velocity)
        return np.array([params["sigma"] * (v - abs(v) * float(state[0]))])

    @classmethod
    def fit_diagnostics(cls, values: Any, currents: np.ndarray, scales: Any) -> list[str]:
        """A Dahl displacement scale 1/sigma above the data's amplitude: z never saturates."""
        return scale_warning("displacement scale 1/sigma", 1.0 / np.asarray(values["sigma"], dtype=float),
                             scales["amplitude"], "amplitude", "z never saturates, so f_d acts as a stiffness")

    @staticmethod
    def _zpath(x: np.ndarray, sigma: float, z0: float) -> np.ndarray:
        from ._dahl_kernels import dahl_z_path_into  # numba, imported on first use

        out = np.empty_like(x)
        dahl_z_path_into(out, x, sigma, z0)
        return out

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):  # noqa: ANN001, ANN206
        z = cls._zpath(x, p["sigma"], float(state0[0]))
        z *= p["f_d"]
        z += p["k"] * x + p["c"] * v + p["f0"]
        return z

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, *, state0: Any = None,
        **nonlinear_params: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset (zeros) and basis ``[x, v, z, 1]`` of ``(k, c, f_d, f0)``.

        Parameters
        ----------
        time, displacement, velocity : array_like
            [s], [rad], [rad/s] as in :meth:`torque`.
        state0 : sequence of one float, optional
            Initial z [1].
        **nonlinear_params : float
            ``sigma`` [1/rad].
        """
        p = cls._design_params(nonlinear_params)
        _, x, v = cls._inputs(time, displacement, velocity)
        z = cls._zpath(x, p["sigma"], float(cls._state0(state0)[0]))
        return np.zeros(x.shape[0]), np.column_stack([x, v, z, np.ones_like(x)])

    @classmethod
    def design_sensitivities(cls, time: Any, displacement: Any, velocity: Any, wrt: Any, *,
                             state0: Any = None, **nonlinear_params: float) -> tuple[np.ndarray, ...]:
        """:meth:`design` and its exact derivative with respect to ``sigma`` [1/rad]
        (:mod:`mrid.models._sensitivities`)."""
        p = cls._design_params(nonlinear_params)
        _, x, v = cls._inputs(time, displacement, velocity)
        return dahl_sensitivities(x, v, float(cls._state0(state0)[0]), p, tuple(wrt))
