"""The mount stepped by hand at the control period: :class:`Mount`, one simulation of the engine.

For a controller of the caller's own (any sampled law from the encoder reading); the ADR controller's replay is
:mod:`adrc_mj.mount.replay`, the gymnasium env :mod:`adrc_mj.envs`. Per-period values (``tau_applied``,
``tau_friction``, ``tau_disturbance``, ``tau_el``) are means over the physics substeps of the last control period:
the zero-order-hold equivalents of what the rotor felt (signs: :mod:`adrc_mj.mount.params`).

Example
-------
>>> m = Mount()                 # defaults: friction, disturbance on; noise, delay, lag, limit off
>>> y = m.reset(seed=0)
>>> for k in range(1000):
...     y = m.step(-2e3 * y)    # any sampled control law: torque command from the encoder reading
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco

from adrc_mj.mount.engine import MountEngine, SimulationFailed
from adrc_mj.mount.layout import STATE
from adrc_mj.mount.params import MountParams, model_path
from adrc_mj.mount.mjcf import load_model
from adrc_mj.mount.scenario import MountScenario

__all__ = ["Mount"]


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ValueError(msg)


_default_path = model_path  # Mount's argument of the same name shadows the function


class Mount:
    """The mount, stepped at the control period: one simulation of :class:`adrc_mj.mount.engine.MountEngine`.

    Parameters
    ----------
    params : :class:`MountParams` (defaults if None).
    model_path : MJCF file (scene or mount); default :func:`model_path` ``("scene.xml")``.
    model, data : an ``MjModel`` and ``MjData`` owned by someone else (the gymnasium env) instead of a file.

    Attributes after :meth:`step` (see the module docstring for signs and averaging)
    -------------------------------------------------------------------------------
    t : time at the end of the last period (s).
    y : encoder reading returned by the last step / reset (rad).
    tau_cmd, tau_sat : last command, and after saturation (N m).
    tau_applied : mean motor torque over the last period, after saturation and current lag (N m):
        what an observer should be fed.
    tau_friction, tau_disturbance : mean friction / disturbance torque on the azimuth rotor (N m).
    tau_el : mean elevation holding torque (N m).
    q, dq : true azimuth motor angle (rad) and velocity (rad/s); ``q_load``: tube azimuth (motor + flex).
    q_el : elevation motor angle (rad from zenith).

    A MuJoCo warning (MuJoCo then resets the state) makes :meth:`step` raise
    :class:`adrc_mj.mount.engine.SimulationFailed`.
    """

    def __init__(self, params: MountParams | None = None, model_path: str | Path | None = None,
                 model: mujoco.MjModel | None = None, data: mujoco.MjData | None = None) -> None:
        self.params = MountParams() if params is None else params
        _check(isinstance(self.params, MountParams),
               f"params must be a MountParams, got {type(self.params).__name__}")
        if model is None:
            model = load_model(model_path)
            self.model_file = Path(model_path) if model_path is not None else _default_path()
        else:
            self.model_file = model_path or "<given MjModel>"
        self.engine = MountEngine([MountScenario(mount=self.params)], model=model,
                                  datas=None if data is None else [data], stop_on_divergence=False)
        self.model, self.data = self.engine.models[0], self.engine.datas[0]
        self.h, self.n_substeps, self.Ts = self.engine.h, self.engine.n_substeps, self.params.Ts
        self._qa_az, self._qa_azf = self.engine.qa["az_motor"], self.engine.qa["az_flex"]
        self._qa_el, self._i_az = self.engine.qa["el_motor"], self.engine.dof["az_motor"]
        self._S, self._cols = self.engine.S[0], STATE

    def reset(self, seed: int | None = None, q0: float = 0.0) -> float:
        """Tube at zenith at rest, azimuth motor at ``q0`` (rad), elevation compliance pre-deflected by
        gravity (static equilibrium), bristles relaxed, torques zero, time 0; returns the encoder reading.
        ``seed`` seeds the numpy Generator used for encoder noise."""
        _check(isinstance(q0, (int, float)) and math.isfinite(q0), f"q0={q0!r} is not allowed: a finite number")
        self.engine.reset(seeds=[seed], q0=float(q0))
        return self.y

    def step(self, tau_cmd: float, tau_el: float | None = None) -> float:
        """Apply the azimuth torque command ``tau_cmd`` (N m, held over one control period) and return the
        encoder reading at the end of the period (or the previous one with ``encoder.delay``).

        ``tau_el`` commands the elevation motor directly (saturated at the same limit) instead of the
        elevation hold; :attr:`y_el` then reads its encoder."""
        tau_cmd = float(tau_cmd)
        if not math.isfinite(tau_cmd):
            raise ValueError(f"torque command must be finite, got {tau_cmd!r}")
        if tau_el is not None:
            tau_el = float(tau_el)
            if not math.isfinite(tau_el):
                raise ValueError(f"elevation torque command must be finite, got {tau_el!r}")
        if self.engine.failure(0) is not None:
            raise SimulationFailed(f"the mount cannot step: {self.engine.failure(0)}; reset it first")
        self.engine.step([tau_cmd], None if tau_el is None else [tau_el])
        if self.engine.failure(0) is not None:
            raise SimulationFailed(f"mount simulation: {self.engine.failure(0)}")
        return self.y

    # ------------------------------------------------------------------ read-outs
    def _state(name):  # noqa: N805 - a property over the engine's state row
        return property(lambda self: float(self._S[self._cols[name]]), doc=f"Engine state {name!r}.")

    t = _state("t")
    y = _state("y")
    y_el = _state("y_el")
    tau_cmd = _state("tau_cmd")
    tau_sat = _state("tau_sat")
    tau_applied = _state("tau_applied")
    tau_friction = _state("tau_friction")
    tau_disturbance = _state("tau_disturbance")
    tau_el = _state("tau_el")
    del _state

    @property
    def q(self) -> float:
        """True azimuth motor angle (rad)."""
        return float(self.data.qpos[self._qa_az])

    @property
    def dq(self) -> float:
        """True azimuth motor velocity (rad/s)."""
        return float(self.data.qvel[self._i_az])

    @property
    def q_load(self) -> float:
        """Azimuth of the load (fork and tube): motor angle + flex deflection (rad)."""
        return float(self.data.qpos[self._qa_az] + self.data.qpos[self._qa_azf])

    @property
    def q_el(self) -> float:
        """Elevation motor angle from zenith (rad)."""
        return float(self.data.qpos[self._qa_el])

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counters that are non-zero (empty when the run was clean)."""
        out = {}
        for i in range(len(self.data.warning)):
            cnt = int(self.data.warning[i].number)
            if cnt:
                out[mujoco.mjtWarning(i).name] = cnt
        return out
