"""The engine's state as rows of float64 arrays, one row per simulation, with named columns: ``P_*`` the plant's
parameters, ``S_*`` its state, ``C_*`` a controller's parameters and state. The compiled loop
(:mod:`adrc_mj.mount.engine`) reads them by these names, so it reads like the paper's loop; the Python side
fills them (:func:`plant_row`, :class:`ControllerRows`) and reads them (:data:`STATE`, :data:`READOUT`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

# Plant parameters, one row per simulation: period, substep, substeps, actuator limit, current-loop time constant,
# computation delay, disturbance (amplitude, frequency, phase, the share that acts on the load), the azimuth and
# elevation LuGre sets (on-flag, Fc, Fs - Fc, 1/vs, s0, s1, s2), encoder, elevation hold, reference, cost window,
# divergence limit; then the two-axis runs' columns: the reference table's address and
# length (0: the sine reference), both axes under ADRC (the elevation's controller is row n + i), the elevation's
# torque limit, J_az(el) = a + b sin^2 el + c sin el cos el of the model (el: the tube's tilt from zenith) and
# whether the azimuth controller's J_hat follows it.
(P_TS, P_H, P_NSUB, P_LIM, P_TAU_I, P_DELAY, P_D_AMP, P_D_W, P_D_PHASE, P_D_LOAD,
 P_FA_ON, P_FA_FC, P_FA_DF, P_FA_IVS, P_FA_S0, P_FA_S1, P_FA_S2,
 P_FE_ON, P_FE_FC, P_FE_DF, P_FE_IVS, P_FE_S0, P_FE_S1, P_FE_S2,
 P_ENC_Q, P_ENC_SA, P_ENC_SK, P_ENC_NOISE, P_ENC_DELAY, P_EL_HOLD, P_EL_KP, P_EL_KD, P_EL_QREF,
 P_REF_A, P_REF_W, P_T_FROM, P_E_LIMIT,
 P_REF_ADDR, P_REF_LEN, P_BOTH, P_LIM_EL, P_JAZ_A, P_JAZ_B, P_JAZ_C, P_JAZ_LIVE, NP) = range(46)
# Plant state: time, period count, bristles, current loop and the command still held by the delay, encoder
# readings, the period's torques (means over its substeps), the reference at the end of the period, true error,
# motor and load azimuth, running costs, status, noise read index; the elevation's reference, true error and costs,
# and the on-sky error's sum of squares and peak.
(S_T, S_K, S_Z_AZ, S_Z_EL, S_LAG, S_U_PREV, S_Y, S_Y_PREV, S_Y_EL, S_TAU_CMD,
 S_TAU_SAT, S_TAU_APPLIED, S_TAU_FR, S_TAU_D, S_TAU_EL, S_QD, S_DQD, S_DDQD, S_E, S_Q, S_Q_LOAD, S_SUM_E, S_SUM_U,
 S_N_COST, S_N_SAT, S_STATUS, S_FAIL_T, S_FAIL_INFO, S_NOISE_I,
 S_QD_EL, S_DQD_EL, S_DDQD_EL, S_E_EL, S_SUM_E_EL, S_SUM_U_EL, S_N_SAT_EL, S_SUM_SKY2, S_PEAK_SKY, NS) = range(39)
# Controller: eq. (3)'s gains, switch-on and limit, sample period, the LuGre model of h_m_hat, a stepped
# observer's RK4 steps a period (0: an LTI observer, x+ = Ad x + Bd [y, u]), the address of its right-hand side, its
# size and parameter count; then its state: period count, pending measurement, estimates, h_m_hat, the model's
# bristle, status, and the J_hat its last torque used (the observer's input is scaled by it, whatever J_hat is now).
(C_KP, C_KD, C_J_HAT, C_T_ON, C_TAU_MAX, C_TS, C_F_ON, C_F_FC, C_F_DF, C_F_IVS, C_F_S0, C_F_S1, C_F_S2,
 C_NSUB, C_RHS, C_NX, C_NPAR,
 C_K, C_Y, C_E_HAT, C_ED_HAT, C_F_HAT, C_H_HAT, C_Z, C_STATUS, C_J_USED, NC) = range(27)
#: a controller's scratch (``W``) holds WORK values per observer state, and 3 more: RK4's four slopes and stage
WORK = 5

#: named columns of the plant state that the fronts read
STATE = {"t": S_T, "y": S_Y, "y_el": S_Y_EL, "tau_cmd": S_TAU_CMD, "tau_sat": S_TAU_SAT,
         "tau_applied": S_TAU_APPLIED, "tau_friction": S_TAU_FR, "tau_disturbance": S_TAU_D, "tau_el": S_TAU_EL,
         "e": S_E, "q": S_Q, "q_load": S_Q_LOAD}

#: statuses of a simulation (``S_STATUS``): still fine, lost the reference (or a non-finite estimate or
#: command), stopped by a MuJoCo warning (MuJoCo reset its state)
OK, DIVERGED, FAILED = 0, 1, 2

#: recorded signals (``record=True``), one row per control period
SIGNALS = ("q", "q_meas", "q_d", "e", "tau", "tau_cmd", "f_hat", "e_dot_hat", "h_m_hat", "tau_friction",
           "tau_disturbance", "e_el", "tau_el")

#: :meth:`MountEngine.readout`'s rows: the time, the last period's state, then Table 3's costs (:data:`COSTS`)
READOUT = ("t", "e", "q", "q_load", "tau_applied", "tau_friction", "tau_disturbance",
           "J_e", "J_u", "J_e_arcsec", "J_e_int", "J_u_int", "saturated")
COSTS = READOUT[7:]
#: a two-axis run's costs beside Table 3's (:meth:`MountEngine.sky_costs`): the elevation's J_e, J_u and saturated
#: share, and the on-sky error sqrt((dAz cos El)^2 + dEl^2), RMS and peak over the window, in arcsec
SKY_COSTS = ("J_e_el", "J_u_el", "saturated_el", "sky_rms_arcsec", "sky_peak_arcsec")

# model indices shared by all simulations (``I``): sizes, then qpos/dof/actuator addresses
I_NQ, I_NV, I_NU, I_QA_AZ, I_QA_AZF, I_QA_EL, I_DOF_AZ, I_DOF_AZF, I_DOF_EL, I_U_AZ, I_U_EL, I_NA, NI = range(13)


def _lugre_row(p) -> list[float]:
    if p is None:
        return [0.0] * 7
    return [1.0, p.Fc, p.Fs - p.Fc, 1.0 / p.vs, p.s0, p.s1, p.s2]


def plant_row(scn) -> np.ndarray:
    """The ``P_*`` row of one :class:`~adrc_mj.mount.scenario.MountScenario`."""
    mp = scn.mount
    n, h = mp.substeps, mp.Ts / mp.substeps
    dist, enc, hold = mp.disturbance, mp.encoder, mp.el_hold
    row = [mp.Ts, h, n, mp.torque_limit, mp.tau_i, mp.delay, dist.amplitude if dist.enabled else 0.0, dist.omega,
           dist.phase, dist.load_share, *_lugre_row(mp.friction_az.params()), *_lugre_row(mp.friction_el.params()),
           enc.quantum, enc.subdiv_amplitude, 2.0 * math.pi / enc.subdiv_period, enc.noise_std, float(enc.delay),
           float(hold.enabled), hold.kp, hold.kd, hold.q_ref,
           getattr(scn.reference, "amplitude", 0.0), getattr(scn.reference, "omega", 0.0), scn.t_from,
           scn.divergence_limit, 0.0, 0.0,  # the reference table: the engine's
           float(scn.both_axes), mp.torque_limit_el, 0.0, 0.0, 0.0,  # J_az(el): the engine's, from its model
           float(scn.j_hat_az == "model")]
    return np.array(row, dtype=np.float64)


class Stepped(NamedTuple):
    """A controller's observer that has no matrices (:class:`~adrc_mj.core.observers.NonlinearObserver`): the
    address of its right-hand side, its output map C (3, m), parameters and RK4 steps per period."""

    address: int
    C: np.ndarray
    params: np.ndarray
    substeps: int


class ControllerRows:
    """The ``C_*`` rows, observer states and padded observer matrices of a batch of ADR controllers.

    ``oms[i] = [[Ad, Bd], [C Ad, C Bd]]`` of controller i; ``OM`` holds them padded with zeros to the largest
    observer of the batch: a padded state stays zero, so observers of different sizes share one array. A
    :class:`Stepped` observer's ``OM`` holds its parameters from the start (rows ``0 .. m-1``, read flat; ``m``
    grows until they fit) and its output map in the estimates' rows ``m .. m+2``."""

    def __init__(self, rows, oms: list):
        self.oms = list(oms)
        sizes = [om.C.shape[1] if isinstance(om, Stepped) else om.shape[1] - 2 for om in self.oms]
        n, m = len(self.oms), max(sizes)
        for om in self.oms:
            while isinstance(om, Stepped) and m * (m + 2) < len(om.params):
                m += 1
        self.C = np.array(rows, dtype=np.float64).reshape(n, NC)
        self.OM = np.zeros((n, m + 3, m + 2))
        for i, (om, mi) in enumerate(zip(self.oms, sizes)):
            if isinstance(om, Stepped):
                if float(om.address) != om.address:
                    raise RuntimeError(f"the address {om.address:#x} does not fit a float64 exactly")
                self.C[i, [C_NSUB, C_RHS, C_NX, C_NPAR]] = om.substeps, om.address, mi, len(om.params)
                self.OM[i].reshape(-1)[:len(om.params)] = om.params
                self.OM[i, m:, :mi] = om.C
                continue
            for rows_to, rows_from in ((slice(0, mi), slice(0, mi)), (slice(m, m + 3), slice(mi, mi + 3))):
                self.OM[i, rows_to, :mi] = om[rows_from, :mi]  # rows: state, then the 3 estimates
                self.OM[i, rows_to, m:] = om[rows_from, mi:]  # columns: state, then y and u
        self.X = np.zeros((n, m))
        self.W = np.zeros((n, WORK * m + 3))  # each simulation's scratch for x+ and the estimates, or RK4's
        self._initial = self.C.copy()

    @staticmethod
    def row(controller, Ts: float, friction) -> np.ndarray:
        """One controller's row: eq. (3)'s gains, its switch-on and torque limit, the sample period and the LuGre
        model of ``h_m_hat`` (None: ``h_m_hat = 0``)."""
        row = np.zeros(NC)
        row[[C_KP, C_KD, C_J_HAT, C_T_ON, C_TAU_MAX, C_TS]] = (controller.kp, controller.kd, controller.J_hat,
                                                               controller.t_on, controller.tau_max, Ts)
        row[C_J_USED] = controller.J_hat
        row[C_F_ON:C_F_S2 + 1] = _lugre_row(friction)
        return row

    @staticmethod
    def concat(parts: list["ControllerRows"]) -> "ControllerRows":
        """One batch from several (each at its initial state)."""
        return ControllerRows(np.vstack([p._initial for p in parts]), [om for p in parts for om in p.oms])

    def reset(self, ids=None) -> None:
        ids = slice(None) if ids is None else ids
        self.C[ids] = self._initial[ids]
        self.X[ids] = 0.0


def observation_columns(both_axes: bool = False) -> list[int]:
    """The columns of the plant state that make an env's observation."""
    return [S_Y, S_QD, S_DQD, S_DDQD, S_TAU_APPLIED] + ([S_Y_EL, S_QD_EL, S_DQD_EL, S_DDQD_EL, S_TAU_EL]
                                                        if both_axes else [])
