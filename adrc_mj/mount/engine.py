"""The mount's closed loop, compiled once for a batch of N simulations (N = 1 included).

Every front-end runs this engine: :class:`adrc_mj.mount.plant.Mount` (N = 1), the replay and Table 3
(:func:`adrc_mj.mount.replay.replay_many`), the sweeps, the gymnasium env and its native vector env.

Each simulation owns an ``MjData``. A physics substep is the classical RK4 step of MuJoCo's own RK4 integrator,
taken by the engine so that the LuGre friction and the disturbance act at each of its four stages: per stage the
engine writes them into ``qfrc_applied`` and the (lagged) motor torque into ``ctrl`` and calls MuJoCo's C
``mj_forward`` directly from compiled code (numba, through the symbol in the wheel's ``libmujoco``). The stiff
bristles take the same four stages by Cox and Matthews' exponential RK4 (their rate at the step's start, or at the
end Euler predicts, whichever is larger, integrated exactly; the rest explicitly), so that the whole step is
fourth order where the motion is smooth and bounded where the bristle is stiff (``a h >> 1``). The friction held at
the step's midpoint over MuJoCo's own RK4, the scheme before this one, was second order and set the physics step:
1.2 % off at 1 ms in a Table 3 cell (docs/mount.md, "The physics step"). Every hinge is a scalar, so ``qpos``
integrates as ``qvel`` does. Per control period it reads the encoder, runs each simulation's own observer
``x+ = Ad x + Bd [y, u]`` and eq. (3), and accumulates Table 3's costs; full traces are kept only when asked for.
Each simulation runs on its own ``MjData`` and on one thread at a time, so a batch gives every simulation bit for
bit what it gets alone, on any number of threads.

Threads: every job, ``run``'s chunk of :data:`CHUNK` periods of whole runs, ``step``'s one period (what the vector
env calls, about 0.17 ms for 64 simulations) and a batched policy's step, is shared between the caller's thread and
the process's worker pool (:mod:`adrc_mj.mount.pool`, :data:`POOL`), each thread a share of the simulations or
controllers. numba's own parallel threads (OpenMP) are not used: they took longer to wake than a short job saved,
and GNU OpenMP aborts a forked child that uses them ("fork() called from a process already using GNU OpenMP").

Why not ``mujoco.batch``: LuGre must act between the stages, so a batch driven from Python pays a ``Batch.step``
call per substep (3.7-8 us at N = 1, measured, above a bare ``mj_step``) plus the numpy work; the engine's RK4 step
from the compiled loop costs 0.75-0.9x a bare Python ``mj_step`` loop per simulation-step at N = 1 and about 0.45x
at N = 64 on two threads (``scripts/bench_mount.py`` measures both, beside ``mujoco.batch`` as the floor).

MuJoCo's warnings are errors here: a simulation whose warning counters rise (MuJoCo then resets its state) stops
with status ``FAILED`` and the warning's text, instead of running on from a reset state (:mod:`adrc_mj.mount.capi`
keeps MuJoCo's own printer quiet and calls ``mj_forward`` and MuJoCo's checks (``mj_checkPos``, ``mj_checkVel``,
``mj_checkAcc``, as ``mj_step`` does) from compiled code).

The state is one row per simulation in a few float64 arrays with named columns (:mod:`adrc_mj.mount.layout`);
the per-simulation code reads like the paper's loop.
"""
from __future__ import annotations

import contextlib
import functools
import math
import threading
import warnings

import mujoco
import numba
import numpy as np

from adrc_mj.core.friction import lugre_update
from adrc_mj.core.jit import jit
from adrc_mj.core.metrics import ARCSEC
from adrc_mj.core.nonlinear import hold_step
from adrc_mj.core.validation import check_budget
from adrc_mj.mount import pool
from adrc_mj.mount.capi import (A_ACT, A_ACT_DOT, A_CTRL, A_DATA, A_MODEL, A_QACC, A_QFRC, A_QPOS, A_QVEL, NA, NWARN,
                                addresses, f64,
                                mj_checkAcc, mj_checkPos, mj_checkVel, mj_forward, void, warnings_raised)
from adrc_mj.mount.layout import *  # noqa: F403 - the loop reads the rows by their column names (P_*, S_*, C_*, I_*)
from adrc_mj.mount.mjcf import _compiled, apply_params, model_for, validate_model

__all__ = ["OK", "DIVERGED", "FAILED", "MountEngine", "ControllerRows", "SimulationFailed", "CHUNK", "SIGNALS"]


class SimulationFailed(RuntimeError):
    """MuJoCo warned (a bad position, velocity or acceleration) and reset a simulation: its run is void."""


#: control periods per compiled call: the noise refill, Ctrl-C and the warning checks happen between calls
CHUNK = 1000

_lugre_model = jit(lugre_update)


@jit
def sky_error2(e, e_el, q_el):
    """The squared on-sky error of azimuth error ``e`` and elevation error ``e_el`` at zenith distance ``q_el``
    (rad^2): ``(dAz cos El)^2 + dEl^2``, and cos(elevation) = sin(zenith distance)."""
    return (e * math.sin(q_el)) ** 2 + e_el * e_el


@jit
def sky_error_now(S, i):
    """Simulation ``i``'s on-sky error at the end of its last period (rad), of the motors' true errors."""
    return math.sqrt(sky_error2(S[i, S_E], S[i, S_E_EL], S[i, S_QD_EL] - S[i, S_E_EL]))


@jit
def _quantise(q, quantum):
    return math.floor(q / quantum + 0.5) * quantum


@jit
def _measure(P, i, q, noise):
    """Encoder: sub-divisional error, noise, rounding to the quantum."""
    if P[i, P_ENC_SA] != 0.0:
        q = q + P[i, P_ENC_SA] * math.sin(P[i, P_ENC_SK] * q)
    return _quantise(q + noise, P[i, P_ENC_Q])


@jit
def _lag_segment(lag, v, dt, tau_i):
    """The current loop ``tau' = (v - tau) / tau_i`` over ``dt`` with ``v`` held, exactly: ``(tau+, integral)``
    (``tau_i = 0``: the torque follows the command at once)."""
    if dt <= 0.0:
        return lag, 0.0
    if tau_i <= 0.0:
        return v, v * dt
    e = math.expm1(-dt / tau_i)  # exp(-dt / tau_i) - 1, exact where dt / tau_i is far below 1 (a slow loop)
    return lag + (lag - v) * e, v * dt - (lag - v) * tau_i * e


@jit
def _reference(P, S, i, t):
    """Both axes' references at ``t``: the azimuth's sine and the elevation hold's angle, or a table's row for
    the period (azimuth, zenith distance, each with its two derivatives)."""
    if P[i, P_REF_LEN] > 0.0:
        K = int(P[i, P_REF_LEN])
        ref = numba.carray(f64(np.uint64(P[i, P_REF_ADDR])), (6, K))
        k = min(int(t / P[i, P_TS] + 0.5), K - 1)
        S[i, S_QD], S[i, S_DQD], S[i, S_DDQD] = ref[0, k], ref[1, k], ref[2, k]
        S[i, S_QD_EL], S[i, S_DQD_EL], S[i, S_DDQD_EL] = ref[3, k], ref[4, k], ref[5, k]
        return
    a, w = P[i, P_REF_A], P[i, P_REF_W]
    s, c = math.sin(w * t), math.cos(w * t)
    S[i, S_QD], S[i, S_DQD], S[i, S_DDQD] = a * s, a * w * c, -a * w * w * s
    S[i, S_QD_EL], S[i, S_DQD_EL], S[i, S_DDQD_EL] = P[i, P_EL_QREF], 0.0, 0.0


