"""Spencer et al.'s (1997) modified Bouc-Wen model of an MR damper."""

from __future__ import annotations

import math
import warnings
from typing import Any, ClassVar

import numpy as np

from ..exceptions import IntegrationWarning, ModelError
from ._sensitivities import spencer_sensitivities
from .base import HysteresisModel, ParameterSpec, SearchTransform
from .bouc_wen import BetaGammaSearch, _check_beta_gamma, bouc_wen_invariants, bouc_wen_shape_warnings

#: relative tolerance of the Rosenbrock integrator (global error about 1e-9 of the peak
#: force against Radau with Spencer's parameters; about 2x faster than 1e-10)
SPENCER_TOL = 1e-9

#: tolerance of the searches of a fit (:attr:`Spencer.search_options`): the integrator's
#: error is then about 1e-6 of the peak force, far below the real damper's residual
#: (4 % NRMSE), and a step costs ~1/6 as many Rosenbrock steps; the polish that ends
#: every fit, and every reported figure, use SPENCER_TOL
SPENCER_SEARCH_TOL = 1e-6

#: Spencer et al. (1997) Table 1 converted to SI: the current-law coefficients
#: (per volt of the filtered command u) and the constant parameters.  Spencer's
#: table is in N/cm, N*s/cm and cm^-2: multiply by 100 for N/m and N*s/m, by 1e4 for
#: m^-2, by 0.01 for m.  (The values are the widely reproduced Table 1; they were not
#: re-checked against the journal's pages when this module was written.)
SPENCER_1997_SI: dict[str, float] = {
    "c0a": 2100.0,  # 21.0 N*s/cm [N*s/m]
    "c0b": 350.0,  # 3.50 N*s/(cm*V) [N*s/(m*V)]
    "k0": 4690.0,  # 46.9 N/cm [N/m]
    "c1a": 28300.0,  # 283 N*s/cm [N*s/m]
    "c1b": 295.0,  # 2.95 N*s/(cm*V) [N*s/(m*V)]
    "k1": 500.0,  # 5.00 N/cm [N/m]
    "x0": 0.143,  # 14.3 cm [m]
    "alpha_a": 14000.0,  # 140 N/cm [N/m]
    "alpha_b": 69500.0,  # 695 N/(cm*V) [N/(m*V)]
    "gamma": 3.63e6,  # 363 cm^-2 [m^-2]
    "beta": 3.63e6,  # 363 cm^-2 [m^-2]
    "A": 301.0,  # [1]
    "n": 2.0,  # [1]
    "eta": 190.0,  # first-order filter of the command voltage [1/s]
}


def spencer_current_law(
    u: float, alpha_a: float, alpha_b: float, c0a: float, c0b: float, c1a: float,
    c1b: float,
) -> dict[str, float]:
    """The current-dependent parameters of Spencer's model at command ``u``.

    Parameters
    ----------
    u : float
        Command (filtered voltage [V] in Spencer et al.; mrid also uses a coil
        current [A], with the ``*_b`` coefficients per ampere).
    alpha_a, alpha_b : float
        ``alpha = alpha_a + alpha_b*u`` [N/m], [N/(m*V)].
    c0a, c0b : float
        ``c0 = c0a + c0b*u`` [N*s/m], [N*s/(m*V)].
    c1a, c1b : float
        ``c1 = c1a + c1b*u`` [N*s/m], [N*s/(m*V)].

    Returns
    -------
    dict
        ``{"alpha": ..., "c0": ..., "c1": ...}`` in [N/m], [N*s/m], [N*s/m].

    Notes
    -----
    Spencer et al. (1997), the linear current laws of the proposed model; the
    command is filtered there by ``du/dt = -eta (u - v)`` (not part of this helper).
    """
    return {"alpha": alpha_a + alpha_b * u, "c0": c0a + c0b * u, "c1": c1a + c1b * u}


def spencer_1997_params(u: float = 0.0) -> dict[str, float]:
    """Parameters of :class:`Spencer` (SI) from Spencer et al.'s Table 1 at command u [V]."""
    t = SPENCER_1997_SI
    p = spencer_current_law(u, t["alpha_a"], t["alpha_b"], t["c0a"], t["c0b"], t["c1a"],
                            t["c1b"])
    p.update({k: t[k] for k in ("k0", "k1", "x0", "A", "beta", "gamma", "n")})
    return p


