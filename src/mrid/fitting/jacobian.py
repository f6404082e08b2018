"""The exact Jacobian of the variable-projection residual, from the models' sensitivities.

The residual of :class:`~mrid.fitting.problem.VarProProblem` is, stacked over records
and restricted to the samples after the burn-in,

    r(theta) = W (y - o(theta) - Phi(theta) lambda(theta)),   lambda = Phi_w^+ W (y - o),

with ``Phi_w = W Phi`` the weighted design (linear parameters shared across records or
per current, so ``Phi`` is block-sparse).  Its derivative with respect to one
nonlinear value theta_s is the full Golub-Pereyra form (Golub & Pereyra, SIAM J.
Numer. Anal. 10 (1973) 413, doi:10.1137/0710036)

    dr/dtheta_s = -P_perp a_s - (Phi_w^+)^T (W dPhi/dtheta_s)^T r,
    a_s = W (do/dtheta_s + dPhi/dtheta_s lambda),   P_perp = I - Phi_w Phi_w^+ .

mrid uses the full form, not Kaufman's approximation (which drops the second term):
the second term is what makes the Jacobian exact at a non-zero residual (the real
damper's NRMSE is 4 %), it costs one m-vector per column here (m = a few linear
parameters), and an exact Jacobian keeps the trust-region search's convergence test
and the covariance lmfit derives from ``J^T J`` consistent with the residual.
Linear parameters held at a bound by the bounded solve are treated as constants.

Structure: each record is simulated once, with tangents only for the nonlinear values
that can change it (the shared ones and those of its own current); records run on a
thread pool (the tangent kernels release the GIL).  ``design_sensitivities`` is the
model's hook (contract in :mod:`mrid.models._sensitivities`); a model without it, or a
case it does not cover, is differentiated record by record by central differences.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import cache, partial

import numpy as np

from ..exceptions import InputError

#: relative step of the central differences for models without sensitivities and for
#: the search-coordinate map (smooth closed forms: error ~ step^2)
FD_STEP = 1e-6


#: total samples from which records are evaluated on the thread pool (below, the pool's
#: overhead, ~0.1 ms per call, is more than the work)
PARALLEL_MIN_SAMPLES = 20_000
#: the same for tangent runs, which cost microseconds per sample (Spencer: about 3 us per
#: sample and Jacobian): a sketch of 17 000 samples (100 Hz tests cut to 4 cycles) ran
#: serially under PARALLEL_MIN_SAMPLES, its wall time equal to its CPU time
PARALLEL_MIN_TANGENT_SAMPLES = 2_000

_POOL: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    global _POOL
    _POOL = None  # a forked child has no threads: it makes its own pool


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


#: threads of the record pool; None: one per core this process may run on, at most 8
_THREADS: list[int | None] = [None]


def set_record_threads(n: int | None) -> None:
    """Threads the fits of this process evaluate records on (None: one per usable core, at most 8).

    A Dask worker runs one task at a time next to other workers on the same cores, so
    :mod:`mrid.batch` sets 1: more threads there only oversubscribe the cores.
    """
    if n is not None and n < 1:
        raise InputError(f"record threads must be at least 1, got {n}")
    _THREADS[0] = n


@cache
def _cores() -> int:
    """Cores this process may run on (its CPU affinity; cached: reading it costs ~40 us)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _workers() -> int:
    return _THREADS[0] if _THREADS[0] is not None else max(1, min(_cores(), 8))


def map_records(fn: Callable, records, threads: int | None = None,
                min_samples: int = PARALLEL_MIN_SAMPLES) -> list:
    """``[fn(r) for r in records]``, on a persistent thread pool when it pays.

    The model kernels are compiled ``nogil=True``, so records run in parallel; the
    order of the results, and each result, is the same as the serial loop's.
    """
    global _POOL
    threads = _workers() if threads is None else threads
    if threads <= 1 or len(records) < 2 or sum(r.time.size for r in records) < min_samples:
        return [fn(r) for r in records]
    if _POOL is None or _POOL._max_workers != threads:
        _POOL = ThreadPoolExecutor(threads, thread_name_prefix="mrid-records")
    return list(_POOL.map(fn, records))