@jit
def _bristle_rate(P, i, col, z, v):
    """LuGre's bristle coefficient ``a = s0 |v| / g(v)`` (``z' = v - a z``) and the friction torque
    ``s0 z + s1 z' + s2 v`` at bristle ``z`` and velocity ``v``."""
    a = 0.0
    if v != 0.0:
        r = v * P[i, col + 2]
        a = P[i, col + 3] * abs(v) / (P[i, col] + P[i, col + 1] * math.exp(-r * r))
    return a, P[i, col + 3] * z + P[i, col + 4] * (v - a * z) + P[i, col + 5] * v


@jit
def _etd_coefficients(x, h):
    """Cox and Matthews' ETD-RK4 weights for the rate ``c = x / h <= 0``: ``e^{x/2}``, the stages'
    ``(e^{x/2} - 1) / c`` and the final step's three; by their Taylor series where ``|x|`` is small (the closed
    forms cancel), classical RK4's at ``x = 0``."""
    e2 = math.exp(0.5 * x)
    if x < -0.5:
        e, x3 = e2 * e2, x * x * x
        return (e2, h * (e2 - 1.0) / x, h * (-4.0 - x + e * (4.0 - 3.0 * x + x * x)) / x3,
                h * (2.0 + x + e * (-2.0 + x)) / x3, h * (-4.0 - 3.0 * x - x * x + e * (4.0 - x)) / x3)
    q = f1 = f2 = f3 = 0.0
    p, fm, fm1, fm2, qt = 1.0, 6.0, 2.0, 1.0, 0.5  # x^k; m!, (m-1)!, (m-2)! for m = k + 3; 1 / (2^(k+1) (k+1)!)
    for k in range(16):
        q += qt * p
        f1 += (4.0 / fm - 3.0 / fm1 + 1.0 / fm2) * p
        f2 += (-2.0 / fm + 1.0 / fm1) * p
        f3 += (4.0 / fm - 1.0 / fm1) * p
        p *= x
        fm2, fm1, fm = fm1, fm, fm * (k + 4)
        qt *= 0.5 / (k + 2)
    return e2, h * q, h * f1, h * f2, h * f3


