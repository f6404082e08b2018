"""Numba kernel of the closed-loop arm: plant (Eq. 4), controllers (Eq. 5-8) and online metrics.

Everything is SI.  One case is one call of :func:`run_case`; :func:`run_batch` runs many
cases in parallel (``prange``) with the same trajectory.  The Python side
(:mod:`mrid.validation.simulate`, :mod:`mrid.validation.batch`) packs the inputs into
the flat arrays described below, so the kernel has one signature and compiles once
(``cache=True``).

Integration (fixed step ``dt``), per step from the state ``(phi, v, z)`` at ``t_k``:

1. reference, controller torques, current law and coil current at ``t_k``;
2. ``F = gear*T_m - T_gb + T_ext`` (``T_gb`` the gearbox torque acting against the arm);
3. velocity with the Coulomb friction ``T_f*sign(v)`` treated implicitly (Moreau's
   time-stepping): ``p = v + dt*F/J``; ``v' = 0`` if ``|p| <= dt*T_f/J`` (stiction: the
   arm stays at rest while the other torques do not exceed ``T_f``), else
   ``v' = p - sign(p)*dt*T_f/J``;
4. ``phi' = phi + dt*v'`` (semi-implicit Euler) and the exact Bouc-Wen step of z over
   ``phi' - phi`` (:func:`mrid.models.bouc_wen.step_z`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..models.kernels import bouc_wen_step_z as step_z

# --- p: scalar parameters of one case, in this order (the one list both sides read) ---
#: (name, meaning) of every entry of ``p``; :meth:`mrid.validation.simulate.Case.parameter_vector`
#: packs by these names, the kernel reads the P_* indices derived from them
P_FIELDS: tuple[tuple[str, str], ...] = (
    ("dt", "time step [s]"),
    ("nsteps", "number of steps"),
    ("inertia", "J [kg*m^2]"),
    ("gear", "gear ratio"),
    ("friction", "Coulomb friction T_f [N*m]"),
    ("kp", "proportional gain"),
    ("ki", "integral gain"),
    ("kd", "derivative gain"),
    ("kf", "friction-compensation gain"),
    ("fc_max", "friction-compensation limit [N*m]"),
    ("tm_max", "motor torque limit [N*m]"),
    ("i_small", "small current [A]"),
    ("i_large", "large current [A]"),
    ("tau", "coil time constant [s]"),
    ("resistance", "coil resistance [ohm]"),
    ("mode", "0 PID, 1 PID+VD, 2 PID+IVD"),
    ("pid_scale", "controller error unit per rad (1 or 180/pi)"),
    ("fc_scale", "friction-compensation velocity unit per rad/s"),
    ("gb_scale", "gearbox-model displacement unit per rad"),
    ("literal", "1: Eq. 4 as printed (T_gb*sign(v)), 0: dissipative"),
    ("band_frac", "settling band, fraction"),
    ("band_mode", "0: of |target| (of the move when the target is 0), 1: of the move"),
    ("phi0", "initial position [rad]"),
    ("v0", "initial velocity [rad/s]"),
    ("phi_max", "divergence threshold [rad]"),
    ("grid_i0", "first current of the gearbox grid [A]"),
    ("grid_di", "spacing of the gearbox grid [A]"),
)
P_INDEX: dict[str, int] = {name: k for k, (name, _) in enumerate(P_FIELDS)}
NP = len(P_FIELDS)
(P_DT, P_NSTEPS, P_J, P_GEAR, P_TF, P_KP, P_KI, P_KD, P_KF, P_FC_MAX, P_TM_MAX, P_I_SMALL, P_I_LARGE,
 P_TAU, P_R, P_MODE, P_PID_SCALE, P_FC_SCALE, P_GB_SCALE, P_LITERAL, P_BAND_FRAC, P_BAND_MODE, P_PHI0,
 P_V0, P_PHI_MAX, P_GRID_I0, P_GRID_DI) = range(NP)

# --- ev: one row per event (a move of the reference or a disturbance pulse) -----------
E_T0 = 0
E_K0 = 1  # first step index of the event
E_KIND = 2  # 0 move, 1 pulse
E_FROM = 3
E_TARGET = 4
E_CENTER = 5  # reference during the move: center + amp*sin(omega*tau + phase)
E_AMP = 6
E_OMEGA = 7
E_PHASE = 8
E_TMOVE = 9  # duration of the moving part [s] (0 for a step)
E_TORQUE = 10  # pulse torque [N*m]
E_K1 = 11  # first step index after the pulse
E_REF_TARGET = 12  # |target| of the move in force
E_REF_MOVE = 13  # |target - from| of the move in force
NE = 14

# --- rec columns, scal entries ---------------------------------------------------------
R_T, R_PHI, R_V, R_TM, R_I, R_TGB, R_REF, R_TEXT, R_Z = range(9)
#: ev_out columns, one row per event: overshoot [rad] (>= 0), settling time [s] (NaN: not
#: settled), closest approach ``max (phi - target)*direction`` [rad] (negative: the arm
#: stopped short; for a pulse the peak deviation), band half-width [rad], consecutive
#: growing error peaks at the window's end, last error-peak amplitude [rad] (0: none)
O_OS, O_SETTLE, O_CLOSEST, O_BAND, O_NGROW, O_PEAK = range(6)
NO = 6
#: an error peak "grows" when it exceeds the previous one by this factor
GROWTH_RATIO = 1.01
NREC = 9
S_EMOTOR, S_ECOIL, S_RMS, S_STATUS, S_TFAIL, S_NSTEPS = range(6)
NS = 6

MOVE = 0.0
PULSE = 1.0


@njit(cache=True, inline="always")
def _sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, inline="always")
def _clip(x: float, limit: float) -> float:
    if x > limit:
        return limit
    if x < -limit:
        return -limit
    return x


@njit(cache=True, inline="always")
def _close_event(ev, ev_out, e, closest, last_out, k_last, dt, band, n_grow, peak):
    """The ev_out row (columns ``O_*``) of event ``e`` ending at step ``k_last``.

    Settled at once when the arm never left the band (0), not settled when it was
    outside at the last step (NaN), else the time after the event's start at which it
    last came back.
    """
    ev_out[e, O_OS] = max(closest, 0.0)
    if last_out < 0:
        ev_out[e, O_SETTLE] = 0.0
    elif last_out == k_last:
        ev_out[e, O_SETTLE] = math.nan
    else:
        ev_out[e, O_SETTLE] = max((last_out + 1) * dt - ev[e, E_T0], 0.0)
    ev_out[e, O_CLOSEST], ev_out[e, O_BAND] = closest, band
    ev_out[e, O_NGROW], ev_out[e, O_PEAK] = n_grow, peak


@njit(cache=True, inline="always")
def _error_peak(v, last_sign, dev, n_grow, peak):
    """(last velocity sign, growing count, last peak): a turning point of phi (the sign of
    v changes, zero velocities skipped) records the error |phi - target| as a peak; the
    count of successive peaks each ``GROWTH_RATIO`` times the previous one goes on or restarts."""
    s = _sign(v)
    if s == 0.0:
        return last_sign, n_grow, peak
    if last_sign != 0.0 and s != last_sign:
        a = abs(dev)
        n_grow = n_grow + 1 if (peak > 0.0 and a > GROWTH_RATIO * peak) else 0
        peak = a
    return s, n_grow, peak


@njit(cache=True, inline="always")
def _reference(ev, mv, t):
    """(reference [rad], its rate [rad/s]) of the move ``mv`` at time t."""
    tau_m = t - ev[mv, E_T0]
    if tau_m < ev[mv, E_TMOVE]:
        arg = ev[mv, E_OMEGA] * tau_m + ev[mv, E_PHASE]
        return ev[mv, E_CENTER] + ev[mv, E_AMP] * math.sin(arg), ev[mv, E_AMP] * ev[mv, E_OMEGA] * math.cos(arg)
    return ev[mv, E_TARGET], 0.0


@njit(cache=True, inline="always")
def _current_command(mode, latch, dev, dirn, v, i_small, i_large):
    """(commanded current [A], VD latch): PID small; VD large once the target is reached; IVD Eq. 8."""
    if mode == 1:
        if not latch and dev * dirn >= 0.0:
            latch = True
        return (i_large if latch else i_small), latch
    if mode == 2:
        return (i_large if v * dev > 0.0 else i_small), latch
    return i_small, latch


@njit(cache=True, inline="always")
def _gearbox_at(g, cur, gi0, gdi):
    """(alpha, c, A, beta, gamma) at coil current ``cur``: linear on the uniform grid, clamped."""
    ng = g.shape[1]
    if ng == 1:
        return g[0, 0], g[1, 0], g[2, 0], g[3, 0], g[4, 0]
    x = (cur - gi0) / gdi
    j = min(max(int(math.floor(x)), 0), ng - 2)
    w = min(max(x - j, 0.0), 1.0)
    return (g[0, j] + w * (g[0, j + 1] - g[0, j]), g[1, j] + w * (g[1, j + 1] - g[1, j]),
            g[2, j] + w * (g[2, j + 1] - g[2, j]), g[3, j] + w * (g[3, j + 1] - g[3, j]),
            g[4, j] + w * (g[4, j + 1] - g[4, j]))


@njit(cache=True, inline="always")
def _arm_velocity(v, force, dt, J, tf):
    """Velocity after one step with the Coulomb friction implicit (Moreau): stiction at rest."""
    pv = v + dt * force / J
    thr = dt * tf / J
    if abs(pv) <= thr:
        return 0.0
    return pv - _sign(pv) * thr


@njit(cache=True)
def run_case(p, ev, g, rec, rec_every, ev_out, scal):
    """Simulate one case; fill ``rec`` (every ``rec_every`` steps, if > 0), ``ev_out``, ``scal``.

    ``g`` is a (5, n_grid) array of alpha, c, A, beta, gamma on a uniform current grid
    starting at ``p[P_GRID_I0]`` with spacing ``p[P_GRID_DI]``.
    ``ev_out[e]`` holds the columns ``O_*`` (overshoot [rad], settling time [s], closest
    approach [rad], band [rad], growing peaks, last peak [rad]); the settling time is NaN
    when the arm is outside the band at the end of the event's window.
    """
    dt = p[P_DT]
    n = int(p[P_NSTEPS])
    kp, ki, kd = p[P_KP] * p[P_PID_SCALE], p[P_KI] * p[P_PID_SCALE], p[P_KD] * p[P_PID_SCALE]
    kf = p[P_KF] * p[P_FC_SCALE]
    tau = p[P_TAU]
    lag = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    mode = int(p[P_MODE])
    gs = p[P_GB_SCALE]
    n_ev = ev.shape[0]
    phi, v, z, ie, cur = p[P_PHI0], p[P_V0], 0.0, 0.0, p[P_I_SMALL]
    e_idx, mv, latch, closest, last_out = 0, 0, False, -math.inf, -1
    band, last_sign, n_grow, peak = 0.0, 0.0, 0, 0.0
    e_mot, e_coil, se2, status, t_fail, k_done = 0.0, 0.0, 0.0, 0.0, math.nan, -1
    ev_out[:, :] = math.nan
    for k in range(n + 1):
        t = k * dt
        while e_idx + 1 < n_ev and k >= ev[e_idx + 1, E_K0]:  # close the finished event, open the next
            _close_event(ev, ev_out, e_idx, closest, last_out, k - 1, dt, band, n_grow, peak)
            e_idx += 1
            closest, last_out, n_grow, peak = -math.inf, -1, 0, 0.0
            if ev[e_idx, E_KIND] == MOVE:
                mv, latch = e_idx, False
        target = ev[mv, E_TARGET]
        dirn = _sign(target - ev[mv, E_FROM])
        ref, dref = _reference(ev, mv, t)
        t_ext = ev[e_idx, E_TORQUE] if ev[e_idx, E_KIND] == PULSE and k < ev[e_idx, E_K1] else 0.0
        # controller (Eq. 5-7), saturated
        err = ref - phi
        t_m = _clip(kp * err + ki * ie + kd * (dref - v) + _clip(kf * v, p[P_FC_MAX]), p[P_TM_MAX])
        dev = phi - target
        i_cmd, latch = _current_command(mode, latch, dev, dirn, v, p[P_I_SMALL], p[P_I_LARGE])
        if tau <= 0.0:
            cur = i_cmd
        alpha, c, a_bw, beta, gamma = _gearbox_at(g, cur, p[P_GRID_I0], p[P_GRID_DI])
        t_gb = c * gs * v + alpha * z
        if p[P_LITERAL] != 0.0:
            t_gb = t_gb * _sign(v)
        if rec_every > 0 and k % rec_every == 0:  # record and metrics at t_k
            r = k // rec_every
            rec[r, R_T], rec[r, R_PHI], rec[r, R_V], rec[r, R_TM], rec[r, R_I] = t, phi, v, t_m, cur
            rec[r, R_TGB], rec[r, R_REF], rec[r, R_TEXT], rec[r, R_Z] = t_gb, ref, t_ext, z
        os = dev * dirn if ev[e_idx, E_KIND] == MOVE else abs(dev)
        if os > closest:
            closest = os
        ref_t = ev[mv, E_REF_TARGET]
        band = p[P_BAND_FRAC] * (ref_t if (int(p[P_BAND_MODE]) == 0 and ref_t > 0.0) else ev[mv, E_REF_MOVE])
        if abs(dev) > band:
            last_out = k
        last_sign, n_grow, peak = _error_peak(v, last_sign, dev, n_grow, peak)
        se2 += err * err
        k_done = k
        if k == n:
            break
        # integrate (Eq. 4): velocity, position, then the exact Bouc-Wen step of z
        v_new = _arm_velocity(v, p[P_GEAR] * t_m - t_gb + t_ext, dt, p[P_J], p[P_TF])
        phi_new = phi + dt * v_new
        z = step_z(z, gs * (phi_new - phi), a_bw, beta, gamma)
        e_mot += abs(t_m * p[P_GEAR] * v_new) * dt
        e_coil += p[P_R] * cur * cur * dt
        ie += err * dt
        v, phi = v_new, phi_new
        if tau > 0.0:
            cur += (i_cmd - cur) * lag
        if not (math.isfinite(phi) and math.isfinite(v) and math.isfinite(z)) or abs(phi) > p[P_PHI_MAX]:
            status, t_fail = 1.0, (k + 1) * dt
            break
    if status == 0.0:
        _close_event(ev, ev_out, e_idx, closest, last_out, k_done, dt, band, n_grow, peak)
    scal[S_EMOTOR], scal[S_ECOIL], scal[S_RMS] = e_mot, e_coil, math.sqrt(se2 / (k_done + 1))
    scal[S_STATUS], scal[S_TFAIL], scal[S_NSTEPS] = status, t_fail, k_done


@njit(cache=True, parallel=True)
def run_batch(P, ev, G, ev_out, scal):
    """Run ``P.shape[0]`` cases in parallel (no traces recorded).

    ``P`` (n_cases, NP), ``G`` (n_cases, 5, n_grid), ``ev_out`` (n_cases, n_ev, NO),
    ``scal`` (n_cases, NS).
    """
    n_cases = P.shape[0]
    for i in prange(n_cases):
        rec = np.empty((0, NREC))
        run_case(P[i], ev, G[i], rec, 0, ev_out[i], scal[i])