class ProjectedJacobian:
    """Callable ``u -> d residual / d u`` for a problem and its search coordinates."""

    def __init__(self, problem, coords, threads: int | None = None):
        self.problem = problem
        self.coords = coords
        layout = problem.layout
        self.model = layout.model_class
        self.slot_index = {s: k for k, s in enumerate(problem.theta_slots)}
        self.linear_names = list(self.model.linear)
        self.keep = [self.linear_names.index(n) for n in layout.linear]
        self.threads = _workers() if threads is None else threads
        self.n_evaluations = 0

    # -- one record --------------------------------------------------------------------
    def _record(self, r, theta):
        """(offset, basis, d_offset, d_basis, slots) of one record, kept columns only."""
        layout = self.problem.layout
        nl = layout.nonlinear_for_group(theta, r.group)
        nl_only = {k: v for k, v in nl.items() if k not in self.linear_names}
        wrt = tuple(layout.nonlinear)
        slots = [self.slot_index[(n, None) if n in layout.shared else (n, r.group)] for n in wrt]
        hook = self.model.design_sensitivities
        try:
            if hook is None:
                raise NotImplementedError
            offset, basis, d_off, d_bas = hook(r.time, r.displacement, r.velocity, wrt, **nl_only,
                                                   **self.problem.design_options)
        except NotImplementedError:
            offset, basis, d_off, d_bas = self._central(r, nl_only, wrt)
        offset, basis, d_off, d_bas = r.smooth(np.array(offset, dtype=float),
                                               np.asarray(basis, dtype=float).reshape(r.time.size, -1),
                                               np.asarray(d_off, dtype=float), np.asarray(d_bas, dtype=float))
        for j, n in enumerate(self.linear_names):  # fixed linear parameters move into the offset
            if n in layout.fixed:
                offset += basis[:, j] * layout.fixed[n]
                d_off = d_off + d_bas[:, j, :] * layout.fixed[n]
        basis, d_bas = basis[:, self.keep], d_bas[:, self.keep, :]
        if layout.record_zeros:  # the record's load zero: a column of ones, which no parameter moves
            basis = self.problem.with_zero(basis)
            d_bas = np.concatenate([d_bas, np.zeros((d_bas.shape[0], 1, d_bas.shape[2]))], axis=1)
        return offset, basis, d_off, d_bas, slots

    def _central(self, r, nl, wrt):
        """Design derivatives by central differences (models without sensitivities)."""
        design = partial(self.model.design, **self.problem.design_options)
        offset, basis = design(r.time, r.displacement, r.velocity, **nl)
        basis = np.asarray(basis, dtype=float).reshape(r.time.size, -1)
        d_off = np.zeros((r.time.size, len(wrt)))
        d_bas = np.zeros((*basis.shape, len(wrt)))
        for j, n in enumerate(wrt):
            h = FD_STEP * max(abs(nl[n]), float(self.problem.layout.specs[n].scale) or 1.0)
            op, bp = design(r.time, r.displacement, r.velocity, **{**nl, n: nl[n] + h})
            om, bm = design(r.time, r.displacement, r.velocity, **{**nl, n: nl[n] - h})
            d_off[:, j] = (np.asarray(op) - np.asarray(om)) / (2 * h)
            d_bas[:, :, j] = (np.asarray(bp).reshape(basis.shape) - np.asarray(bm).reshape(basis.shape)) / (2 * h)
        return np.broadcast_to(np.asarray(offset, dtype=float), (r.time.size,)), basis, d_off, d_bas

    def _records(self, theta):
        return map_records(lambda r: self._record(r, theta), self.problem.records, self.threads,
                           PARALLEL_MIN_TANGENT_SAMPLES)

    # -- the projected Jacobian --------------------------------------------------------
    def theta_jacobian(self, theta) -> np.ndarray | None:
        """d residual / d theta [n_residuals, n_theta]; None where the model is not finite."""
        problem = self.problem
        parts = self._records(theta)
        designs = [(r, p[0], p[1]) for r, p in zip(problem.records, parts, strict=True)]
        lam, _ = problem.solve(theta, designs=designs)
        if lam is None or not all(np.isfinite(p[2]).all() and np.isfinite(p[3]).all() for p in parts):
            return None
        res = problem.residual_from(lam, [(o, b) for _, o, b in designs])
        n_theta, m = len(problem.theta_slots), len(problem.lambda_slots)
        a = np.zeros((problem.n_residuals, n_theta))
        g = np.zeros((m, n_theta))
        phi = np.zeros((problem.n_residuals, m))
        row = 0
        for k, (r, (_, basis, d_off, d_bas, slots)) in enumerate(zip(problem.records, parts, strict=True)):
            f, w, cols = r.used, r.weight, problem.columns[k]
            rows = slice(row, row + r.n_used)
            phi[rows, cols] = w * basis[f]
            a[rows, slots] = w * (d_off[f] + np.einsum("nmk,m->nk", d_bas[f], lam[cols]))
            g[np.ix_(cols, slots)] += w * np.einsum("nmk,n->mk", d_bas[f], res[rows])
            row += r.n_used
        free = ~_at_bounds(lam, problem._lam_lower, problem._lam_upper)
        jac = -a
        if free.any():
            q, rr = np.linalg.qr(phi[:, free])
            jac += q @ (q.T @ a)
            jac -= q @ np.linalg.solve(rr.T, g[free])
        return jac

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """d residual / d u at the search vector u [n_residuals, len(u)]."""
        self.n_evaluations += 1
        theta = self.coords.to_values(u)
        jt = self.theta_jacobian(theta)
        if jt is None:  # the residual is a constant wall there
            return np.zeros((self.problem.n_residuals, len(u)))
        return jt @ coordinate_jacobian(self.coords.to_values, self.problem.theta_slots, u)