@jit
def _plant_period(P, S, A, I, noise, i, cmd, cmd_el):
    """One control period of simulation ``i``: hold the command over the substeps (LuGre, disturbance, current
    loop, saturation), then read the encoder and update the costs. ``cmd_el`` NaN: the elevation hold acts."""
    qpos = numba.carray(f64(A[i, A_QPOS]), (I[I_NQ],))
    qvel = numba.carray(f64(A[i, A_QVEL]), (I[I_NV],))
    qfrc = numba.carray(f64(A[i, A_QFRC]), (I[I_NV],))
    ctrl = numba.carray(f64(A[i, A_CTRL]), (I[I_NU],))
    m, d = void(A[i, A_MODEL]), void(A[i, A_DATA])
    da, de = I[I_DOF_AZ], I[I_DOF_EL]
    lim, lim_el = P[i, P_LIM], P[i, P_LIM_EL]
    u = min(max(cmd, -lim), lim)
    if cmd_el == cmd_el:
        tau_el = min(max(cmd_el, -lim_el), lim_el)
    elif P[i, P_EL_HOLD] != 0.0:  # sampled PD from the elevation state at the start of the period
        tau_el = P[i, P_EL_KP] * (P[i, P_EL_QREF] - qpos[I[I_QA_EL]]) - P[i, P_EL_KD] * qvel[de]
    else:
        tau_el = 0.0
    ctrl[I[I_U_EL]] = tau_el
    h, tau_i, delay = P[i, P_H], P[i, P_TAU_I], P[i, P_DELAY]
    amp, w, phase, load = P[i, P_D_AMP], P[i, P_D_W], P[i, P_D_PHASE], P[i, P_D_LOAD]
    lag, t, z_az, z_el, u_prev = S[i, S_LAG], S[i, S_T], S[i, S_Z_AZ], S[i, S_Z_EL], S[i, S_U_PREV]
    sum_ta = sum_fr = sum_d = 0.0
    n = int(P[i, P_NSUB])
    nv = I[I_NV]
    qacc = numba.carray(f64(A[i, A_QACC]), (nv,))
    na = I[I_NA]
    act, act_dot = numba.carray(f64(A[i, A_ACT]), (na,)), numba.carray(f64(A[i, A_ACT_DOT]), (na,))
    q0, v0, kq, kv = np.empty(nv), np.empty(nv), np.empty((4, nv)), np.empty((4, nv))
    w0, kw = np.empty(na), np.empty((4, na))
    fa_on, fe_on = P[i, P_FA_ON] != 0.0, P[i, P_FE_ON] != 0.0
    ra, nz = np.zeros((2, 4)), np.zeros((2, 4))  # each bristle's rate a and ETD forcing at the four stages
    zs, z0s, za, a_ref = np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
    e2, qf, f1, f2, f3 = np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
    for j in range(n):
        # the computation delay holds the last command until delay s into the period; the current loop lags
        # whatever is held: the motor torque of the substep is its mean, exact
        held = min(max(delay - j * h, 0.0), h)
        lag, area_prev = _lag_segment(lag, u_prev, held, tau_i)
        lag, area = _lag_segment(lag, u, h - held, tau_i)
        ta = (area_prev + area) / h
        ctrl[I[I_U_AZ]] = ta
        mj_checkPos(m, d)
        mj_checkVel(m, d)
        q0[:] = qpos
        v0[:] = qvel
        w0[:] = act
        # classical RK4 over the mechanics with the friction and the disturbance at each stage; the bristles by
        # Cox and Matthews' exponential RK4 on the same stages (its stiff rate a_ref exact, a_ref h unbounded)
        fr = dmean = 0.0
        zs[0], zs[1] = z0s[0], z0s[1] = z_az, z_el
        for s in range(4):
            if s > 0:
                c = h if s == 3 else 0.5 * h
                for k in range(nv):
                    qpos[k] = q0[k] + c * kq[s - 1, k]
                    qvel[k] = v0[k] + c * kv[s - 1, k]
                for k in range(na):
                    act[k] = w0[k] + c * kw[s - 1, k]
                for b in range(2):
                    if s == 1:
                        zs[b] = e2[b] * z0s[b] + qf[b] * nz[b, 0]
                        za[b] = zs[b]
                    elif s == 2:
                        zs[b] = e2[b] * z0s[b] + qf[b] * nz[b, 1]
                    else:
                        zs[b] = e2[b] * za[b] + qf[b] * (2.0 * nz[b, 2] - nz[b, 0])
            ts = t + (0.0 if s == 0 else h if s == 3 else 0.5 * h)
            dist = amp * math.sin(w * ts + phase)
            F = 0.0
            if fa_on:
                ra[0, s], F = _bristle_rate(P, i, P_FA_FC, zs[0], qvel[da])
            if fe_on:
                ra[1, s], Fe = _bristle_rate(P, i, P_FE_FC, zs[1], qvel[de])
                qfrc[de] = -Fe
            qfrc[da] = dist - F  # a torque on the fork acts on both hinges of the axis (they share it)
            qfrc[I[I_DOF_AZF]] = load * dist
            mj_forward(m, d)
            mj_checkAcc(m, d)
            for k in range(nv):
                kq[s, k] = qvel[k]
                kv[s, k] = qacc[k]
            for k in range(na):
                kw[s, k] = act_dot[k]
            if s == 0:  # each bristle's stiff rate: its largest of the start and the end Euler predicts
                if fa_on:
                    a_ref[0] = max(ra[0, 0], _bristle_rate(P, i, P_FA_FC, 0.0, v0[da] + h * qacc[da])[0])
                if fe_on:
                    a_ref[1] = max(ra[1, 0], _bristle_rate(P, i, P_FE_FC, 0.0, v0[de] + h * qacc[de])[0])
                for b in range(2):
                    e2[b], qf[b], f1[b], f2[b], f3[b] = _etd_coefficients(-a_ref[b] * h, h)
            nz[0, s] = qvel[da] - (ra[0, s] - a_ref[0]) * zs[0]
            nz[1, s] = qvel[de] - (ra[1, s] - a_ref[1]) * zs[1]
            wgt = (1.0 if s == 0 or s == 3 else 2.0) / 6.0
            fr -= wgt * F
            dmean += wgt * dist
        for k in range(nv):
            qpos[k] = q0[k] + h / 6.0 * (kq[0, k] + 2.0 * kq[1, k] + 2.0 * kq[2, k] + kq[3, k])
            qvel[k] = v0[k] + h / 6.0 * (kv[0, k] + 2.0 * kv[1, k] + 2.0 * kv[2, k] + kv[3, k])
        for k in range(na):
            act[k] = w0[k] + h / 6.0 * (kw[0, k] + 2.0 * kw[1, k] + 2.0 * kw[2, k] + kw[3, k])
        if fa_on:
            z_az = e2[0] * e2[0] * z_az + f1[0] * nz[0, 0] + 2.0 * f2[0] * (nz[0, 1] + nz[0, 2]) + f3[0] * nz[0, 3]
        if fe_on:
            z_el = e2[1] * e2[1] * z_el + f1[1] * nz[1, 0] + 2.0 * f2[1] * (nz[1, 1] + nz[1, 2]) + f3[1] * nz[1, 3]
        t += h
        sum_ta += ta
        sum_fr += fr
        sum_d += dmean
    S[i, S_LAG], S[i, S_T], S[i, S_Z_AZ], S[i, S_Z_EL], S[i, S_U_PREV] = lag, t, z_az, z_el, u
    S[i, S_TAU_CMD], S[i, S_TAU_SAT], S[i, S_TAU_EL] = cmd, u, tau_el
    S[i, S_TAU_APPLIED], S[i, S_TAU_FR], S[i, S_TAU_D] = sum_ta / n, sum_fr / n, sum_d / n

    q = qpos[I[I_QA_AZ]]
    S[i, S_Q], S[i, S_Q_LOAD] = q, q + qpos[I[I_QA_AZF]]
    noise_k = 0.0
    if P[i, P_ENC_NOISE] != 0.0:  # the Python side keeps the samples of the coming periods ready
        j = int(S[i, S_NOISE_I])
        noise_k = noise[i, j]
        S[i, S_NOISE_I] = j + 1
    y = _measure(P, i, q, noise_k)
    if P[i, P_ENC_DELAY] != 0.0:
        y, S[i, S_Y_PREV] = S[i, S_Y_PREV], y
    S[i, S_Y] = y
    S[i, S_Y_EL] = _quantise(qpos[I[I_QA_EL]], P[i, P_ENC_Q])

    k = S[i, S_K] + 1.0
    S[i, S_K] = k
    tk = k * P[i, P_TS]
    _reference(P, S, i, tk)
    e = S[i, S_QD] - q
    S[i, S_E] = e
    q_el = qpos[I[I_QA_EL]]
    e_el = S[i, S_QD_EL] - q_el
    S[i, S_E_EL] = e_el
    if tk > P[i, P_T_FROM] + 1e-12:  # Table 3's window; rectangle rule on the control grid
        S[i, S_SUM_E] += abs(e)
        S[i, S_SUM_U] += S[i, S_TAU_APPLIED] * S[i, S_TAU_APPLIED]
        S[i, S_N_COST] += 1.0
        if P[i, P_BOTH] != 0.0:  # the two-axis costs: nothing more per period for the paper's one-axis runs
            S[i, S_SUM_E_EL] += abs(e_el)
            S[i, S_SUM_U_EL] += tau_el * tau_el
            sky = sky_error2(e, e_el, q_el)
            S[i, S_SUM_SKY2] += sky
            S[i, S_PEAK_SKY] = max(S[i, S_PEAK_SKY], math.sqrt(sky))
    if u != cmd:
        S[i, S_N_SAT] += 1.0
    if cmd_el == cmd_el and tau_el != cmd_el:
        S[i, S_N_SAT_EL] += 1.0
    failed = warnings_raised(A, i)
    if failed:
        S[i, S_STATUS], S[i, S_FAIL_T], S[i, S_FAIL_INFO] = FAILED, tk, failed
    elif not abs(e) <= P[i, P_E_LIMIT]:
        S[i, S_STATUS], S[i, S_FAIL_T], S[i, S_FAIL_INFO] = DIVERGED, tk, e
    elif P[i, P_BOTH] != 0.0 and not abs(e_el) <= P[i, P_E_LIMIT]:
        S[i, S_STATUS], S[i, S_FAIL_T], S[i, S_FAIL_INFO] = DIVERGED, tk, e_el


@jit
def _ctrl_torque(C, i, q_meas, q_d, dq_d):
    """Eq. (3) for the period that starts at ``t = k Ts``, from the encoder reading (predictive estimator)."""
    t = C[i, C_K] * C[i, C_TS]
    y = q_d - q_meas
    if C[i, C_F_ON] != 0.0:  # h_m_hat: the controller's LuGre model on the estimated velocity
        C[i, C_Z], _, C[i, C_H_HAT] = _lugre_model(C[i, C_Z], dq_d - C[i, C_ED_HAT], C[i, C_TS], C[i, C_F_FC],
                                             C[i, C_F_DF], C[i, C_F_IVS], C[i, C_F_S0], C[i, C_F_S1], C[i, C_F_S2])
    C[i, C_Y] = y
    C[i, C_J_USED] = C[i, C_J_HAT]
    if t < C[i, C_T_ON]:
        return 0.0
    tau = C[i, C_H_HAT] + C[i, C_J_HAT] * (C[i, C_F_HAT] + C[i, C_KP] * y + C[i, C_KD] * C[i, C_ED_HAT])
    if not (tau == tau and abs(tau) < math.inf):
        C[i, C_STATUS] = DIVERGED
        return 0.0
    return min(max(tau, -C[i, C_TAU_MAX]), C[i, C_TAU_MAX])


