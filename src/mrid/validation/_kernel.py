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

from ..models.bouc_wen import step_z

# --- p: scalar parameters of one case -------------------------------------------------
P_DT = 0
P_NSTEPS = 1
P_J = 2
P_GEAR = 3
P_TF = 4
P_KP = 5
P_KI = 6
P_KD = 7
P_KF = 8
P_FC_MAX = 9
P_TM_MAX = 10
P_I_SMALL = 11
P_I_LARGE = 12
P_TAU = 13
P_R = 14
P_MODE = 15  # 0 PID, 1 PID+VD, 2 PID+IVD
P_PID_SCALE = 16  # controller error unit per rad (1 or 180/pi)
P_FC_SCALE = 17  # friction-compensation velocity unit per rad/s
P_GB_SCALE = 18  # gearbox-model displacement unit per rad
P_LITERAL = 19  # 1: Eq. 4 as printed (T_gb*sign(v)), 0: dissipative
P_BAND_FRAC = 20
P_BAND_MODE = 21  # 0: fraction of |target| (of the move size when the target is 0), 1: of the move
P_PHI0 = 22
P_V0 = 23
P_PHI_MAX = 24
P_GRID_I0 = 25
P_GRID_DI = 26
NP = 27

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


@njit(cache=True)
def run_case(p, ev, g, rec, rec_every, ev_out, scal):  # noqa: C901 - one loop, kept together
    """Simulate one case; fill ``rec`` (every ``rec_every`` steps, if > 0), ``ev_out``, ``scal``.

    ``g`` is a (5, n_grid) array of alpha, c, A, beta, gamma on a uniform current grid
    starting at ``p[P_GRID_I0]`` with spacing ``p[P_GRID_DI]``.
    ``ev_out[e] = (overshoot [rad], settling time [s])``; the settling time is NaN when
    the arm is outside the band at the end of the event's window.
    """
    dt = p[P_DT]
    n = int(p[P_NSTEPS])
    J = p[P_J]
    gear = p[P_GEAR]
    tf = p[P_TF]
    kp = p[P_KP] * p[P_PID_SCALE]
    ki = p[P_KI] * p[P_PID_SCALE]
    kd = p[P_KD] * p[P_PID_SCALE]
    kf = p[P_KF] * p[P_FC_SCALE]
    fc_max = p[P_FC_MAX]
    tm_max = p[P_TM_MAX]
    i_small = p[P_I_SMALL]
    i_large = p[P_I_LARGE]
    tau = p[P_TAU]
    lag = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
    res = p[P_R]
    mode = int(p[P_MODE])
    gs = p[P_GB_SCALE]
    literal = p[P_LITERAL] != 0.0
    band_frac = p[P_BAND_FRAC]
    band_mode = int(p[P_BAND_MODE])
    phi_max = p[P_PHI_MAX]
    gi0 = p[P_GRID_I0]
    gdi = p[P_GRID_DI]
    ng = g.shape[1]
    n_ev = ev.shape[0]

    phi = p[P_PHI0]
    v = p[P_V0]
    z = 0.0
    ie = 0.0
    cur = i_small
    e_idx = 0
    mv = 0
    latch = False
    os_max = 0.0
    last_out = -1
    e_mot = 0.0
    e_coil = 0.0
    se2 = 0.0
    status = 0.0
    t_fail = math.nan
    k_done = -1
    for e in range(n_ev):
        ev_out[e, 0] = math.nan
        ev_out[e, 1] = math.nan

    for k in range(n + 1):
        t = k * dt
        # --- events: close the finished one, open the next --------------------------
        while e_idx + 1 < n_ev and k >= ev[e_idx + 1, E_K0]:
            ev_out[e_idx, 0] = os_max
            if last_out < 0:
                ev_out[e_idx, 1] = 0.0
            elif last_out == k - 1:
                ev_out[e_idx, 1] = math.nan
            else:
                ev_out[e_idx, 1] = max((last_out + 1) * dt - ev[e_idx, E_T0], 0.0)
            e_idx += 1
            os_max = 0.0
            last_out = -1
            if ev[e_idx, E_KIND] == MOVE:
                mv = e_idx
                latch = False
        target = ev[mv, E_TARGET]
        dirn = _sign(target - ev[mv, E_FROM])
        # --- reference ---------------------------------------------------------------
        tau_m = t - ev[mv, E_T0]
        if tau_m < ev[mv, E_TMOVE]:
            arg = ev[mv, E_OMEGA] * tau_m + ev[mv, E_PHASE]
            ref = ev[mv, E_CENTER] + ev[mv, E_AMP] * math.sin(arg)
            dref = ev[mv, E_AMP] * ev[mv, E_OMEGA] * math.cos(arg)
        else:
            ref = target
            dref = 0.0
        t_ext = 0.0
        if ev[e_idx, E_KIND] == PULSE and k < ev[e_idx, E_K1]:
            t_ext = ev[e_idx, E_TORQUE]
        # --- controller (Eq. 5-7) ------------------------------------------------------
        err = ref - phi
        t_pid = kp * err + ki * ie + kd * (dref - v)
        t_fc = kf * v
        if t_fc > fc_max:
            t_fc = fc_max
        elif t_fc < -fc_max:
            t_fc = -fc_max
        t_m = t_pid + t_fc
        if t_m > tm_max:
            t_m = tm_max
        elif t_m < -tm_max:
            t_m = -tm_max
        # --- current law (PID: small; VD: large once the target is reached; IVD: Eq. 8)
        dev = phi - target
        if mode == 1:
            if not latch and dev * dirn >= 0.0:
                latch = True
            i_cmd = i_large if latch else i_small
        elif mode == 2:
            i_cmd = i_large if v * dev > 0.0 else i_small
        else:
            i_cmd = i_small
        if tau <= 0.0:
            cur = i_cmd
        # --- gearbox parameters at the coil current (linear on the uniform grid) ------
        if ng == 1:
            j = 0
            w = 0.0
        else:
            x = (cur - gi0) / gdi
            j = int(math.floor(x))
            if j < 0:
                j = 0
            elif j > ng - 2:
                j = ng - 2
            w = x - j
            if w < 0.0:
                w = 0.0
            elif w > 1.0:
                w = 1.0
        if ng == 1:
            alpha = g[0, 0]
            c = g[1, 0]
            a_bw = g[2, 0]
            beta = g[3, 0]
            gamma = g[4, 0]
        else:
            alpha = g[0, j] + w * (g[0, j + 1] - g[0, j])
            c = g[1, j] + w * (g[1, j + 1] - g[1, j])
            a_bw = g[2, j] + w * (g[2, j + 1] - g[2, j])
            beta = g[3, j] + w * (g[3, j + 1] - g[3, j])
            gamma = g[4, j] + w * (g[4, j + 1] - g[4, j])
        t_gb = c * gs * v + alpha * z
        if literal:
            t_gb = t_gb * _sign(v)
        # --- record and metrics at t_k -------------------------------------------------
        if rec_every > 0 and k % rec_every == 0:
            r = k // rec_every
            rec[r, R_T] = t
            rec[r, R_PHI] = phi
            rec[r, R_V] = v
            rec[r, R_TM] = t_m
            rec[r, R_I] = cur
            rec[r, R_TGB] = t_gb
            rec[r, R_REF] = ref
            rec[r, R_TEXT] = t_ext
            rec[r, R_Z] = z
        if ev[e_idx, E_KIND] == MOVE:
            os = dev * dirn
        else:
            os = abs(dev)
        if os > os_max:
            os_max = os
        ref_t = ev[mv, E_REF_TARGET]
        band = band_frac * (ref_t if (band_mode == 0 and ref_t > 0.0) else ev[mv, E_REF_MOVE])
        if abs(dev) > band:
            last_out = k
        se2 += err * err
        k_done = k
        if k == n:
            break
        # --- integrate (Eq. 4) ---------------------------------------------------------
        force = gear * t_m - t_gb + t_ext
        pv = v + dt * force / J
        thr = dt * tf / J
        if abs(pv) <= thr:
            v_new = 0.0
        else:
            v_new = pv - _sign(pv) * thr
        phi_new = phi + dt * v_new
        z = step_z(z, gs * (phi_new - phi), a_bw, beta, gamma)
        e_mot += abs(t_m * gear * v_new) * dt
        e_coil += res * cur * cur * dt
        ie += err * dt
        v = v_new
        phi = phi_new
        if tau > 0.0:
            cur += (i_cmd - cur) * lag
        if not (math.isfinite(phi) and math.isfinite(v) and math.isfinite(z)) or abs(phi) > phi_max:
            status = 1.0
            t_fail = (k + 1) * dt
            break

    if status == 0.0:
        ev_out[e_idx, 0] = os_max
        if last_out < 0:
            ev_out[e_idx, 1] = 0.0
        elif last_out == k_done:
            ev_out[e_idx, 1] = math.nan
        else:
            ev_out[e_idx, 1] = max((last_out + 1) * dt - ev[e_idx, E_T0], 0.0)
    scal[S_EMOTOR] = e_mot
    scal[S_ECOIL] = e_coil
    scal[S_RMS] = math.sqrt(se2 / (k_done + 1))
    scal[S_STATUS] = status
    scal[S_TFAIL] = t_fail
    scal[S_NSTEPS] = k_done


@njit(cache=True, parallel=True)
def run_batch(P, ev, G, ev_out, scal):
    """Run ``P.shape[0]`` cases in parallel (no traces recorded).

    ``P`` (n_cases, NP), ``G`` (n_cases, 5, n_grid), ``ev_out`` (n_cases, n_ev, 2),
    ``scal`` (n_cases, NS).
    """
    n_cases = P.shape[0]
    for i in prange(n_cases):
        rec = np.empty((0, NREC))
        run_case(P[i], ev, G[i], rec, 0, ev_out[i], scal[i])
