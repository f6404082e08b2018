"""The hyperbolic-tangent model of an MR damper (Kwok et al. 2006)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .base import HysteresisModel, ParameterSpec, scale_warning


class HyperbolicTangent(HysteresisModel):
    r"""Hyperbolic-tangent hysteresis model.

    Parameters
    ----------
    c : float
        Viscous coefficient [N*m*s/rad] (linear: [N*s/m]).
    k : float
        Stiffness [N*m/rad] (linear: [N/m]).
    alpha : float
        Scale of the hysteretic part [N*m] (linear: [N]).
    beta : float
        Velocity scale of the tanh [s/rad] (linear: [s/m]).
    delta : float
        Hysteretic offset inside the tanh [1].
    f0 : float
        Offset torque [N*m] (linear: [N]).

    Notes
    -----
    N.M. Kwok, Q.P. Ha, T.H. Nguyen, J. Li, B. Samali, "A novel hysteretic model for
    magnetorheological fluid dampers and parameter identification using particle
    swarm optimization", Sensors and Actuators A 132(2):441-451, 2006 (the DOI was
    not checked here):

    .. math::

        F = c\dot x + k x + \alpha z + f_0, \qquad
        z = \tanh(\beta\dot x + \delta\,\mathrm{sgn}(x))

    The model is memoryless in (x, v): the hysteresis comes from ``sgn(x)``, which
    shifts the tanh by ``delta`` between positive and negative displacement
    (``sgn(0) = 0``).  mrid uses the form above as it is commonly reproduced; the
    primary text could not be consulted in this session.
    """

    name: ClassVar[str] = "tanh"
    equations: ClassVar[str] = "Kwok et al.: F = c*v + k*x + alpha*z + f0, z = tanh(beta*v + delta*sgn(x))"
    parameters: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("k", "N*m/rad", 0.0, -1e9, 1e9, 1.0, False, "stiffness"),
        ParameterSpec("alpha", "N*m", 1.0, 0.0, 1e9, 1.0, True, "scale of the hysteretic part"),
        ParameterSpec("beta", "s/rad", 10.0, 0.0, 1e9, 10.0, False, "velocity scale of the tanh"),
        ParameterSpec("delta", "1", 0.5, -100.0, 100.0, 1.0, False, "hysteretic offset in tanh"),
        ParameterSpec("f0", "N*m", 0.0, -1e9, 1e9, 1.0, False, "offset torque"),
    )
    linear: ClassVar[tuple[str, ...]] = ("c", "k", "alpha", "f0")
    step_parameters: ClassVar[tuple[str, ...]] = ("c", "k", "alpha", "beta", "delta", "f0")

    @classmethod
    def step_kernel(cls) -> Any:
        """The memoryless output (:mod:`mrid.models._tanh_kernels`)."""
        from ._tanh_kernels import tanh_step

        return tanh_step
    load_offset: ClassVar[str | None] = "f0"
    displacement_zero: ClassVar[str] = "shape"

    @classmethod
    def fit_diagnostics(cls, values: Any, currents: np.ndarray, scales: Any) -> list[str]:
        """A tanh velocity scale 1/beta above the data's top velocity: z never saturates."""
        with np.errstate(divide="ignore"):
            v_s = 1.0 / np.asarray(values["beta"], dtype=float)
        return scale_warning("velocity scale 1/beta", v_s, scales["top_velocity"], "top velocity",
                             "tanh never saturates, so alpha acts as a second viscous term")

    @staticmethod
    def _z(x: np.ndarray, v: np.ndarray, beta: float, delta: float) -> np.ndarray:
        return np.tanh(beta * v + delta * np.sign(x))

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):  # noqa: ANN001, ANN206
        return p["c"] * v + p["k"] * x + p["alpha"] * cls._z(x, v, p["beta"], p["delta"]) + p["f0"]

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, **nonlinear_params: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset (zeros) and basis ``[v, x, z, 1]`` of ``(c, k, alpha, f0)``.

        Parameters
        ----------
        time, displacement, velocity : array_like
            [s], [rad], [rad/s] as in :meth:`torque`.
        **nonlinear_params : float
            ``beta`` [s/rad] and ``delta`` [1].
        """
        p = cls._design_params(nonlinear_params)
        _, x, v = cls._inputs(time, displacement, velocity)
        z = cls._z(x, v, p["beta"], p["delta"])
        return np.zeros(x.shape[0]), np.column_stack([v, x, z, np.ones_like(x)])