@jit
def _stepped_update(C, X, OM, W, i, y, u):
    """A stepped observer's period (:class:`~adrc_mj.mount.layout.Stepped`): its right-hand side over the period
    with ``y`` and ``u`` held, by RK4, then the next estimates ``C x+``."""
    m, mi, n = X.shape[1], int(C[i, C_NX]), int(C[i, C_NSUB])
    x, om = X[i, :mi], OM[i]
    p = om.reshape((m + 3) * (m + 2))[:int(C[i, C_NPAR])]
    Ts = C[i, C_TS]
    hold_step(np.uint64(C[i, C_RHS]), x, p, y, u, C[i, C_K] * Ts, Ts / n, n, W[i])
    for r in range(3):
        acc = 0.0
        for c in range(mi):
            acc += om[m + r, c] * x[c]
        W[i, r] = acc
    C[i, C_E_HAT], C[i, C_ED_HAT], C[i, C_F_HAT] = W[i, 0], W[i, 1], W[i, 2]
    C[i, C_K] += 1.0


@jit
def _ctrl_update(C, X, OM, W, i, tau_applied):
    """Feed the observer the period's measurement and the torque actually applied: ``x+ = Ad x + Bd [y, u]``,
    and the next estimates ``C x+``, in one product with ``OM = [[Ad, Bd], [C Ad, C Bd]]`` (a stepped observer:
    :func:`_stepped_update`)."""
    m = X.shape[1]
    u = (tau_applied - C[i, C_H_HAT]) / C[i, C_J_USED]
    y = C[i, C_Y]
    if C[i, C_NSUB] != 0.0:
        _stepped_update(C, X, OM, W, i, y, u)
        return
    om, x, out = OM[i], X[i], W[i]  # row views and plain loops: a quarter faster than slices
    for r in range(m + 3):
        acc = om[r, m] * y + om[r, m + 1] * u
        for c in range(m):
            acc += om[r, c] * x[c]
        out[r] = acc
    for c in range(m):
        x[c] = out[c]
    C[i, C_E_HAT], C[i, C_ED_HAT], C[i, C_F_HAT] = out[m], out[m + 1], out[m + 2]
    C[i, C_K] += 1.0


@jit
def _record(R, S, i, k, tau_cmd, f_hat, ed_hat, h_hat):
    if R.shape[2] > k:
        R[i, 0, k] = S[i, S_Q]
        R[i, 1, k], R[i, 2, k], R[i, 3, k] = S[i, S_Y], S[i, S_QD], S[i, S_E]
        R[i, 4, k], R[i, 5, k] = S[i, S_TAU_APPLIED], tau_cmd
        R[i, 6, k], R[i, 7, k], R[i, 8, k] = f_hat, ed_hat, h_hat
        R[i, 9, k], R[i, 10, k] = S[i, S_TAU_FR], S[i, S_TAU_D]
        R[i, 11, k], R[i, 12, k] = S[i, S_E_EL], S[i, S_TAU_EL]


@jit
def _action(tau, lim):
    """The command as it passes as the env's action, a fraction of the limit: the replay and an env driven by
    ADRCPolicy agree bit for bit."""
    return (tau / lim) * lim if lim < math.inf else tau


@jit
def _lost(C, j):
    f_hat = C[j, C_F_HAT]
    return C[j, C_STATUS] != OK or not (f_hat == f_hat and abs(f_hat) < math.inf)


@jit
def _closed_loop_sim(P, S, A, I, noise, C, X, OM, W, R, i, k_end):
    """Simulation ``i`` under its own ADR controller (and, with both axes, the elevation's, row n + i) until period
    ``k_end`` or until it stops."""
    both, el = P[i, P_BOTH] != 0.0, P.shape[0] + i
    while S[i, S_K] < k_end and S[i, S_STATUS] == OK:
        k = int(S[i, S_K])
        if P[i, P_JAZ_LIVE] != 0.0:  # J_hat of the azimuth at the tilt the elevation encoder reads
            s, c = math.sin(S[i, S_Y_EL]), math.cos(S[i, S_Y_EL])
            C[i, C_J_HAT] = P[i, P_JAZ_A] + P[i, P_JAZ_B] * s * s + P[i, P_JAZ_C] * s * c
        tau = _ctrl_torque(C, i, S[i, S_Y], S[i, S_QD], S[i, S_DQD])
        f_hat, ed_hat, h_hat = C[i, C_F_HAT], C[i, C_ED_HAT], C[i, C_H_HAT]
        cmd_el = math.nan
        if both:
            cmd_el = _action(_ctrl_torque(C, el, S[i, S_Y_EL], S[i, S_QD_EL], S[i, S_DQD_EL]), P[i, P_LIM_EL])
        if _lost(C, i) or (both and _lost(C, el)):
            S[i, S_STATUS], S[i, S_FAIL_T] = DIVERGED, k * P[i, P_TS]
            S[i, S_FAIL_INFO] = f_hat if _lost(C, i) else C[el, C_F_HAT]
            return
        cmd = _action(tau, P[i, P_LIM])
        _plant_period(P, S, A, I, noise, i, cmd, cmd_el)
        _ctrl_update(C, X, OM, W, i, S[i, S_TAU_APPLIED])
        if both:
            _ctrl_update(C, X, OM, W, el, S[i, S_TAU_EL])
        _record(R, S, i, k, cmd, f_hat, ed_hat, h_hat)


@jit
def _run_items(P, S, A, I, noise, C, X, OM, W, R, k_end, lo, hi):
    for i in range(lo, hi):
        _closed_loop_sim(P, S, A, I, noise, C, X, OM, W, R, i, k_end)


# Jobs for the worker pool (:mod:`adrc_mj.mount.pool`): the caller writes the addresses of its arrays (all C-contiguous)
# into the pool's job table, and every thread rebuilds them from there. A period of the plant, a step of the
# batched policy, or a chunk of periods of closed-loop runs; the slots of the table after its kind, item count and
# chunk size:
_PLANT, _POLICY, _RUN = 0, 1, 2
(_J_P, _J_S, _J_A, _J_I, _J_NOISE, _J_NOISE_COLS, _J_CMD, _J_CMD_EL, _J_ACTIVE) = range(3, 12)
(_J_C, _J_X, _J_M, _J_OM, _J_W, _J_OBS, _J_OBS_COLS, _J_KNOWN, _J_LIMITS, _J_OUT) = range(3, 13)
(_J_RC, _J_RX, _J_RM, _J_ROM, _J_RW, _J_R, _J_R_LEN, _J_K_END) = range(12, 20)  # after the plant's arrays
if max(_J_ACTIVE, _J_OUT, _J_K_END) >= pool.JOB:
    raise RuntimeError(f"the engine's jobs need {max(_J_ACTIVE, _J_OUT, _J_K_END) + 1} slots; pool.JOB has {pool.JOB}")
