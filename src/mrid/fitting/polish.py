"""The last search of a fit, on every sample: Gauss-Newton steps that reuse the Jacobian.

A fit's multi-start searches run on a sketch (decimated records, :mod:`mrid.fitting.fit`);
their best point is already in the full data's basin, a few per mille of the cost above
its optimum.  A trust-region search restarted there (scipy's ``least_squares``) pays a
Jacobian (a tangent run over every sample), an SVD of it and often rejected trial
steps at every iteration, because its trust radius starts from scratch.  Near an
optimum the Gauss-Newton model is good, so this polish:

* factors the (column-scaled) Jacobian once, ``J = Q R``, and takes chord steps with it:
  each one costs one residual and ``Q^T r`` (no new Jacobian) while the actual cost
  decrease keeps to at least :data:`CHORD_RATIO` of the decrease the model predicted
  and the predicted decrease at least halves from step to step;
* computes a fresh Jacobian when a chord step falls short, and damps a step that does
  not lower the cost at a fresh Jacobian (Levenberg-Marquardt);
* stops with a **certificate**: at a fresh Jacobian, the Gauss-Newton step (bounds
  respected) predicts a relative decrease of the cost below ``ftol`` (the test
  ``least_squares`` applies to the decrease it achieved).  Near the optimum the
  predicted decrease is about the distance in cost to it, so the point is the full
  data's optimum to that tolerance.  A model evaluated at a looser tolerance for the
  searches (Spencer's integrator) has a cost and a Jacobian that are noisy at about
  1e-8 of the cost; there a fresh step that predicts less than ``noise_rtol`` and does
  not deliver it certifies the point as well (the noise floor).

Bounds: coordinates on a bound whose gradient pushes outwards are held; a step that
would cross a bound is clipped to it.  The polish gives up (the caller then runs the
trust-region search from the best point found) when neither a fresh Jacobian nor
damping (:data:`MAX_DAMPINGS`) lowers the cost, or when steps at fresh Jacobians
twice achieve less than :data:`POOR_RATIO` of the predicted decrease (an ill-determined
direction, where the Gauss-Newton model is poor).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

_log = logging.getLogger("mrid.fit")

#: a chord step (old Jacobian) is kept while its actual decrease is at least this share
#: of the predicted one; below, the next step gets a fresh Jacobian
CHORD_RATIO = 0.5
#: a step at a fresh Jacobian whose decrease is below this share of the predicted one is
#: poor; after MAX_POOR of them the polish hands over to the trust-region search (the
#: Gauss-Newton model is not good there: an ill-determined direction, a large residual)
POOR_RATIO = 0.1
MAX_POOR = 2
#: Levenberg-Marquardt dampings tried (1e-4 ... 1e2 of the unit column norms) when the
#: Gauss-Newton step at a fresh Jacobian does not lower the cost, before the polish gives up
FIRST_DAMPING = 1e-4
MAX_DAMPINGS = 7


@dataclass
class PolishResult:
    """Where the polish ended and what it cost."""

    u: np.ndarray
    cost: float
    certified: bool
    message: str
    n_residuals: int
    n_jacobians: int


def _step(q: np.ndarray, rr: np.ndarray, scale: np.ndarray, free: np.ndarray, r: np.ndarray,
          damping: float = 0.0):
    """Gauss-Newton (``damping`` 0) or Levenberg-Marquardt step from the factored free columns
    ``J[:, free]/scale = Q R``: (step, predicted decrease of the cost)."""
    qtr = q.T @ r
    k = rr.shape[1]
    if damping > 0.0:  # min |R d + Q^T r|^2 + damping |d|^2 (unit columns: one damping for all)
        a, b = np.vstack([rr, math.sqrt(damping) * np.eye(k)]), np.concatenate([-qtr, np.zeros(k)])
    else:
        a, b = rr, -qtr
    sol, *_ = np.linalg.lstsq(a, b, rcond=1e-13)  # small (free x free): rank-safe
    step = np.zeros(free.size)
    step[free] = sol / scale
    fit = rr @ sol + qtr
    return step, float(qtr @ qtr - fit @ fit)


def gauss_newton_polish(residual: Callable[[np.ndarray], np.ndarray],
                        jacobian: Callable[[np.ndarray], np.ndarray], u0: np.ndarray,
                        lower: np.ndarray, upper: np.ndarray, ftol: float = 1e-10,
                        noise_rtol: float = 0.0,
                        max_jacobians: int = 30, max_residuals: int = 200) -> PolishResult:
    """Minimise ``||residual(u)||^2`` from ``u0`` near an optimum, within ``[lower, upper]``.

    Parameters
    ----------
    residual, jacobian : callable
        ``u -> r`` [n] and ``u -> dr/du`` [n, len(u)].
    u0 : numpy.ndarray
        Start, a point of the optimum's basin (clipped into the bounds).
    lower, upper : numpy.ndarray
        Bounds of u (may be infinite).
    ftol : float
        Certificate: a Gauss-Newton step at a fresh Jacobian predicts a relative
        decrease of the cost below this [1].
    noise_rtol : float
        The evaluation's noise [1, relative to the cost]: a fresh Gauss-Newton step that
        predicts less than this and fails to deliver it also certifies the point.
    max_jacobians, max_residuals : int
        Budgets; when one runs out the result is not certified.
    """
    u = np.clip(np.asarray(u0, dtype=float), lower, upper)
    r = residual(u)
    cost = float(r @ r)
    n_res, n_jac = 1, 0
    factors = None  # (Q, R, column scale, free coordinates) of the Jacobian in use
    fresh, poor, last = False, 0, math.inf
    while n_jac <= max_jacobians and n_res < max_residuals:
        if factors is None:
            jac = jacobian(u)
            n_jac += 1
            fresh = True
            if not np.all(np.isfinite(jac)):
                return PolishResult(u, cost, False, "the Jacobian is not finite", n_res, n_jac)
            grad = jac.T @ r  # descent is -grad
            free = ~(((u <= lower) & (grad > 0.0)) | ((u >= upper) & (grad < 0.0)))
            cols = jac[:, free]
            scale = np.sqrt(np.einsum("ij,ij->j", cols, cols))
            scale[scale == 0.0] = 1.0
            q, rr = np.linalg.qr(cols / scale)
            factors = (q, rr, scale, free)
            last = math.inf
        step, predicted = _step(*factors, r)
        _log.debug("polish: cost %.15g, predicted decrease %.2e (%s Jacobian)", cost, predicted / cost,
                   "fresh" if fresh else "old")
        if predicted <= ftol * cost:
            if not fresh:  # converged by the old Jacobian's model: certify with a fresh one
                factors = None
                continue
            return PolishResult(u, cost, True, f"certified: the Gauss-Newton step predicts a relative "
                                f"decrease of {max(predicted, 0.0) / cost:.1e}", n_res, n_jac)
        accepted, gn_predicted = False, predicted
        for attempt in range(MAX_DAMPINGS + 1 if fresh else 1):
            if attempt:  # the Gauss-Newton step failed at a fresh Jacobian: Levenberg-Marquardt
                step, predicted = _step(*factors, r, damping=FIRST_DAMPING * 10.0 ** (attempt - 1))
            trial = np.clip(u + step, lower, upper)
            r_new = residual(trial)
            n_res += 1
            cost_new = float(r_new @ r_new)
            if np.isfinite(cost_new) and cost_new < cost:
                gain = cost - cost_new
                # keep the Jacobian while its full step delivers and convergence is not slowing
                keep_chord = attempt == 0 and gain >= CHORD_RATIO * predicted and predicted <= 0.5 * last
                last = predicted
                u, r, cost, accepted = trial, r_new, cost_new, True
                break
        if fresh and (not accepted or attempt > 0 or gain < POOR_RATIO * gn_predicted):
            if gn_predicted <= noise_rtol * cost:  # nothing left above the evaluation's noise
                return PolishResult(u, cost, True, f"certified to the noise floor: the Gauss-Newton step "
                                    f"predicts a relative decrease of {gn_predicted / cost:.1e} (at most "
                                    f"{noise_rtol:g}) and does not deliver it", n_res, n_jac)
            poor += 1  # the Gauss-Newton step fails even at a fresh Jacobian
        if not accepted:
            if fresh:
                return PolishResult(u, cost, False, "no Gauss-Newton step lowers the cost", n_res, n_jac)
            factors = None  # the old Jacobian misled: refresh it here
            continue
        if poor >= MAX_POOR:
            return PolishResult(u, cost, False, "Gauss-Newton steps make little progress", n_res, n_jac)
        fresh = False
        if not keep_chord:
            factors = None
    return PolishResult(u, cost, False, "budget exhausted", n_res, n_jac)