def _warn_floor(floor_steps: int, t: np.ndarray) -> None:
    """Say that the integrator accepted steps at its step-size floor (it cannot meet tol)."""
    if floor_steps:
        span = f"{t[0]:g}-{t[-1]:g} s" if t.size else "empty"
        warnings.warn(f"Spencer: the integrator accepted {floor_steps} step(s) at its step-size "
                      f"floor on the record spanning {span} (the model is too stiff there for "
                      "the tolerance)", IntegrationWarning, stacklevel=3)


class Spencer(HysteresisModel):
    r"""Modified Bouc-Wen model of Spencer, Dyke, Sain & Carlson (1997).

    Parameters
    ----------
    alpha : float
        Scaling factor of z [N/m] (rotary: [N*m/rad]).
    c0 : float
        Viscous damping at large velocities [N*s/m] (rotary: [N*m*s/rad]).
    c1 : float
        Dashpot producing the roll-off at low velocities [N*s/m] (rotary: [N*m*s/rad]).
    k0 : float
        Stiffness at large velocities [N/m] (rotary: [N*m/rad]).
    k1 : float
        Accumulator stiffness [N/m] (rotary: [N*m/rad]).
    x0 : float
        Initial displacement of the spring k1 [m] (rotary: [rad]).
    A : float
        Bouc-Wen A [1].
    beta, gamma : float
        Bouc-Wen shape parameters, seed/Spencer convention (gamma multiplies the
        absolute velocity) [m^-n] (rotary: [rad^-n]).
    n : float
        Bouc-Wen exponent [1].

    Notes
    -----
    B.F. Spencer Jr., S.J. Dyke, M.K. Sain, J.D. Carlson, "Phenomenological model for
    magnetorheological dampers", J. Eng. Mech. 123(3):230-238, 1997,
    doi:10.1061/(ASCE)0733-9399(1997)123:3(230), the "proposed model" (its
    equations for F, z and y; their numbers were not checked against the journal
    pagination here):

    .. math::

        F = c_1\dot y + k_1(x - x_0)

        \dot z = -\gamma|\dot x - \dot y|z|z|^{n-1} - \beta(\dot x - \dot y)|z|^n
                 + A(\dot x - \dot y)

        \dot y = \frac{1}{c_0 + c_1}\left[\alpha z + c_0\dot x + k_0(x - y)\right]

    Spencer writes the same Bouc-Wen convention as the seed's Eq. 3 (gamma with
    ``|v|``); OpenSees and Wen swap beta and gamma.  Spencer's Table 1 is in N/cm,
    N*s/cm and cm^-2; mrid is SI (:data:`SPENCER_1997_SI`, :func:`spencer_1997_params`;
    current laws :func:`spencer_current_law`).  Because z has the dimension of
    length here, beta and gamma are in m^-2 (n = 2).

    **What varies with current** (the fit's default sharing): ``alpha``, ``c0``, ``c1`` as
    in Spencer et al., and also the shape ``beta``, ``gamma``, which Spencer kept
    constant.  Chosen by cross-validation on the real UTFSM damper: one shape per
    current predicts unseen excitations at 6.3 % RMSE/max|F| against 7.2 % for a
    shared one, and the thesis' unseen 126 mm/s tests at 5.6 % and 6.9 % against 6.3 %
    and 8.3 % (docs/generalisation.md).  ``shared=["k0", "k1", "x0", "A", "beta",
    "gamma", "n"]`` (``--shared k0,k1,x0,A,beta,gamma,n``) is Spencer's own form.

    **Evaluation**: the displacement is linear between samples; (y, z) are
    integrated by an adaptive Rosenbrock method (:mod:`mrid.models._spencer_kernels`,
    tolerance :data:`SPENCER_TOL`).  The output at a sample uses the velocity
    array given (or derived) there.  Default initial state: ``y0 = x[0]``, ``z0 = 0``
    (relaxed spring k0).

    The declared units are the rotary ones, like every mrid model's; Spencer's
    damper is linear (read N for N*m and m for rad, :func:`mrid.tables.concrete_unit`).

    **Linear parameters**: only ``k1`` (``x0`` fixed): offset ``c1*ydot``, basis
    ``[x - x0]``.  ``c1`` also enters ydot, so it is not linear.
    """

    name: ClassVar[str] = "spencer"
    equations: ClassVar[str] = ("Spencer et al. 1997: F = c1*dy/dt + k1*(x - x0), "
                                "dz/dt = -gamma*|u|*z*|z|^(n-1) - beta*u*|z|^n + A*u with u = dx/dt - dy/dt, "
                                "dy/dt = (alpha*z + c0*dx/dt + k0*(x - y)) / (c0 + c1)")
    parameters: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("alpha", "N*m/rad", 14000.0, 0.0, 1e12, 1e4, True, "scaling factor of z"),
        ParameterSpec("c0", "N*m*s/rad", 2100.0, 0.0, 1e12, 1e3, True,
                      "viscous damping at large velocities"),
        ParameterSpec("c1", "N*m*s/rad", 28300.0, 0.0, 1e12, 1e4, True,
                      "dashpot for the low-velocity roll-off"),
        ParameterSpec("k0", "N*m/rad", 4690.0, 0.0, 1e12, 1e3, False,
                      "stiffness at large velocities"),
        ParameterSpec("k1", "N*m/rad", 500.0, 0.0, 1e12, 1e3, False, "accumulator stiffness"),
        ParameterSpec("x0", "rad", 0.143, -1e3, 1e3, 0.1, False,
                      "initial displacement of spring k1"),
        ParameterSpec("A", "1", 301.0, 1e-9, 1e9, 100.0, False, "Bouc-Wen A"),
        # the hysteresis shape per current by default: on the real UTFSM damper it predicts
        # unseen excitations 0.9 points better than one shared shape (docs/generalisation.md)
        ParameterSpec("beta", "rad^-n", 3.63e6, -1e15, 1e15, 1e6, True,
                      "Bouc-Wen beta (coefficient of v|z|^n)"),
        ParameterSpec("gamma", "rad^-n", 3.63e6, 0.0, 1e15, 1e6, True,
                      "Bouc-Wen gamma (coefficient of |v| z|z|^(n-1))"),
        ParameterSpec("n", "1", 2.0, 1.0, 10.0, 1.0, False, "Bouc-Wen exponent"),
    )
    linear: ClassVar[tuple[str, ...]] = ("k1",)
    #: k1*(x - x0) already holds the offset -k1*x0: no f0 is added on top of it
    load_offset: ClassVar[str | None] = "x0"
    displacement_zero: ClassVar[str] = "load"
    state_names: ClassVar[tuple[str, ...]] = ("y", "z")
    step_parameters: ClassVar[tuple[str, ...]] = ("alpha", "c0", "c1", "k0", "k1", "x0", "A", "beta", "gamma",
                                                  "n")
    #: the integrator's last step size [s] and its relative tolerance, after (y, z)
    step_work: ClassVar[int] = 2
    #: Spencer et al. (1997)'s own form for tests with a varying command: alpha, c0 and c1
    #: linear in the (filtered) command, the shape shared.  On the synthetic Spencer damper
    #: (docs/varying_command.md) a law in beta and gamma too adds 4 free values that the
    #: data fix poorly and predicts no better.
    command_laws: ClassVar[tuple[str, ...] | None] = ("alpha", "c0", "c1")

    @classmethod
    def step_kernel(cls) -> Any:
        """One sampling interval of the adaptive Rosenbrock integrator (:func:`~mrid.models.
        _spencer_kernels.spencer_interval`), the step size carried from step to step."""
        from ._spencer_kernels import spencer_step

        return spencer_step

    @classmethod
    def initial_state(cls, displacement: float, state0: Any = None, *, tol: float = SPENCER_TOL) -> np.ndarray:
        """(y, z, step size, tol): y relaxed at ``displacement`` [m] and z = 0 unless ``state0`` is given."""
        y, z = (float(displacement), 0.0) if state0 is None else (float(s) for s in cls._state0(state0))
        return np.array([y, z, 0.0, tol])

    @classmethod
    def state_rates(cls, params: Any, state: Any, displacement: float, velocity: float) -> np.ndarray:
        """Spencer et al. (1997): dy/dt and dz/dt [m/s]."""
        p, (y, z), x, v = params, (float(s) for s in state[:2]), float(displacement), float(velocity)
        ydot = (p["alpha"] * z + p["c0"] * v + p["k0"] * (x - y)) / (p["c0"] + p["c1"])
        r = v - ydot
        zn = abs(z) ** p["n"]
        zdot = p["A"] * r - p["beta"] * r * zn - (p["gamma"] * abs(r) * zn * math.copysign(1.0, z) if z else 0.0)
        return np.array([ydot, zdot])
    #: the Bouc-Wen gauge of z: A = 1 and n = 2 unless freed
    gauge: ClassVar[dict[str, float]] = {"A": 1.0, "n": 2.0}
    search: ClassVar[tuple[SearchTransform, ...]] = (BetaGammaSearch(),)
    invariant_units: ClassVar[dict[str, str]] = {
        "yield_torque": "N*m", "pre_yield_stiffness": "N*m/rad", "shape_ratio": "1"}
    #: the parameters a Bouc-Wen warm start sets
    _WARM: ClassVar[frozenset[str]] = frozenset({"c0", "c1", "alpha", "beta", "gamma"})
    #: the sketch keeps 200 samples per cycle (on the UTFSM damper the cost near the
    #: optimum is within 0.2 % of the full data's; 100 per cycle: 1.6 %, 50: 10 %)
    sketch_samples_per_cycle: ClassVar[int] = 200
    #: the sketch's searches integrate at SPENCER_SEARCH_TOL (~6x fewer Rosenbrock steps)
    search_options: ClassVar[dict[str, Any]] = {"tol": SPENCER_SEARCH_TOL}

    @classmethod
    def invariants_of(cls, params: Any) -> dict[str, np.ndarray]:
        """The Bouc-Wen invariants of z's part (:func:`~mrid.models.bouc_wen.bouc_wen_invariants`)."""
        return bouc_wen_invariants(params)

    @classmethod
    def fit_diagnostics(cls, values: Any, currents: np.ndarray, scales: Any) -> list[str]:
        """The Bouc-Wen unloading-slope check on z (z lives in x - y, so no yield-scale check)."""
        return bouc_wen_shape_warnings(values, currents, scales, yield_scale=False)

    @classmethod
    def warm_start_model(cls, free: set[str]) -> str | None:
        """``"bouc-wen"`` when alpha, c0, c1, beta and gamma are all searched."""
        return "bouc-wen" if cls._WARM <= set(free) else None

    @classmethod
    def warm_starts(cls, seed: Any) -> list[dict[str, Any]]:
        """Start sets from a Bouc-Wen fit of the same loops.

        With c1 >> c0 and k0 = 0, Spencer's model behaves like Bouc-Wen with
        alpha -> alpha and c -> c0 except at the lowest velocities, so the Bouc-Wen
        optimum is a good neighbourhood: c0 from c, c1 = 3, 10 and 30 times c0.
        """
        alpha = np.maximum(np.asarray(seed["alpha"], dtype=float), 1e-12)
        c = np.maximum(np.asarray(seed["c"], dtype=float), 1e-12)
        beta, gamma = float(seed["beta"][0]), float(seed["gamma"][0])
        return [{"alpha": alpha, "c0": c, "c1": f * c, "k0": 0.0, "x0": 0.0, "beta": beta,
                 "gamma": gamma} for f in (3.0, 10.0, 30.0)]

    @classmethod
    def check_admissible(cls, p: dict[str, float]) -> None:
        if "c0" in p and "c1" in p and not p["c0"] + p["c1"] > 0.0:
            raise ModelError("Spencer: parameters 'c0' + 'c1' must be > 0")
        _check_beta_gamma("Spencer", p)

    def torque(
        self, time: Any, displacement: Any, velocity: Any = None, state0: Any = None,
        *, tol: float = SPENCER_TOL,
    ) -> np.ndarray:
        """Force [N] (or torque [N*m]) along a displacement history.

        Parameters
        ----------
        time : array_like
            Sample times, strictly increasing [s].
        displacement : array_like
            Piston displacement [m] (or angle [rad]); linear between samples.
        velocity : array_like, optional
            Velocity used in the output at each sample [m/s]; derived when None.
        state0 : sequence of two floats, optional
            Initial (y [m], z [m]); ``(x[0], 0)`` when None.
        tol : float
            Relative tolerance of the integrator [1]; the global error is a few
            times ``tol`` of the peak force.

        Returns
        -------
        numpy.ndarray
            Force at every sample [N].
        Warns
        -----
        EnvelopeWarning
            For a model from a table with an envelope only: the input leaves it by
            more than 10 % (see :meth:`HysteresisModel.torque`).
        """
        if not 1e-14 <= tol <= 1e-2:
            raise ModelError(f"Spencer.torque: tol must be in [1e-14, 1e-2], got {tol!r}")
        t, x, v = self._inputs(time, displacement, velocity)
        self._check_envelope(x, v)
        return self._run(t, x, v, state0, self._params, self._params["k1"], tol)

    @classmethod
    def _run(cls, t: np.ndarray, x: np.ndarray, v: np.ndarray, state0: Any,
             p: dict[str, float], k1: float, tol: float = SPENCER_TOL) -> np.ndarray:
        if state0 is None:
            y0, z0 = (float(x[0]) if x.shape[0] else 0.0), 0.0
        else:
            y0, z0 = (float(s) for s in cls._state0(state0))
        out = np.empty_like(x)
        if x.shape[0] == 0:
            return out
        from ._spencer_kernels import spencer_path_into  # imported on first use (issue 12)

        state = np.zeros(3)
        spencer_path_into(out, t, x, v, p["alpha"], p["c0"], p["c1"], p["k0"], k1, p["x0"],
                          p["A"], p["beta"], p["gamma"], p["n"], y0, z0, tol, state)
        _warn_floor(int(state[2]), t)
        return out

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):  # noqa: ANN001, ANN206
        return cls._run(t, x, v, state0, p, p["k1"])

    @classmethod
    def design_sensitivities(cls, time: Any, displacement: Any, velocity: Any, wrt: Any, *,
                             state0: Any = None, tol: float = SPENCER_TOL,
                             **nonlinear_params: float) -> tuple[np.ndarray, ...]:
        """:meth:`design` and its exact derivatives with respect to the nonlinear
        parameters named in ``wrt`` (any but k1), see :mod:`mrid.models._sensitivities`."""
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        if state0 is None:
            y0, z0 = (float(x[0]) if x.shape[0] else 0.0), 0.0
        else:
            y0, z0 = (float(s) for s in cls._state0(state0))
        *design, floor = spencer_sensitivities(t, x, v, y0, z0, p, tuple(wrt), tol)
        _warn_floor(floor, t)
        return tuple(design)

    @classmethod
    def design_rows(cls, time: Any, displacement: Any, velocity: Any, rows_state: Any, rows_out: Any,
                    **options: Any) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`design` with per-sample parameters (a varying command): one run of the compiled
        step gives the offset ``c1*ydot``; the basis of ``k1`` is ``x - x0``."""
        from ._stepping import run_rows_into

        t, x, v = cls._inputs(time, displacement, velocity)
        order = cls.step_order()
        n = max(x.shape[0], 1)
        ps, po = np.zeros((n, len(order))), np.zeros((n, len(order)))
        for j, name in enumerate(order):
            if name != "k1":
                ps[:, j] = rows_state[name]
                po[:, j] = rows_out[name]
        out = np.empty_like(x)
        state = cls.initial_state(float(x[0]), options.get("state0"), tol=options.get("tol", SPENCER_TOL))
        run_rows_into(out, cls.step_kernel(), state, ps, po, t, x, v, float(x[0]))
        return out, (x - po[:, order.index("x0")])[:, None]

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, *, state0: Any = None,
        tol: float = SPENCER_TOL, **nonlinear_params: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset ``c1*ydot`` [N] and basis ``[x - x0]`` [m] of the linear parameter ``k1``.

        Parameters
        ----------
        time, displacement, velocity : array_like
            [s], [m], [m/s] as in :meth:`torque`.
        state0 : sequence of two floats, optional
            Initial (y, z) [m].
        tol : float
            Relative tolerance of the integrator [1] (a fit's searches use
            :data:`SPENCER_SEARCH_TOL`, :attr:`search_options`).
        **nonlinear_params : float
            Every parameter but ``k1``.
        """
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        offset = cls._run(t, x, v, state0, p, 0.0, tol)
        basis = (x - p["x0"])[:, None]
        return offset, basis
