"""The Bouc-Wen model exactly as the seed writes it (Eq. 2-3), with gauge and invariants."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..exceptions import IntegrationWarning, ModelError
from ._bouc_wen_runs import GENERAL_N_TOL, PathPlan
from ._bouc_wen_runs import z_path as z_path_runs
from ._bouc_wen_runs import z_paths as z_paths_runs
from ._kernel_state import kernels_cached
from ._sensitivities import bouc_wen_sensitivities
from .base import HysteresisModel, ParameterSpec, SearchTransform, _as_series

__all__ = ["GRID_RATIOS", "RATIO_MAX", "BetaGammaSearch", "BoucWen", "bouc_wen_invariants",
           "bouc_wen_torque_batch", "n2_path"]

# step_z(z, dx, A, beta, gamma) -> z: the exact n = 2 step of z over a displacement
# increment dx (a numba function, callable from other kernels such as the validator's);
# imported on first use, so that a Bouc-Wen fit imports no numba (issue 12)


def __getattr__(name: str):  # noqa: ANN202
    if name == "step_z":
        from ._bouc_wen_kernels import step_z

        return step_z
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: which n = 2 path a whole-path evaluation takes: "auto" (:func:`n2_path`), "numpy", "compiled"
N2_PATH = "auto"
#: samples from which one n = 2 evaluation loads numba and its cached kernel (about
#: 1 s once per process) instead of running in numpy (2 to 4 times the kernel's time)
N2_LOAD_MIN_SAMPLES = 1_000_000
#: samples from which it compiles the kernel when numba's cache holds none (a few
#: seconds once per machine, about what one numpy pass of this length costs)
N2_COMPILE_MIN_SAMPLES = 10_000_000
#: a start grid (``design_many``) or a fit's evaluation of its records (``design_records``)
#: whose numpy time, estimated from samples and monotone runs, reaches this takes the
#: cached kernel [s]: a fit makes dozens of such calls, which pay for loading it once
#: (about 1 s).  100 Hz tests have ten times the runs per sample of 1 kHz tests, and the
#: numpy path steps each run in sequence.  (The quick start's grid: about 0.02 s per
#: record, its evaluations 3 ms: numpy.)
N2_GRID_SECONDS = 0.04
N2_EVALUATION_SECONDS = 0.008
#: the numpy path's cost per sample and per monotone run of one parameter set [s]
#: (measured on the shared 2-core machine; the compiled kernel: about 25 ns per sample)
NUMPY_SECONDS_PER_SAMPLE = 70e-9
NUMPY_SECONDS_PER_RUN = 12e-6
_KERNEL_SOURCE = Path(__file__).with_name("_bouc_wen_kernels.py")


def n2_path(samples: int, torque: bool = True, runs: int = 0, sets: int = 1,
            min_seconds: float | None = None) -> str:
    """``"compiled"`` or ``"numpy"``: the n = 2 path for ``sets`` whole-path evaluations of ``samples``.

    Both are the exact step (they agree to rounding, ``tests/models/test_n2_paths.py``).
    The compiled kernel (about 25 ns per sample) for a long input
    (:data:`N2_LOAD_MIN_SAMPLES`) when numba's cache holds it, and for a very long one
    (:data:`N2_COMPILE_MIN_SAMPLES`) even when it must be compiled; also, when cached,
    for a call whose numpy time (estimated from the samples and the monotone ``runs``)
    reaches ``min_seconds`` (:data:`N2_GRID_SECONDS`, :data:`N2_EVALUATION_SECONDS`).
    numpy otherwise: a short input or a first run on a machine without compiled code
    pays neither numba's import nor a compile (the quick start).  The choice depends on
    the call and numba's cache only, not on what this process ran before, so the same
    fit gives the same result in any process on the machine.  :data:`N2_PATH` forces one.
    """
    if N2_PATH != "auto":
        return N2_PATH
    if samples >= N2_COMPILE_MIN_SAMPLES:
        return "compiled"
    seconds = sets * (samples * NUMPY_SECONDS_PER_SAMPLE + runs * NUMPY_SECONDS_PER_RUN)
    heavy = samples >= N2_LOAD_MIN_SAMPLES or (min_seconds is not None and seconds >= min_seconds)
    names = ("torque_path_into",) if torque else ("z_path_into",)
    if heavy and kernels_cached(_KERNEL_SOURCE, names + ("_advance_unloading",)):
        return "compiled"
    return "numpy"


def _runs(x: np.ndarray) -> int:
    """Monotone runs of a path (reversals + 1), for :func:`n2_path`'s estimate."""
    dx = np.diff(x)
    s = np.sign(dx[dx != 0.0])
    return int(np.count_nonzero(s[1:] != s[:-1])) + 1 if s.size else 0