#: the fewest controllers in one chunk of a policy step: one takes about 0.13 us; two threads took 5.9 us a call for
#: 64 in chunks of 8, 6.6 in chunks of 16 and 6.8 in chunks of 32, against 8.8 us alone (best of 15 rounds)
_POLICY_CHUNK = 8


@jit
def _plant_items(P, S, A, I, noise, cmd, cmd_el, active, lo, hi):
    for i in range(lo, hi):
        if active[i]:
            _plant_period(P, S, A, I, noise, i, cmd[i], cmd_el[i])


@jit
def _policy_items(C, X, OM, W, obs, known, limits, out, lo, hi):
    for i in range(lo, hi):
        if known[i]:
            _ctrl_update(C, X, OM, W, i, obs[i, 4])
        else:  # written once: the flags of all controllers share a cache line, which the threads must not pass on
            known[i] = True
        out[i] = _ctrl_torque(C, i, obs[i, 0], obs[i, 1], obs[i, 2]) / limits[i]


@jit
def _f64s(job, slot, shape):
    return numba.carray(void(job[slot]), shape, np.float64)


@jit
def _bools(job, slot, n):
    return numba.carray(void(job[slot]), (n,), np.bool_)


@jit
def _work(ctl, job, t):
    """Thread t (the caller 0, the workers 1, 2, ...): take chunks of the open job until none is left, then count
    them done, at once (the job cannot end before, so all the takes are of one job)."""
    taken = 0
    while True:
        c = pool.take(ctl, t)
        if c < 0:
            pool.done(ctl, taken)
            return
        taken += 1
        n, size = job[1], job[2]
        lo, hi = c * size, min(n, (c + 1) * size)
        if job[0] == _PLANT:
            _plant_items(_f64s(job, _J_P, (n, NP)), _f64s(job, _J_S, (n, NS)),
                         numba.carray(void(job[_J_A]), (n, NA), np.uintp),
                         numba.carray(void(job[_J_I]), (NI,), np.int64),
                         _f64s(job, _J_NOISE, (n, job[_J_NOISE_COLS])), _f64s(job, _J_CMD, (n,)),
                         _f64s(job, _J_CMD_EL, (n,)), _bools(job, _J_ACTIVE, n), lo, hi)
        elif job[0] == _RUN:
            m = job[_J_RM]
            _run_items(_f64s(job, _J_P, (n, NP)), _f64s(job, _J_S, (n, NS)),
                       numba.carray(void(job[_J_A]), (n, NA), np.uintp), numba.carray(void(job[_J_I]), (NI,), np.int64),
                       _f64s(job, _J_NOISE, (n, job[_J_NOISE_COLS])), _f64s(job, _J_RC, (n, NC)),
                       _f64s(job, _J_RX, (n, m)), _f64s(job, _J_ROM, (n, m + 3, m + 2)),
                       _f64s(job, _J_RW, (n, WORK * m + 3)),
                       _f64s(job, _J_R, (n, len(SIGNALS), job[_J_R_LEN])), job[_J_K_END], lo, hi)
        else:
            m = job[_J_M]
            _policy_items(_f64s(job, _J_C, (n, NC)), _f64s(job, _J_X, (n, m)), _f64s(job, _J_OM, (n, m + 3, m + 2)),
                          _f64s(job, _J_W, (n, WORK * m + 3)), _f64s(job, _J_OBS, (n, job[_J_OBS_COLS])),
                          _bools(job, _J_KNOWN, n), _f64s(job, _J_LIMITS, (n,)), _f64s(job, _J_OUT, (n,)), lo, hi)


@jit
def _serve(ctl, job, t):
    """Worker t: take part in every job that a caller opens, until the stop word."""
    seen, idle = -1, 0
    while pool.load(ctl, pool.STOP) == 0:
        seq = pool.joinable(ctl, t, seen)
        if seq >= 0:
            seen, idle = seq, 0
            _work(ctl, job, t)
        elif idle < pool.SPINS:
            idle += 1
            pool.sched_yield()
        else:
            pool.usleep(pool.NAP_US)


#: the process's workers (:mod:`adrc_mj.mount.pool`), shared by every engine and batched policy
POOL = pool.Pool(_serve)


