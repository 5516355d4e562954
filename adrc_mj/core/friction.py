"""LuGre friction (Canudas de Wit, Olsson, Astrom, Lischinsky 1995) with an exact bristle update.

The model, for a joint of velocity ``v`` (rad/s)::

    g(v)  = Fc + (Fs - Fc) exp(-(v / vs)^2)          Stribeck curve (N m)
    z'    = v - s0 |v| z / g(v)                       bristle deflection z (rad)
    F     = s0 z + s1 z' + s2 v                       friction torque (N m), opposes motion

The bristle stiffness ``s0`` (~1e5 N m/rad) makes ``z`` stiff: for a held velocity ``v`` the bristle
equation is linear, ``z' = v - a z`` with ``a = s0 |v| / g(v)``, and its time constant ``1/a`` falls below
a 1 ms physics step at a few mrad/s.  Explicit Euler (``z+ = z + h z'``) is unstable once ``a h > 2``.
:class:`LuGre` therefore integrates ``z`` exactly over a step with ``v`` held (zero-order hold)::

    z+ = z_ss + (z - z_ss) exp(-a h),   z_ss = v / a = g(v) sign(v) / s0

and holds ``z`` when ``v == 0`` (``a = 0``, ``z' = 0``).  The ``s1`` term uses the bristle rate at the
*updated* state, ``z'+ = v - a z+``: this is the exact left-limit of the continuous model's force at the
end of the step (so a fine-step reference with the same held velocity reproduces it to round-off), it is
the force the next physics step sees, it is bounded (``|z'+| <= |v| (1 + Fs/Fc)``), and it tends to the
steady state ``g(v) sign(v) + s2 v`` as ``a h`` grows.  Using the step-mean rate ``(z+ - z)/h`` instead
would inject a spike of up to ``s1 * 2 Fs / (s0 h)`` at each velocity reversal.

The per-step path uses plain floats and :mod:`math` (no numpy), so one call costs well under a
microsecond in CPython.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from adrc_mj.core.validation import check

__all__ = ["LuGreParams", "LuGre", "lugre_update", "stribeck", "steady_state"]


def lugre_update(z, v, h, Fc, dF, inv_vs, s0, s1, s2):
    """One exact (zero-order-hold) bristle step at held velocity ``v``: returns ``(z+, z'+, F)``.

    Plain floats and :mod:`math` only, so that :mod:`adrc_mj.mount.engine` compiles this very function into the mount's
    loop: the interpreted :class:`LuGre` and the compiled engine cannot drift apart.
    """
    if v == 0.0:
        zdot = 0.0
    else:
        r = v * inv_vs
        g = Fc + dF * math.exp(-r * r)
        a = s0 * (v if v > 0.0 else -v) / g
        z_ss = v / a
        z = z_ss + (z - z_ss) * math.exp(-a * h)
        zdot = v - a * z
    return z, zdot, s0 * z + s1 * zdot + s2 * v


@dataclass(frozen=True)
class LuGreParams:
    """LuGre parameters of one axis, SI units (N m, rad, s).

    Defaults: the estimated values for the telescope mount's vertical axis (issue 3; estimates, the
    identified values of Piasek et al. 2019 are not published in the paper).

    Attributes
    ----------
    Fc : Coulomb torque (N m), > 0.
    Fs : static (breakaway) torque (N m), >= Fc.
    vs : Stribeck velocity (rad/s), > 0.
    s0 : bristle stiffness sigma_0 (N m/rad), > 0.
    s1 : bristle damping sigma_1 (N m s/rad), >= 0.
    s2 : viscous coefficient sigma_2 (N m s/rad), >= 0.
    """

    Fc: float = 2.2
    Fs: float = 2.8
    vs: float = 1e-3
    s0: float = 1.7e5
    s1: float = 2.3e3
    s2: float = 5.0

    def __post_init__(self) -> None:
        for name in ("Fc", "vs", "s0"):
            check(self, name, 0, strict=True)
        for name in ("s1", "s2"):
            check(self, name, 0)
        check(self, "Fs", self.Fc)  # Fs >= Fc: the breakaway torque is the larger

    def g(self, v):
        """Stribeck curve g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2) (N m); float or array."""
        return stribeck(self, v)

    def steady_state(self, v):
        """Steady-state friction g(v) sign(v) + s2 v (N m); float or array."""
        return steady_state(self, v)

    def scaled(self, factor: float) -> "LuGreParams":
        """A mismatched model whose friction torque is ``factor`` times this one's, for any motion.

        Scales every torque-like parameter (Fc, Fs, s0, s1, s2) and keeps vs: the ratio s0/g(v) and
        hence the bristle trajectory z(t) are unchanged, so F scales exactly.  ``factor`` > 0, e.g. 0.8
        or 1.2 for a +-20 % mismatch.
        """
        factor = float(factor)
        if not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f"scale factor must be positive and finite, got {factor!r}")
        return replace(self, Fc=self.Fc * factor, Fs=self.Fs * factor, s0=self.s0 * factor,
                       s1=self.s1 * factor, s2=self.s2 * factor)


def stribeck(p: LuGreParams, v):
    """g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2), for a float (math) or an array (numpy)."""
    if isinstance(v, (float, int)):
        return p.Fc + (p.Fs - p.Fc) * math.exp(-(v / p.vs) ** 2)
    v = np.asarray(v, dtype=float)
    return p.Fc + (p.Fs - p.Fc) * np.exp(-(v / p.vs) ** 2)


def steady_state(p: LuGreParams, v):
    """Steady-state LuGre friction g(v) sign(v) + s2 v (zero at v = 0); float or array."""
    if isinstance(v, (float, int)):
        v = float(v)
        sgn = (v > 0.0) - (v < 0.0)
        return stribeck(p, v) * sgn + p.s2 * v
    v = np.asarray(v, dtype=float)
    return stribeck(p, v) * np.sign(v) + p.s2 * v


class LuGre:
    """Stateful LuGre friction element with the exact (zero-order-hold) bristle update.

    >>> f = LuGre(LuGreParams())
    >>> F = f.step(1e-3, 5e-4)   # velocity held over the step, step length h; returns F (N m)

    ``F`` is the friction torque *opposing* the motion (apply ``-F`` to the joint).  After ``step``,
    ``z`` is the bristle deflection at the end of the step, ``zdot`` the rate used in the s1 term and
    ``F`` the returned torque.
    """

    __slots__ = ("params", "z", "zdot", "F", "_Fc", "_dF", "_inv_vs", "_s0", "_s1", "_s2")

    def __init__(self, params: LuGreParams | None = None, z0: float = 0.0) -> None:
        self.params = LuGreParams() if params is None else params
        p = self.params
        self._Fc = p.Fc
        self._dF = p.Fs - p.Fc
        self._inv_vs = 1.0 / p.vs
        self._s0 = p.s0
        self._s1 = p.s1
        self._s2 = p.s2
        self.reset(z0)

    def reset(self, z0: float = 0.0) -> None:
        """Set the bristle deflection (rad) and clear the outputs."""
        self.z = float(z0)
        self.zdot = 0.0
        self.F = self._s0 * self.z

    def step(self, v: float, h: float) -> float:
        """Advance the bristle state by ``h`` seconds at held velocity ``v``; return F (N m)."""
        self.z, self.zdot, self.F = lugre_update(self.z, v, h, self._Fc, self._dF, self._inv_vs, self._s0,
                                                 self._s1, self._s2)
        return self.F

    def step_euler(self, v: float, h: float) -> float:
        """Explicit-Euler bristle update, for comparison only (unstable once s0 |v| h / g(v) > 2)."""
        r = v * self._inv_vs
        g = self._Fc + self._dF * math.exp(-r * r)
        zdot = v - self._s0 * abs(v) * self.z / g
        self.z = self.z + h * zdot
        self.zdot = zdot
        self.F = self._s0 * self.z + self._s1 * zdot + self._s2 * v
        return self.F

    def rhs(self, z: float, v: float) -> float:
        """Continuous bristle rate z' = v - s0 |v| z / g(v) (for reference integrators)."""
        r = v * self._inv_vs
        g = self._Fc + self._dF * math.exp(-r * r)
        return v - self._s0 * abs(v) * z / g