def _z_compiled(x: np.ndarray, A: float, beta: float, gamma: float, z0: float = 0.0) -> np.ndarray:
    from ._bouc_wen_kernels import z_path_into

    out = np.empty_like(x)
    z_path_into(out, x, A, beta, gamma, z0)
    return out



_INF = math.inf


def _check_beta_gamma(model: str, p: dict[str, float]) -> None:
    """beta + gamma >= 0, else z grows without bound on loading."""
    if "beta" in p and "gamma" in p and p["beta"] + p["gamma"] < 0.0:
        raise ModelError(f"{model}: beta + gamma = {p['beta'] + p['gamma']!r} must be >= 0 "
                         "(z would grow without bound on loading)")


def _offset_and_basis(v: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bouc-Wen's design: zero offset and the basis ``[v, z, 1]`` of ``(c, alpha, f0)``."""
    basis = np.empty((z.shape[0], 3))
    basis[:, 0], basis[:, 1], basis[:, 2] = v, z, 1.0
    # a read-only broadcast zero: a filtered fit (measurement_filter) knows it needs no averaging
    return np.broadcast_to(0.0, (z.shape[0],)), basis


def _design_or_none(cls: type[BoucWen], time: Any, x: np.ndarray, v: np.ndarray, nl: dict) -> Any:
    try:
        return cls.design(time, x, v, **nl)
    except (ModelError, ZeroDivisionError, FloatingPointError):
        return None


#: largest gamma/(beta+gamma) searched (beta down to -0.999 gamma: the UTFSM damper goes there)
RATIO_MAX = 1e3
#: shape ratios gamma/(beta+gamma) of the start grid
#: (1e-4 and 1e-2: loops whose unloading leaves saturation almost flat, slope
#: 2*A*gamma/(beta+gamma), where the seed's own Table 1 device sits at 1.9e-4; from the
#: grid's 0.25 the search crawled there in 106 evaluations, from 1e-4 it takes 35)
GRID_RATIOS = (0.0, 1e-4, 1e-2, 0.25, 0.5, 0.75, 1.0, 2.0, 5.0)


class BetaGammaSearch(SearchTransform):
    """The Bouc-Wen pair (beta, gamma) searched as ``log((beta+gamma) X^2)`` and ``gamma/(beta+gamma)``.

    The first coordinate sets the yield displacement ``(A/(beta+gamma))**(1/n)`` and
    spans decades (yield displacement from 1000 X to X/1e5, X the median amplitude of
    the records); the second sets the loop shape, bounded in [0, 1] when beta >= 0 and
    [0, :data:`RATIO_MAX`] when beta may be negative (gamma >= 0, beta + gamma > 0).
    The start grid tries the yield displacement from 3 X down to X/1000 and the shape
    ratios :data:`GRID_RATIOS`, so no hand-tuned start is needed.
    """

    params = ("beta", "gamma")
    coordinates = ("log_bsum", "gamma_ratio")
    labels = ("beta + gamma", "gamma/(beta + gamma)")
    scales = (1.0, 0.1)

    def bounds(self, specs, x_scale):  # noqa: ANN001, ANN201
        top = min(float(specs["beta"].upper) + float(specs["gamma"].upper), 1e12 / x_scale**2)
        log_bounds = (math.log(1e-6), math.log(top * x_scale**2 * (1 - 1e-12)))
        return [log_bounds, (0.0, 1.0 if float(specs["beta"].lower) >= 0 else RATIO_MAX)]

    def to_values(self, u, x_scale):  # noqa: ANN001, ANN201
        bsum = math.exp(u[0]) / x_scale**2
        return bsum * (1.0 - u[1]), bsum * u[1]

    def from_values(self, values, x_scale):  # noqa: ANN001, ANN201
        bsum = values[0] + values[1]
        # beta + gamma = 0 (a tie gamma = -beta) sits on the region's edge: the ends of both coordinates
        ratio = values[1] / bsum if bsum > 0 else (RATIO_MAX if values[1] > 0 else 0.0)
        return math.log(max(bsum, 1e-300) * x_scale**2), min(max(ratio, 0.0), RATIO_MAX)

    def valid_start(self, values):  # noqa: ANN001, ANN201
        return (1.0, values[1]) if values[0] + values[1] <= 0 else tuple(values)

    def grid(self, bounds):  # noqa: ANN001, ANN201
        ratio_hi = bounds[1][1]
        return [(log_bx2, ratio) for log_bx2 in np.linspace(math.log(0.1), math.log(1e6), 15)
                for ratio in GRID_RATIOS if ratio <= ratio_hi]

    def difference_reference(self, values):  # noqa: ANN001, ANN201
        return 1e-3 * abs(values[0] + values[1])


#: unloading stiffness over the elastic slope above which a Bouc-Wen shape is degenerate
UNLOADING_RATIO_MAX = 10.0


def _where(currents: np.ndarray, mask: np.ndarray, values: np.ndarray) -> str:
    """``"at 0.5, 1 A"`` for the currents flagged, or ``""`` when the value is shared."""
    if np.all(values == values[0]):
        return ""
    return " at " + ", ".join(f"{i:g}" for i in currents[mask]) + " A"


def bouc_wen_shape_warnings(values: Any, currents: np.ndarray, scales: Any, *,
                            yield_scale: bool = True) -> list[str]:
    """Degenerate Bouc-Wen shapes and yield displacements outside the data's range.

    Unloading from saturation (z^n = A/(beta+gamma)) has the slope dz/dx =
    A*2*gamma/(beta+gamma), the elastic slope at z = 0 is A: a ratio 2*gamma/(beta+gamma)
    above :data:`UNLOADING_RATIO_MAX` (beta below -0.8*gamma, beta + gamma near 0
    against gamma) makes z collapse at every reversal.  The yield displacement
    ``(A/(beta+gamma))**(1/n)`` [rad or m] beyond the data's amplitude means z never
    saturates (alpha and beta + gamma trade off); below the displacement step between
    samples it saturates within one sample (a friction element, not a smooth loop).
    """
    b, g, A, n = (np.asarray(values[k], dtype=float) for k in ("beta", "gamma", "A", "n"))
    bsum = b + g
    out = []
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bsum > 0, 2.0 * g / np.where(bsum > 0, bsum, 1.0), np.inf)
        x_y = np.where(bsum > 0, (A / np.where(bsum > 0, bsum, 1.0)) ** (1.0 / n), np.inf)
    bad = ratio > UNLOADING_RATIO_MAX
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        out.append(f"degenerate hysteresis shape{_where(currents, bad, ratio)}: the unloading stiffness is "
                   f"2*gamma/(beta + gamma) = {ratio[k]:.3g} times the elastic slope (beta = "
                   f"{b[k] / g[k]:.3g} gamma, beta + gamma near 0): z collapses at every reversal "
                   "(a tie such as --constrain gamma=beta keeps the shape regular)")
    if not yield_scale:
        return out
    for test, word, what in ((x_y > scales["amplitude"], "above the data's amplitude",
                              "z never saturates, alpha and beta + gamma trade off"),
                             (x_y < scales["step"], "below the displacement step between samples",
                              "z saturates within one sample")):
        if test.any():
            k = int(np.flatnonzero(test)[0])
            out.append(f"yield displacement (A/(beta + gamma))^(1/n) = {x_y[k]:.3g}"
                       f"{_where(currents, test, x_y)} is {word} ({scales['amplitude'][k]:.3g} "
                       f"amplitude, {scales['step'][k]:.3g} step): {what}")
    return out