@jit
def _open(ctl, job, kind, n, workers, min_items):
    """Win the pool for a job of ``n`` items in chunks of at least ``min_items``, and write the table's head: the
    number of chunks, or 0 where the caller does the job alone (no worker, too few items, or the pool busy with
    another thread's job). The caller then writes its arrays into the table and calls :func:`_share`."""
    chunks = pool.chunks_for(n, workers, min_items)
    if chunks <= 1 or not pool.acquire(ctl):
        return 0
    size = -(-n // chunks)
    job[0], job[1], job[2] = kind, n, size
    return -(-n // size)


@jit
def _share(ctl, job, chunks, workers):
    pool.open_job(ctl, chunks, workers + 1)
    _work(ctl, job, 0)
    pool.close_job(ctl, chunks)


@jit
def _plant(ctl, job, workers, P, S, A, I, noise, active, cmd, cmd_el, mask):
    """One period of the running simulations in ``mask``, on the pool when it has workers and is free. Returns
    -1 - i if simulation i needs encoder noise first (nothing stepped), else how many simulations failed (MuJoCo
    warned) in this period."""
    n = P.shape[0]
    for i in range(n):
        active[i] = mask[i] and S[i, S_STATUS] == OK
        if active[i] and P[i, P_ENC_NOISE] != 0.0 and S[i, S_NOISE_I] >= noise.shape[1]:
            return -1 - i
    chunks = _open(ctl, job, _PLANT, n, workers, 1)
    if chunks:
        job[_J_P], job[_J_S], job[_J_A], job[_J_I] = P.ctypes.data, S.ctypes.data, A.ctypes.data, I.ctypes.data
        job[_J_NOISE], job[_J_NOISE_COLS] = noise.ctypes.data, noise.shape[1]
        job[_J_CMD], job[_J_CMD_EL], job[_J_ACTIVE] = cmd.ctypes.data, cmd_el.ctypes.data, active.ctypes.data
        _share(ctl, job, chunks, workers)
    else:
        _plant_items(P, S, A, I, noise, cmd, cmd_el, active, 0, n)
    failed = 0
    for i in range(n):
        if active[i] and S[i, S_STATUS] == FAILED:
            failed += 1
    return failed


@jit
def _run(ctl, job, workers, P, S, A, I, noise, C, X, OM, W, R, k_end):
    """Every simulation under its controller until period ``k_end`` or until it stops, a simulation a chunk, on the
    pool when it has workers and is free."""
    n = P.shape[0]
    chunks = _open(ctl, job, _RUN, n, workers, 1)
    if chunks:
        job[_J_P], job[_J_S], job[_J_A], job[_J_I] = P.ctypes.data, S.ctypes.data, A.ctypes.data, I.ctypes.data
        job[_J_NOISE], job[_J_NOISE_COLS] = noise.ctypes.data, noise.shape[1]
        job[_J_RC], job[_J_RX], job[_J_RM], job[_J_ROM] = C.ctypes.data, X.ctypes.data, X.shape[1], OM.ctypes.data
        job[_J_RW], job[_J_R], job[_J_R_LEN], job[_J_K_END] = W.ctypes.data, R.ctypes.data, R.shape[2], k_end
        _share(ctl, job, chunks, workers)
    else:
        _run_items(P, S, A, I, noise, C, X, OM, W, R, k_end, 0, n)


@jit
def _policy(ctl, job, workers, C, X, OM, W, obs, known, limits, out):
    """The batched ADRCPolicy: feed each observer the applied torque of the last period, then eq. (3), as a
    fraction of each controller's torque limit. Returns -1; or i if observation i is not finite (then nothing is
    done); or N + i if controller i diverged (its estimate or command is not finite)."""
    n = C.shape[0]
    for i in range(n):
        for j in range(5):
            if not abs(obs[i, j]) < math.inf:
                return i
    chunks = _open(ctl, job, _POLICY, n, workers, _POLICY_CHUNK)
    if chunks:
        job[_J_C], job[_J_X], job[_J_M], job[_J_OM] = C.ctypes.data, X.ctypes.data, X.shape[1], OM.ctypes.data
        job[_J_W], job[_J_OBS], job[_J_OBS_COLS] = W.ctypes.data, obs.ctypes.data, obs.shape[1]
        job[_J_KNOWN], job[_J_LIMITS], job[_J_OUT] = known.ctypes.data, limits.ctypes.data, out.ctypes.data
        _share(ctl, job, chunks, workers)
    else:
        _policy_items(C, X, OM, W, obs, known, limits, out, 0, n)
    for i in range(n):
        if C[i, C_STATUS] != OK or not abs(C[i, C_F_HAT]) < math.inf:
            return n + i
    return -1


@jit
def _readout(S, Ts, out):
    for i in range(S.shape[0]):
        span = max(S[i, S_N_COST], 1.0) * Ts
        J_e = S[i, S_SUM_E] * Ts / span
        out[0, i], out[1, i], out[2, i], out[3, i] = S[i, S_K] * Ts, S[i, S_E], S[i, S_Q], S[i, S_Q_LOAD]
        out[4, i], out[5, i], out[6, i] = S[i, S_TAU_APPLIED], S[i, S_TAU_FR], S[i, S_TAU_D]
        out[7, i], out[8, i], out[9, i] = J_e, S[i, S_SUM_U] * Ts / span, J_e * ARCSEC
        out[10, i], out[11, i] = S[i, S_SUM_E] * Ts, S[i, S_SUM_U] * Ts
        out[12, i] = S[i, S_N_SAT] / max(S[i, S_K], 1.0)


# ---------------------------------------------------------------------------------------------- Python side
def azimuth_inertia(m) -> tuple[float, float, float]:
    """``(a, b, c)`` of the azimuth motor's inertia ``J_az(el) = a + b sin^2 el + c sin el cos el`` at the tube's
    tilt ``el`` from zenith (the rest of the model at home): exact for bodies that turn with the tilt about one
    axis, solved from the mass matrix at three tilts."""
    d = mujoco.MjData(m)
    dof = int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "az_motor")])
    qa = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "el_motor")])
    J = []
    for tilt in (0.0, math.pi / 4, math.pi / 2):
        mujoco.mj_resetDataKeyframe(m, d, 0) if m.nkey else mujoco.mj_resetData(m, d)
        d.qpos[qa] = tilt
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        J.append(float(M[dof, dof]))
    a, b = J[0], J[2] - J[0]
    return a, b, 2.0 * J[1] - 2.0 * a - b


def check_memory(n: int, models: int, record: int = 0) -> float:
    """Refuse, before anything is allocated, an engine of ``n`` simulations on ``models`` models of its own,
    recording ``record`` periods, whose memory is beyond ``ADRC_MJ_MAX_MEMORY``
    (:func:`adrc_mj.core.validation.check_budget`); returns the estimate in bytes."""
    base = _compiled()
    per_model = base.nbuffer + base.narena  # the model, and the arena of each simulation's MjData
    per_sim = base.narena + _data_bytes() + 8 * (NP + NS + NA + CHUNK + 2 + len(SIGNALS) * record)
    what = f"{n:,} mount simulations on {models:,} model(s)" + (f", recording {record:,} periods" if record else "")
    return check_budget(what, n, per_sim + models * per_model / n)


@functools.cache
def _data_bytes() -> int:
    return mujoco.MjData(_compiled()).nbuffer