def design_derivatives(problem, coords, theta, lam: np.ndarray) -> list[np.ndarray] | None:
    """Per record, d residual / d theta with the linear coefficients held at ``lam``
    [n_used, n_theta], from the model's exact sensitivities; None for a model without
    them or with fewer than EXACT_MIN_PARAMETERS values (finite differences cost as
    little there, and a first run then does not compile the tangent kernel).  (The
    nonlinear columns of the unprojected Jacobian, for the covariance.)"""
    if (problem.layout.model_class.design_sensitivities is None or problem.layout.ties or problem.layout.laws
            or len(problem.theta_slots) < EXACT_MIN_PARAMETERS):
        return None  # the tangents know model parameters, not tied values or law coefficients
    parts = ProjectedJacobian(problem, coords)._records(theta)
    out = []
    for k, (r, (_, _, d_off, d_bas, slots)) in enumerate(zip(problem.records, parts, strict=True)):
        block = np.zeros((r.n_used, len(problem.theta_slots)))
        lam_k = lam[problem.columns[k]]
        block[:, slots] = -r.weight * (d_off[r.used] + np.einsum("nmk,m->nk", d_bas[r.used], lam_k))
        out.append(block)
    return out


def free_value_jacobians(problem, theta, lam: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per record, the model's output and the weighted Jacobian of the residual with respect to
    every free value, the linear coefficients held at ``lam`` (the unprojected Jacobian the
    covariance is made of).

    Returns ``(outputs, blocks)``: ``outputs[k]`` is record k's model output over all its
    samples [N*m or N], as the rig's filter leaves it; ``blocks[k]`` is
    ``d residual / d (theta, lambda)`` over its residual samples, shape
    ``(n_used, n_theta + n_lambda)``, columns in ``problem.theta_slots`` then
    ``problem.lambda_slots`` order [1/unit of each value].  The nonlinear columns come from
    the model's exact sensitivities (central differences of the design for a model without
    them); the linear columns are exact.  Not for fits with ties or laws in current (the
    tangents know model parameters, not law coefficients).
    """
    if problem.layout.ties or problem.layout.laws:
        raise InputError("the free-value Jacobian is not available for fits with ties or laws in current")
    parts = ProjectedJacobian(problem, None)._records(theta)
    p_theta = len(problem.theta_slots)
    width = p_theta + len(problem.lambda_slots)
    outputs, blocks = [], []
    for k, (r, (offset, basis, d_off, d_bas, slots)) in enumerate(zip(problem.records, parts, strict=True)):
        cols = problem.columns[k]
        lam_k = lam[cols]
        outputs.append(offset + basis @ lam_k if lam_k.size else np.array(offset, dtype=float))
        block = np.zeros((r.n_used, width))
        f = r.used
        block[:, slots] = -r.weight * (d_off[f] + np.einsum("nmk,m->nk", d_bas[f], lam_k))
        block[:, p_theta + cols] = -r.weight * basis[f]
        blocks.append(block)
    return outputs, blocks


def _at_bounds(lam: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Linear coefficients the bounded solve left on a bound (held constant)."""
    tol = 1e-12 * np.maximum(np.abs(lam), 1e-300)
    return (np.isfinite(lower) & (lam <= lower + tol)) | (np.isfinite(upper) & (lam >= upper - tol))


def coordinate_jacobian(to_values: Callable, slots, u: np.ndarray) -> np.ndarray:
    """d theta / d u [n_theta, len(u)] of the search-coordinate map, by central differences.

    The map (logs, ratios) is a smooth closed form, so the error is ~FD_STEP^2 relative;
    differencing it keeps this module independent of how coordinates are defined.
    """
    out = np.zeros((len(slots), u.size))
    for i in range(u.size):
        h = FD_STEP * max(1.0, abs(float(u[i])))
        up, um = u.copy(), u.copy()
        up[i] += h
        um[i] -= h
        vp, vm = to_values(up), to_values(um)
        out[:, i] = [(vp[s] - vm[s]) / (2 * h) for s in slots]
    return out


#: search coordinates from which the exact Jacobian pays under ``jac="auto"``: with one or
#: two (the Bouc-Wen pair) finite differences cost one or two residuals, about what the
#: tangent run costs, and skipping it saves compiling the tangent kernel on a first run
EXACT_MIN_PARAMETERS = 3


def projected_jacobian(problem, coords, mode: str = "auto"):
    """The Jacobian to give the trust-region search.

    ``mode`` ``"auto"``: the exact Jacobian (:class:`ProjectedJacobian`) when the model
    has sensitivities and there are at least :data:`EXACT_MIN_PARAMETERS` search
    coordinates, else None (finite differences); ``"exact"``: the exact Jacobian
    whenever the model has sensitivities (per-record central differences of the design
    otherwise); ``"2-point"`` / ``"3-point"``: returned as is, for lmfit/scipy.
    """
    if mode in ("2-point", "3-point", "cs"):
        return mode
    if mode not in ("auto", "exact"):
        raise InputError(f"solver jac must be 'auto', 'exact', '2-point' or '3-point', got {mode!r}")
    if problem.layout.ties or problem.layout.laws:  # the tangents know model parameters, not law coefficients
        return None if mode == "auto" else "2-point"
    has = problem.layout.model_class.design_sensitivities is not None
    if mode == "auto" and (not has or len(coords.names) < EXACT_MIN_PARAMETERS):
        return None
    return ProjectedJacobian(problem, coords)