def bouc_wen_invariants(params: Any) -> dict[str, np.ndarray]:
    """Gauge invariants of the Bouc-Wen hysteretic part, vectorised (any n).

    Parameters
    ----------
    params : mapping
        ``alpha`` [N*m/rad], ``A`` [1], ``beta``, ``gamma`` [rad^-n], ``n`` [1]:
        scalars or arrays of one shape.

    Returns
    -------
    dict
        ``yield_torque`` = ``alpha*(A/(beta+gamma))**(1/n)`` [N*m] (inf when
        beta + gamma = 0); ``pre_yield_stiffness`` = ``alpha*A`` [N*m/rad];
        ``shape_ratio`` = ``gamma/beta`` [1] (negative for the admissible beta < 0;
        inf when beta = 0).
    """
    a, A, b, g = (np.asarray(params[k], dtype=float) for k in ("alpha", "A", "beta", "gamma"))
    n = np.asarray(params.get("n", 2.0), dtype=float)
    bsum = b + g
    with np.errstate(divide="ignore", invalid="ignore"):
        ty = np.where(bsum > 0.0, a * (A / np.where(bsum > 0.0, bsum, 1.0)) ** (1.0 / n), _INF)
        shape = np.where(b != 0.0, g / np.where(b != 0.0, b, 1.0), _INF)
    return {"yield_torque": ty, "pre_yield_stiffness": a * A, "shape_ratio": shape}