class MountEngine:
    """N mount simulations, stepped a control period at a time or run in closed loop with a batch of ADR
    controllers.

    Parameters
    ----------
    scenarios : sequence of :class:`~adrc_mj.mount.scenario.MountScenario`, one per simulation; their
        ``mount.Ts`` must be equal.
    model : the caller's ``MjModel`` for every simulation, or one per simulation, into which each scenario's
        ``mount.axis`` is written (default: ``models/scene.xml`` with each scenario's ``mount.axis``, a model of
        this engine's own for each axis, without what only a renderer reads: pass a model to render its state).
    datas : existing ``MjData`` to step (one per simulation; the gymnasium env passes its own), else made here.
    record : number of control periods to keep full traces for (0: costs only).
    stop_on_divergence : stop a simulation once its true error passes the scenario's divergence limit.
    """

    def __init__(self, scenarios, model=None, datas=None, record: int = 0, stop_on_divergence: bool = True):
        self.scenarios = list(scenarios)
        n = len(self.scenarios)
        if n == 0:
            raise ValueError("a MountEngine needs at least one scenario")
        keys = [(s.mount.axis, s.mount.substeps) for s in self.scenarios]
        check_memory(n, 1 if model is not None else len(set(keys)), int(record))
        if model is None:  # a model of this engine's own per axis and step, shared by its simulations (they read it)
            own = {}
            for key, s in zip(keys, self.scenarios):
                if key not in own:
                    own[key] = model_for(s.mount, visual=False)
            models = [own[key] for key in keys]
        else:
            models = list(model) if isinstance(model, (list, tuple)) else [model] * n
            for m, s in zip(models, self.scenarios):  # a model of the caller's (the env's own): written in place
                apply_params(m, s.mount, _compiled())
        if len(models) != n:
            raise ValueError(f"{len(models)} models for {n} simulations: give one model or one per simulation")
        for m in {id(m): m for m in models}.values():
            validate_model(m)
        self.models = list(models)
        self.datas = list(datas) if datas is not None else [mujoco.MjData(m) for m in self.models]
        Ts = {s.mount.Ts for s in self.scenarios}
        if len(Ts) != 1:
            raise ValueError(f"the simulations of one batch share the control period; got Ts = {sorted(Ts)}")
        self.Ts = Ts.pop()
        m0 = self.models[0]
        self.h = float(m0.opt.timestep)
        self.P = np.array([plant_row(s) for s in self.scenarios])
        for m in {id(m): m for m in self.models}.values():
            rows = [i for i, mi in enumerate(self.models) if mi is m]
            self.P[rows, P_JAZ_A], self.P[rows, P_JAZ_B], self.P[rows, P_JAZ_C] = azimuth_inertia(m)
        self._tables = {}  # each distinct tabulated reference once, alive as long as the engine (P holds addresses)
        for i, s in enumerate(self.scenarios):
            if hasattr(s.reference, "table"):
                key = (s.reference, s.T, s.mount.Ts)
                if key not in self._tables:
                    self._tables[key] = s.reference.table(s.T, s.mount.Ts)
                table = self._tables[key]
                self.P[i, P_REF_ADDR], self.P[i, P_REF_LEN] = table.ctypes.data, table.shape[1]
        if not stop_on_divergence:  # a bare plant (Mount) runs wherever its commands take it
            self.P[:, P_E_LIMIT] = math.inf
        self.n_substeps = int(self.P[0, P_NSUB])
        self.S = np.zeros((n, NS))

        def jid(name):
            return mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, name)

        def uid(name):
            return mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

        self._joints = {j: jid(j) for j in ("az_motor", "az_flex", "el_motor", "el_flex")}
        qa = {j: int(m0.jnt_qposadr[i]) for j, i in self._joints.items()}
        dof = {j: int(m0.jnt_dofadr[i]) for j, i in self._joints.items()}
        self.qa, self.dof = qa, dof
        self.I = np.array([m0.nq, m0.nv, m0.nu, qa["az_motor"], qa["az_flex"], qa["el_motor"], dof["az_motor"],
                           dof["az_flex"], dof["el_motor"], uid("az"), uid("el"), m0.na], dtype=np.int64)
        self.A = np.array([addresses(m, d) for m, d in zip(self.models, self.datas)], dtype=np.uintp)
        self._noise_std = self.P[:, P_ENC_NOISE]
        self._noise_buf = CHUNK + 2  # a chunk of periods and the reading at reset fit between two refills
        self.noise = np.zeros((n, self._noise_buf))
        self._rngs: list = [None] * n
        self.R = np.zeros((n, len(SIGNALS), int(record)))
        self._no_el = np.full(n, np.nan)
        self._active, self._all = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_)  # step()'s masks
        self.reset()

    @property
    def n(self) -> int:
        return len(self.scenarios)

    # ------------------------------------------------------------------ reset
    def reset(self, ids=None, seeds=None, q0: float = 0.0) -> None:
        """Reset simulations ``ids`` (default all): tube at zenith at rest, azimuth motor at ``q0``, elevation
        compliance pre-deflected by gravity, bristles relaxed, time 0; ``seeds`` (one each) seed the encoder
        noise. Reads the encoder at t = 0."""
        ids = range(self.n) if ids is None else [int(i) for i in ids]
        seeds = [None] * len(ids) if seeds is None else list(seeds)
        key = mujoco.mj_name2id(self.models[0], mujoco.mjtObj.mjOBJ_KEY, "home")
        i_elf = self.dof["el_flex"]
        for i, seed in zip(ids, seeds):
            m, d, scn = self.models[i], self.datas[i], self.scenarios[i]
            if key >= 0:
                mujoco.mj_resetDataKeyframe(m, d, key)
            else:
                mujoco.mj_resetData(m, d)
            self.S[i] = 0.0
            _reference(self.P, self.S, i, 0.0)
            tabulated = self.P[i, P_REF_LEN] > 0  # a run on a table starts at its first row, both axes
            d.qpos[self.qa["az_motor"]] = self.S[i, S_QD] if tabulated else q0
            if tabulated or scn.mount.el_hold.enabled:
                d.qpos[self.qa["el_motor"]] = self.S[i, S_QD_EL]
            k_elf = float(m.jnt_stiffness[self._joints["el_flex"]])
            for _ in range(3):  # q_f = -bias(q_f) / k, a contraction (the bias barely depends on q_f)
                mujoco.mj_forward(m, d)
                d.qpos[self.qa["el_flex"]] = -float(d.qfrc_bias[i_elf]) / k_elf
            mujoco.mj_forward(m, d)
            self._rngs[i] = np.random.default_rng(seed)
            self.S[i, S_NOISE_I] = self._noise_buf
            self._refill(i, 1)
            q = float(d.qpos[self.qa["az_motor"]])
            y = _measure(self.P, i, q, self.noise[i, 0] if self._noise_std[i] else 0.0)
            self.S[i, S_NOISE_I] = 1
            self.S[i, S_Y] = self.S[i, S_Y_PREV] = y
            self.S[i, S_Y_EL] = _quantise(d.qpos[self.qa["el_motor"]], self.P[i, P_ENC_Q])
            self.S[i, S_E] = self.S[i, S_QD] - q
            self.S[i, S_E_EL] = self.S[i, S_QD_EL] - d.qpos[self.qa["el_motor"]]
            self.S[i, S_Q], self.S[i, S_Q_LOAD] = q, q + d.qpos[self.qa["az_flex"]]
        self._check_warnings(ids)

    def _refill(self, i: int, need: int) -> None:
        """Make ``need`` encoder-noise samples ready for simulation ``i``: drawn in order from its own Generator,
        so the sequence does not depend on how the run is cut into calls."""
        j = int(self.S[i, S_NOISE_I])
        if self._noise_std[i] == 0.0 or self._noise_buf - j >= need:
            return
        rest = self._noise_buf - j
        self.noise[i, :rest] = self.noise[i, j:]
        self.noise[i, rest:] = self._noise_std[i] * self._rngs[i].standard_normal(self._noise_buf - rest)
        self.S[i, S_NOISE_I] = 0

    def _check_warnings(self, ids) -> None:
        for i in ids:
            d = self.datas[i]
            for w in range(NWARN):
                if d.warning[w].number and self.S[i, S_STATUS] != FAILED:
                    self.S[i, S_STATUS], self.S[i, S_FAIL_T] = FAILED, self.S[i, S_K] * self.Ts
                    self.S[i, S_FAIL_INFO] = w
                    warnings.warn(self.failure(i), RuntimeWarning, stacklevel=3)

    def failure(self, i: int) -> str | None:
        """Why simulation ``i`` stopped, in words (None while it is fine)."""
        status, t = int(self.S[i, S_STATUS]), self.S[i, S_FAIL_T]
        if status == OK:
            return None
        if status == DIVERGED:
            e = self.S[i, S_FAIL_INFO]
            limit = self.P[i, P_E_LIMIT]
            axis = ""
            if self.P[i, P_BOTH]:  # which axis lost its reference
                axis = (" on the elevation" if abs(self.S[i, S_E_EL]) > limit else
                        " on the azimuth" if abs(self.S[i, S_E]) > limit else "")
            return (f"diverged{axis} at t={t:.3f} s (|e| = {abs(e):.3g} rad > {limit:.3g} rad, or a non-finite "
                    f"estimate)")
        d = self.datas[i]
        texts = [mujoco.mju_warningText(mujoco.mjtWarning(w), d.warning[w].lastinfo)
                 for w in range(NWARN) if d.warning[w].number]
        return f"MuJoCo warned at t={t:.3f} s and reset the simulation: " + "; ".join(texts)

    # ------------------------------------------------------------------ stepping
    def step(self, cmd, cmd_el=None, mask=None) -> None:
        """One control period of every running simulation (of those in the boolean ``mask``, if given) with torque
        commands ``cmd`` (N m, shape (N,)) and, optionally, elevation commands ``cmd_el`` (NaN or None: the
        elevation hold)."""
        cmd = np.ascontiguousarray(cmd, dtype=np.float64).reshape(self.n)
        cmd_el = self._no_el if cmd_el is None else np.ascontiguousarray(cmd_el, dtype=np.float64).reshape(self.n)
        mask = self._all if mask is None else np.ascontiguousarray(mask, dtype=np.bool_).reshape(self.n)
        while (r := _plant(POOL.ctl, POOL.job, workers(), self.P, self.S, self.A, self.I, self.noise, self._active,
                           cmd, cmd_el, mask)) < 0:
            self._refill(-1 - r, 1)
        if r:
            self._warn(np.flatnonzero(self._active & (self.S[:, S_STATUS] == FAILED)))

    def _warn(self, ids) -> None:
        for i in ids:
            warnings.warn(f"simulation {i}: {self.failure(i)}", RuntimeWarning, stacklevel=3)

    def run(self, ctrl: ControllerRows, periods: int, progress=None) -> None:
        """Run every simulation under its controller (row i of ``ctrl``) for ``periods`` control periods, or until
        it stops; compiled chunks of :data:`CHUNK` periods, so Ctrl-C and the warning checks act between them."""
        want = 2 * self.n if self.P[:, P_BOTH].any() else self.n
        if len(ctrl.C) != want:
            raise ValueError(f"{len(ctrl.C)} controllers for {self.n} simulations: give {want} (with both axes, the "
                             f"azimuth's then the elevation's)")
        if self.P[:, P_BOTH].any() and not self.P[:, P_BOTH].all():
            raise ValueError("a batch runs both axes under ADRC in every simulation or in none")
        k_end = int(self.S[:, S_K].min()) + int(periods)
        while True:
            running = self.S[:, S_STATUS] == OK
            if not running.any():
                break
            k_now = int(self.S[running, S_K].min())  # a stopped simulation stays behind: it no longer counts
            if k_now >= k_end:
                break
            k_next = min(k_now + CHUNK, k_end)
            for i in np.flatnonzero((self._noise_std > 0) & running):
                self._refill(i, k_next - int(self.S[i, S_K]))
            done = self.S[:, S_K].sum()
            _run(POOL.ctl, POOL.job, workers(), self.P, self.S, self.A, self.I, self.noise, ctrl.C, ctrl.X, ctrl.OM,
                 ctrl.W, self.R, k_next)
            if self.S[:, S_K].sum() == done and np.array_equal(self.S[:, S_STATUS] == OK, running):  # never a hang
                raise RuntimeError(f"the engine made no progress past period {k_now}")
            failed = np.flatnonzero(running & (self.S[:, S_STATUS] == FAILED))
            if len(failed):
                self._warn(failed)
            if progress is not None:
                progress(k_next - k_now)

    # ------------------------------------------------------------------ read-outs
    def readout(self) -> np.ndarray:
        """:data:`READOUT` of every simulation, a fresh ``(len(READOUT), N)`` array: the time, the last period's
        true error, azimuths and mean torques, and Table 3's costs so far (means and integrals over
        ``t > t_from``, and the share of periods whose command was saturated)."""
        out = np.empty((len(READOUT), self.n))
        _readout(self.S, self.Ts, out)
        return out

    def costs(self) -> dict:
        """Table 3's costs of every simulation so far (:data:`COSTS`), as arrays."""
        return dict(zip(COSTS, self.readout()[-len(COSTS):]))

    def sky_costs(self) -> dict:
        """A two-axis run's costs so far (:data:`SKY_COSTS`), as arrays: the elevation's J_e (rad) and J_u (N^2
        m^2), means over the window as Table 3's, its saturated share, and the on-sky error's RMS and peak."""
        S = self.S
        count = np.maximum(S[:, S_N_COST], 1.0)
        return {"J_e_el": S[:, S_SUM_E_EL] / count, "J_u_el": S[:, S_SUM_U_EL] / count,
                "saturated_el": S[:, S_N_SAT_EL] / np.maximum(S[:, S_K], 1.0),
                "sky_rms_arcsec": np.sqrt(S[:, S_SUM_SKY2] / count) * ARCSEC,
                "sky_peak_arcsec": S[:, S_PEAK_SKY] * ARCSEC}

    def sky_error(self) -> np.ndarray:
        """Every simulation's on-sky error at the end of the last period (rad), of the motors' true errors."""
        return np.array([sky_error_now(self.S, i) for i in range(self.n)])

    def observation(self, both_axes: bool = False) -> np.ndarray:
        """``[encoder reading, q_d, q_d', q_d'', last applied torque]`` per simulation (and, with ``both_axes``,
        the same five of the elevation): what a real controller sees at the end of the period."""
        return self.S[:, observation_columns(both_axes)]

    def trace(self, i: int) -> dict:
        """The recorded signals of simulation ``i``, one value per control period it ran."""
        k = int(self.S[i, S_K])
        return {name: self.R[i, j, :k].copy() for j, name in enumerate(SIGNALS)}


