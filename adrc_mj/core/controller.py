"""The trajectory-tracking ADR control law, eq. (3): ``tau = h_m_hat + J_hat (f_hat + kp e + kd e_dot_hat)``."""
from __future__ import annotations

import math
from dataclasses import dataclass

from adrc_mj.core.validation import check


@dataclass(frozen=True)
class Controller:
    """Eq. (3) with a switch-on time and an optional torque limit.

    Before ``t_on`` the torque is zero while the observer already runs (the paper switches on at 1 s to keep
    the observer's peaking out of the loop). ``tau_max`` saturates the torque; whoever applies it must feed the
    observer the torque actually applied, which is what :meth:`torque` returns.
    """

    kp: float = 4.0
    kd: float = 4.0
    J_hat: float = 1.0
    t_on: float = 1.0
    tau_max: float = math.inf

    def __post_init__(self):
        for name in ("kp", "kd", "J_hat"):
            check(self, name, 0, strict=True)
        check(self, "t_on", 0)
        check(self, "tau_max", 0, strict=True, allow_inf=True)

    def law(self, e, e_dot_hat, f_hat, h_m_hat=0.0):
        """Eq. (3) without switch-on or saturation; linear, so it also maps row vectors of a state-space model."""
        return h_m_hat + self.J_hat * (f_hat + self.kp * e + self.kd * e_dot_hat)

    def torque(self, t: float, e: float, e_dot_hat: float, f_hat: float, h_m_hat: float = 0.0) -> float:
        """The torque to apply at time ``t``: zero before ``t_on``, eq. (3) clipped to +-tau_max after."""
        if t < self.t_on:
            return 0.0
        tau = self.law(e, e_dot_hat, f_hat, h_m_hat)
        return max(-self.tau_max, min(self.tau_max, tau))