def _warn_flagged(flagged: int, n: float, samples: int, stacklevel: int = 4) -> None:
    """IntegrationWarning for samples whose general-n step missed the tolerance."""
    if flagged:
        warnings.warn(f"BoucWen (n = {n:g}): the integrator hit its step-size "
                      f"floor or iteration cap at {flagged} of {samples} samples "
                      "(the result may miss the tolerance)", IntegrationWarning,
                      stacklevel=stacklevel)


class BoucWen(HysteresisModel):
    r"""Bouc-Wen hysteresis, the seed's Eq. 2-3 as printed.

    Parameters
    ----------
    alpha : float
        Scaling factor of the hysteretic variable z [N*m/rad] (linear: [N/m]).
    c : float
        Viscous coefficient [N*m*s/rad] (linear: [N*s/m]).
    A : float
        Slope dz/dx of z at z = 0 [1]; fixes the gauge (default 1, see Notes).
    beta : float
        Coefficient of ``v*|z|**n`` [rad^-n] (linear: [m^-n]).
    gamma : float
        Coefficient of ``|v|*z*|z|**(n-1)`` [rad^-n] (linear: [m^-n]).
    n : float
        Exponent of the transition from pre-yield to post-yield [1]; n = 2 in the seed.
    f0 : float
        Additive load offset [N*m] (linear: [N]): a gas-spring preload or a load-cell
        zero error.  Not in the seed's Eq. 2 (f0 = 0 gives it exactly); fitted by
        default, one value for all currents.

    Notes
    -----
    Torque and hysteretic variable (seed Eq. 2 and Eq. 3, general exponent n):

    .. math::

        T = c\,\dot\varphi + \alpha z + f_0 \qquad (2)

        \dot z = -\gamma|\dot\varphi|\,z|z|^{n-1} - \beta\dot\varphi|z|^n
                 + A\dot\varphi \qquad (3)

    **Convention.** In the seed (as in Spencer et al. 1997) gamma multiplies
    ``|v|`` and beta multiplies ``v``.  Wen's (1976) and OpenSees' ``BoucWen``
    material write ``dz/dx = A - |z|^n (gamma + beta*sign(dx*z))``, i.e. *their*
    beta multiplies ``|v|``: mrid's ``(beta, gamma)`` is OpenSees' ``(gamma, beta)``.
    OpenSees also normalises z (``F = alpha*ko*x + (1-alpha)*ko*z``); mrid's alpha is
    the force per unit z and mrid has no separate elastic term.

    **Evaluation.** z depends only on the displacement path: dividing Eq. 3 by v,
    ``dw/dxi = A - |w|^n (beta + gamma*sign w)`` with ``w = sign(dx)*z`` along a
    step of length ``xi``.  For n = 2 this Riccati equation is stepped exactly
    (:mod:`mrid.models._bouc_wen_kernels`) with the displacement linear between
    samples, so z does not depend on the sampling rate or on the velocity array.
    For other n an adaptive Dormand-Prince integrator in non-stiff variables
    (:mod:`mrid.models._bouc_wen_general`, tolerance :data:`GENERAL_N_TOL`) is used.
    The velocity only enters Eq. 2.  f0 is a constant added to the output (the seed's
    Eq. 2 is the case f0 = 0).

    **Admissible parameters**: A > 0, gamma >= 0, beta + gamma >= 0 (beta may be
    negative: with -gamma <= beta <= gamma this is the classical bounded region of
    Bouc-Wen, written in Wen's naming as -beta_W <= gamma_W <= beta_W), n >= 1;
    beta = gamma = 0 is the linear limit z = z0 + A*x (no saturation).
    (With gamma < 0 and beta - gamma > 0, a reversal from saturation lands beyond
    the unloading branch's unstable fixed point and z diverges.)  The initial state
    must satisfy ``|z0| < (A/(beta - gamma))**(1/n)`` when beta > gamma.

    **Gauge** (Ma et al., "Parameter analysis of the differential model of
    hysteresis", J. Appl. Mech. 71(3):342-349, 2004, doi:10.1115/1.1668082):
    scaling z by s > 0 maps ``(A, beta, gamma, alpha)`` to
    ``(s*A, beta*s**(1-n), gamma*s**(1-n), alpha/s)`` with identical torque (for
    n = 2: ``(s*A, beta/s, gamma/s, alpha/s)``).  mrid fits in the gauge A = 1 and
    compares fits through :meth:`invariants`.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 2.0, 2001)
    >>> x = 0.1 * np.sin(2 * np.pi * t)
    >>> T = BoucWen(alpha=100.0, c=0.1, A=4.9999, beta=26882.807, gamma=1.0).torque(t, x)
    """

    name: ClassVar[str] = "bouc-wen"
    equations: ClassVar[str] = ("seed Eq. 2-3 with a load offset: T = c*v + alpha*z + f0 (f0 = 0 in the seed), "
                                "dz/dt = -gamma*|v|*z*|z|^(n-1) - beta*v*|z|^n + A*v")
    parameters: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("alpha", "N*m/rad", 100.0, 0.0, 1e9, 100.0, True,
                      "scaling factor of the hysteretic variable z (Eq. 2)"),
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True,
                      "viscous coefficient (Eq. 2)"),
        ParameterSpec("A", "1", 1.0, 1e-9, 1e9, 1.0, False,
                      "slope of z at z = 0; the gauge (Eq. 3)"),
        ParameterSpec("beta", "rad^-n", 1e4, -1e15, 1e15, 1e4, False,
                      "coefficient of v*|z|^n (Eq. 3, seed convention); beta + gamma >= 0"),
        ParameterSpec("gamma", "rad^-n", 1e3, 0.0, 1e15, 1e3, False,
                      "coefficient of |v|*z*|z|^(n-1) (Eq. 3, seed convention)"),
        ParameterSpec("n", "1", 2.0, 1.0, 10.0, 1.0, False,
                      "exponent of the pre-/post-yield transition (Eq. 3: n = 2)"),
        ParameterSpec("f0", "N*m", 0.0, -1e9, 1e9, 1.0, False,
                      "additive load offset (preload, sensor zero error); 0 in the seed's Eq. 2"),
    )
    linear: ClassVar[tuple[str, ...]] = ("c", "alpha", "f0")
    load_offset: ClassVar[str | None] = "f0"
    displacement_zero: ClassVar[str] = "none"
    state_names: ClassVar[tuple[str, ...]] = ("z",)
    step_parameters: ClassVar[tuple[str, ...]] = ("alpha", "c", "A", "beta", "gamma", "n", "f0")

    @classmethod
    def step_kernel(cls) -> Any:
        """The exact step of z (:mod:`mrid.models._bouc_wen_step`) and the output c v + alpha z + f0."""
        from ._bouc_wen_step import bouc_wen_step

        return bouc_wen_step

    @classmethod
    def state_rates(cls, params: Any, state: Any, displacement: float, velocity: float) -> np.ndarray:
        """Seed Eq. 3: dz/dt = -gamma |v| z |z|^(n-1) - beta v |z|^n + A v [1/s]."""
        z, v, p = float(state[0]), float(velocity), params
        zn = abs(z) ** p["n"]
        rate = p["A"] * v - p["beta"] * v * zn - (p["gamma"] * abs(v) * zn * math.copysign(1.0, z) if z else 0.0)
        return np.array([rate])
    #: the gauge A = 1 (Ma et al. 2004) and the seed's exponent n = 2, unless freed
    gauge: ClassVar[dict[str, float]] = {"A": 1.0, "n": 2.0}
    search: ClassVar[tuple[SearchTransform, ...]] = (BetaGammaSearch(),)
    invariant_units: ClassVar[dict[str, str]] = {
        "yield_torque": "N*m", "pre_yield_stiffness": "N*m/rad", "shape_ratio": "1"}

    @classmethod
    def invariants_of(cls, params: Any) -> dict[str, np.ndarray]:
        """:func:`bouc_wen_invariants` of the values (arrays over currents) [SI]."""
        return bouc_wen_invariants(params)

    @classmethod
    def fit_diagnostics(cls, values: Any, currents: np.ndarray, scales: Any) -> list[str]:
        """:func:`bouc_wen_shape_warnings`: unloading slope and yield displacement."""
        return bouc_wen_shape_warnings(values, currents, scales)

    # -- evaluation ----------------------------------------------------------------
    def torque(
        self, time: Any, displacement: Any, velocity: Any = None, state0: Any = None,
        *, z0: float | None = None,
    ) -> np.ndarray:
        """Torque [N*m] of Eq. 2 along a displacement history.

        Parameters
        ----------
        time : array_like
            Sample times, strictly increasing [s].
        displacement : array_like
            Shaft angle [rad] (or displacement [m]); linear between samples.
        velocity : array_like, optional
            Angular velocity [rad/s] (or [m/s]) used in Eq. 2; when None it is
            :func:`~mrid.models.base.velocity_from_displacement`.
        state0 : sequence of one float, optional
            Initial z [rad]; same as ``z0``.
        z0 : float, optional
            Initial hysteretic variable [rad]; 0 when not given.

        Returns
        -------
        numpy.ndarray
            Torque at every sample [N*m] (or force [N]).
        Warns
        -----
        EnvelopeWarning
            For a model from a table with an envelope only: the input leaves it by
            more than 10 % (see :meth:`HysteresisModel.torque`).
        """
        if z0 is not None:
            if state0 is not None:
                raise ModelError("BoucWen.torque: give z0 or state0, not both")
            state0 = (z0,)
        return super().torque(time, displacement, velocity, state0)

    def z(self, displacement: Any, z0: float = 0.0) -> np.ndarray:
        """The hysteretic variable z [rad] at every sample of a displacement path [rad]."""
        x = _as_series("displacement", displacement)
        return self._path(x, x, 0.0, 0.0, float(z0), self._params, torque=False)

    @classmethod
    def check_admissible(cls, p: dict[str, float]) -> None:
        _check_beta_gamma(cls.__name__, p)

    @classmethod
    def _check_z0(cls, z0: float, p: dict[str, float]) -> None:
        if not np.isfinite(z0):
            raise ModelError(f"BoucWen: initial z0 must be finite, got {z0!r}")
        b_u = p["beta"] - p["gamma"]
        if b_u > 0.0 and abs(z0) >= (p["A"] / b_u) ** (1.0 / p["n"]):
            raise ModelError(
                f"BoucWen: initial z0 = {z0!r} is at or beyond the unstable fixed point "
                f"(A/(beta - gamma))^(1/n) = {(p['A'] / b_u) ** (1.0 / p['n'])!r}; z would diverge"
            )

    @classmethod
    def _path(cls, x: np.ndarray, v: np.ndarray, alpha: float, c: float, z0: float,
              p: dict[str, float], *, torque: bool) -> np.ndarray:
        cls._check_z0(z0, p)
        if p["n"] == 2.0:
            # numpy, run by run, unless the compiled kernel is ready or worth loading
            # (n2_path); the stepped kernel also where a run would start beyond the
            # unstable fixed point (with gamma >= 0 only by rounding)
            if n2_path(x.shape[0], torque) == "numpy":
                z = z_path_runs(x, p["A"], p["beta"], p["gamma"], z0)
                if z is not None:
                    return c * v + alpha * z if torque else z
            from ._bouc_wen_kernels import torque_path_into, z_path_into

            out = np.empty_like(x)
            if torque:
                torque_path_into(out, x, v, alpha, c, p["A"], p["beta"], p["gamma"], z0)
            else:
                z_path_into(out, x, p["A"], p["beta"], p["gamma"], z0)
        else:
            out = np.empty_like(x)
            from ._bouc_wen_general import torque_path_general_into  # first use only

            flagged = torque_path_general_into(out, x, v, alpha, c, p["A"], p["beta"],
                                               p["gamma"], p["n"], z0, GENERAL_N_TOL, torque)
            _warn_flagged(flagged, p["n"], x.shape[0])
        return out

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):  # noqa: ANN001, ANN206
        out = cls._path(x, v, p["alpha"], p["c"], float(state0[0]), p, torque=True)
        if p["f0"] != 0.0:
            out += p["f0"]
        return out

    @classmethod
    def design(
        cls, time: Any, displacement: Any, velocity: Any = None, *, state0: Any = None,
        **nonlinear_params: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Offset (zeros) and basis ``[v, z, 1]`` of the linear parameters ``(c, alpha, f0)``.

        Parameters
        ----------
        time, displacement, velocity : array_like
            As in :meth:`torque` [s], [rad], [rad/s].
        state0 : sequence of one float, optional
            Initial z [rad].
        **nonlinear_params : float
            ``A``, ``beta``, ``gamma``, ``n``; missing ones take their defaults.

        Returns
        -------
        offset : numpy.ndarray
            Zeros, shape (N,) [N*m].
        basis : numpy.ndarray
            Shape (N, 3): velocity [rad/s], z [rad] and ones [1], so that
            ``torque = basis @ [c, alpha, f0]``.
        """
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        s0 = cls._state0(state0)
        return _offset_and_basis(v, cls._path(x, v, 0.0, 0.0, float(s0[0]), p, torque=False))

    @classmethod
    def designs_records_together(cls, params: Any) -> bool:
        return float(params.get("n", 2.0)) == 2.0  # general n: numba kernels, on threads

    @classmethod
    def design_records(cls, records: Any, params: Any, cache: dict | None = None,
                       **options: Any) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`design` for several records; those with the same n = 2 parameters (a fit's
        shared shape) in one vectorised pass (:class:`mrid.models._bouc_wen_runs.PathPlan`,
        kept in ``cache`` with the validated inputs, for the next call on the same records)."""
        if options:
            return super().design_records(records, params, cache, **options)
        out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(records)
        groups: dict[tuple, list[int]] = {}
        for k, nl in enumerate(params):
            try:
                p = cls._design_params(nl)
            except ModelError:
                continue  # inadmissible: None
            key = (p["A"], p["beta"], p["gamma"]) if p["n"] == 2.0 else None
            groups.setdefault(key, []).append(k)
        cache = {} if cache is None else cache
        for key, members in groups.items():
            if tuple(members) not in cache:
                inputs = [cls._inputs(*records[k]) for k in members]
                cache[tuple(members)] = (inputs, PathPlan([x for _, x, _ in inputs]))
            inputs, plan = cache[tuple(members)]
            if key is not None and n2_path(plan.n, False, plan.n_runs, min_seconds=N2_EVALUATION_SECONDS) == "compiled":
                paths = [_z_compiled(x, *key) for _, x, _ in inputs]
            else:
                paths = None if key is None else plan.z(*key, 0.0)
            for k, (t, x, v), z in zip(members, inputs, paths or [None] * len(members), strict=True):
                if z is None:  # general n, or a run beyond the unstable fixed point
                    out[k] = _design_or_none(cls, t, x, v, params[k])
                    continue
                out[k] = _offset_and_basis(v, z)
        return out

    @classmethod
    def design_many(cls, time: Any, displacement: Any, velocity: Any, points: Any,
                    **options: Any) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`design` at many parameter sets, the n = 2 paths in one vectorised pass
        (:func:`mrid.models._bouc_wen_runs.z_paths`); as the base class otherwise."""
        if options:
            return super().design_many(time, displacement, velocity, points, **options)
        _, x, v = cls._inputs(time, displacement, velocity)
        out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(points)
        batch = []
        for j, nl in enumerate(points):
            try:
                p = cls._design_params(nl)
            except ModelError:
                continue  # inadmissible: None
            if p["n"] == 2.0:
                batch.append((j, p))
            else:
                out[j] = _design_or_none(cls, time, x, v, nl)
        if batch and n2_path(x.shape[0], False, _runs(x), len(batch), N2_GRID_SECONDS) == "compiled":
            Z = [_z_compiled(x, p["A"], p["beta"], p["gamma"]) for _, p in batch]
        elif batch:
            Z = z_paths_runs(x, *(np.array([p[k] for _, p in batch]) for k in ("A", "beta", "gamma")))
        for (j, p), z in zip(batch, Z if batch else [], strict=True):
            if not np.isfinite(z).all():  # a run beyond the unstable fixed point
                out[j] = _design_or_none(cls, time, x, v, p)
                continue
            out[j] = _offset_and_basis(v, z)
        return out

    @classmethod
    def design_sensitivities(cls, time: Any, displacement: Any, velocity: Any, wrt: Any, *,
                             state0: Any = None, **nonlinear_params: float) -> tuple[np.ndarray, ...]:
        """:meth:`design` and its exact derivatives with respect to the nonlinear
        parameters named in ``wrt`` (A, beta, gamma, n), see
        :mod:`mrid.models._sensitivities`.

        Warns
        -----
        IntegrationWarning
            As :meth:`design`, when a general-n step hit the integrator's step-size
            floor or iteration cap.
        """
        p = cls._design_params(nonlinear_params)
        _, x, v = cls._inputs(time, displacement, velocity)
        z0 = float(cls._state0(state0)[0])
        cls._check_z0(z0, p)
        *design, flagged = bouc_wen_sensitivities(x, v, z0, p, tuple(wrt), GENERAL_N_TOL)
        _warn_flagged(flagged, p["n"], x.shape[0], stacklevel=3)
        return tuple(design)

    # -- gauge and invariants ------------------------------------------------------
    def to_gauge(self, A: float = 1.0) -> BoucWen:
        """The same torque in the gauge with the given A [1].

        ``z -> s*z`` with ``s = A_new/A`` maps ``(A, beta, gamma, alpha)`` to
        ``(s*A, beta*s**(1-n), gamma*s**(1-n), alpha/s)``.
        """
        p = self._params
        if not A > 0.0:
            raise ModelError(f"BoucWen.to_gauge: parameter 'A' must be > 0, got {A!r}")
        s = A / p["A"]
        k = s ** (1.0 - p["n"])
        return self.with_params(A=A, beta=p["beta"] * k, gamma=p["gamma"] * k,
                                alpha=p["alpha"] / s)  # type: ignore[return-value]

    def invariants(self) -> dict[str, float]:
        """Gauge-invariant quantities of the model.

        Returns
        -------
        dict
            ``yield_torque``: ``alpha*(A/(beta+gamma))**(1/n)``, the saturation torque
            of the hysteretic part [N*m] (``alpha*sqrt(A/(beta+gamma))`` for n = 2; inf
            when beta = gamma = 0);
            ``pre_yield_stiffness``: ``alpha*A``, the slope dT/dx at z = 0 [N*m/rad];
            ``shape_ratio``: ``gamma/beta`` [1] (negative for beta < 0, inf when
            beta = 0); ``c`` [N*m*s/rad] and ``n`` [1], unchanged by the gauge.
        """
        p = self._params
        inv = {k: float(v) for k, v in bouc_wen_invariants(p).items()}
        return {**inv, "c": p["c"], "n": p["n"]}


def bouc_wen_torque_batch(
    displacement: Any, velocity: Any, params: Any, z0: Any = None
) -> np.ndarray:
    """Eq. 2 torque (n = 2, exact step) for several parameter sets in one call.

    Parameters
    ----------
    displacement : array_like
        Shape (N,) for one record shared by all sets, or (K, N) for one record per
        set [rad].
    velocity : array_like
        Same shape as ``displacement`` [rad/s].
    params : array_like
        Shape (K, 5), columns ``(alpha, c, A, beta, gamma)`` in
        [N*m/rad, N*m*s/rad, 1, rad^-2, rad^-2].
    z0 : array_like, optional
        Shape (K,), initial z per set [rad]; zeros when None.

    Returns
    -------
    numpy.ndarray
        Shape (K, N), torque [N*m].

    Notes
    -----
    The seed's Eq. 2 exactly: no load offset (``f0 = 0``; add a constant after the
    call for a fitted ``f0``).  Parallel over the parameter sets (numba ``prange``);
    each set costs the same as :meth:`BoucWen.torque`.  Parameter sets are validated like
    ``BoucWen(**row)``.
    """
    P = np.ascontiguousarray(params, dtype=float)
    if P.ndim != 2 or P.shape[1] != 5:
        raise ModelError(f"params must have shape (K, 5), got {P.shape}")
    x = np.ascontiguousarray(displacement, dtype=float)
    v = np.ascontiguousarray(velocity, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if v.ndim == 1:
        v = v[None, :]
    if x.ndim != 2 or x.shape != v.shape or x.shape[0] not in (1, P.shape[0]):
        raise ModelError(
            f"displacement {x.shape} and velocity {v.shape} must both be (N,) or (K, N) "
            f"with K = {P.shape[0]}"
        )
    if not (np.isfinite(x).all() and np.isfinite(v).all()):
        raise ModelError("displacement and velocity must be finite")
    Z0 = np.zeros(P.shape[0]) if z0 is None else np.ascontiguousarray(z0, dtype=float)
    if Z0.shape != (P.shape[0],):
        raise ModelError(f"z0 must have shape ({P.shape[0]},), got {Z0.shape}")
    names = ("alpha", "c", "A", "beta", "gamma")
    for k in range(P.shape[0]):
        p = BoucWen._validated(dict(zip(names, P[k], strict=True)))
        BoucWen._check_z0(float(Z0[k]), p)
    from ._bouc_wen_kernels import torque_batch_into

    out = np.empty((P.shape[0], x.shape[1]))
    torque_batch_into(out, x, v, P, Z0)
    return out