def policy_step(ctrl: ControllerRows, obs: np.ndarray, applied_known: np.ndarray, limits: np.ndarray,
                out: np.ndarray) -> int:
    """A batch of ADR controllers: torque commands for observations ``obs`` (N, >= 5) into ``out``, as fractions
    of ``limits``; see ``_policy`` for the returned code."""
    return _policy(POOL.ctl, POOL.job, workers(), ctrl.C, ctrl.X, ctrl.OM, ctrl.W, obs, applied_known, limits, out)


def policy_update(ctrl: ControllerRows, i: int, tau_applied: float) -> None:
    """Feed controller ``i`` the torque applied over the period its last command opened."""
    _ctrl_update(ctrl.C, ctrl.X, ctrl.OM, ctrl.W, i, tau_applied)


def _thread_count(nthread) -> int:
    if nthread is None:
        return numba.config.NUMBA_NUM_THREADS
    if not (isinstance(nthread, int) and not isinstance(nthread, bool) and
            1 <= nthread <= numba.config.NUMBA_NUM_THREADS):
        raise ValueError(f"nthread={nthread!r} is not allowed: an integer from 1 to "
                         f"{numba.config.NUMBA_NUM_THREADS} (this machine's cores) or None")
    return nthread


def set_threads(nthread: int | None) -> None:
    """The threads of the process's compiled jobs, the caller's and the worker pool's (None: one per core)."""
    POOL.resize(_thread_count(nthread) - 1)


_LIMIT = threading.local()  # this thread's cap on the threads of its jobs (threads())


def workers() -> int:
    """How many of the pool's workers this thread's next job may use."""
    cap = getattr(_LIMIT, "threads", None)
    return POOL.size() if cap is None else min(POOL.size(), cap - 1)


@contextlib.contextmanager
def threads(nthread: int | None):
    """At most ``nthread`` threads (the caller's and the pool's) for this thread's jobs in the block (None: all);
    the pool stays as it is, so that one call's thread count does not outlive it, nor reach another thread."""
    before = getattr(_LIMIT, "threads", None)
    _LIMIT.threads = None if nthread is None else _thread_count(nthread)
    try:
        yield
    finally:
        _LIMIT.threads = before
