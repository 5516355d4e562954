"""MuJoCo telescope mount for a sampled position controller on the vertical (azimuth) axis.

:class:`Mount` loads ``models/scene.xml`` (two-axis gearless fork mount, each axis a two-mass system:
motor rotor + a compliant hinge, vertical-axis mode 75 rad/s) and steps it at the control period
``Ts`` with ``Ts / timestep`` physics substeps.  Every substep it writes, through ``data.ctrl`` and
``data.qfrc_applied``:

* azimuth motor joint ``az_motor``: motor torque (commanded torque, saturated, then optionally lagged by the
  current loop) + external disturbance ``A sin(omega t + phase)`` - LuGre friction;
* elevation motor joint ``el_motor``: a sampled PD holding the tube at ``q_ref`` (zenith) - LuGre friction.

The controller sees only the encoder of the azimuth motor joint (32-bit quantum, optional noise,
sub-divisional error and one-sample delay), sampled at the end of each control period; the commanded
torque is held (ZOH) over the period.

Sign conventions: all ``tau_*`` are torques *on* the azimuth rotor, so that over one period
``J q'' ~ tau_applied + tau_friction + tau_disturbance + (flexible coupling)``; ``tau_friction = -F_LuGre``.
Per-period values (``tau_applied``, ``tau_friction``, ``tau_disturbance``, ``tau_el``) are means over the
physics substeps of the last control period: the zero-order-hold equivalents of what the rotor felt.

The physics, sensors and costs live in :mod:`adrc_mj.engine` (compiled, N simulations at once); this module
holds their parameters, the model loader and :class:`Mount`, the engine's one-simulation front.

Example
-------
>>> m = Mount()                 # defaults: friction, disturbance on; noise, delay, lag, limit off
>>> y = m.reset(seed=0)
>>> for k in range(1000):
...     y = m.step(-2e3 * y)    # any sampled control law: torque command from the encoder reading
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from .friction import LuGreParams
from .validation import check

__all__ = ["TORQUE_LIMIT", "model_path", "load_model", "model_for", "validate_model", "AxisParams",
           "DisturbanceParams", "EncoderParams", "ElevationHold", "MountParams", "Mount",
           "ELEVATION_FRICTION", "ENCODER_QUANTUM"]

#: The azimuth actuator's torque limit (N m) wherever one must be finite (the env's normalised action, the
#: replay): an estimate for a direct-drive motor of this class. ``Mount`` itself defaults to no limit.
TORQUE_LIMIT = 50.0

#: 32-bit encoder quantum (rad).
ENCODER_QUANTUM = 2.0 * math.pi / 2**32

#: Elevation-axis LuGre parameters: the vertical-axis estimates scaled by 0.5 (smaller bearing and motor;
#: an estimate, nothing about the elevation axis is published).
ELEVATION_FRICTION = LuGreParams().scaled(0.5)

_JOINTS = ("az_motor", "az_flex", "el_motor", "el_flex")


def model_path(name: str = "scene.xml") -> Path:
    """Absolute path of ``adrc_mj/models/<name>`` (package data; in the source tree a link to ``models/``)."""
    path = Path(__file__).resolve().parent / "models" / name
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in {path.parent}")
    return path


_default_model_path = model_path  # Mount's argument of the same name shadows the function


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ValueError(msg)


@dataclass(frozen=True)
class DisturbanceParams:
    """External torque ``amplitude * sin(omega * t + phase)`` (N m) on the azimuth motor; ``load_share`` of it
    acts on the load (fork and tube) instead, past the compliance (0: all on the motor, 1: all on the load).

    Defaults: 0.2 N m at 46.9 rad/s on the motor side, the oscillation seen in the paper's experiment (source
    unknown; the amplitude is an estimate).
    """

    enabled: bool = True
    amplitude: float = 0.2
    omega: float = 46.9
    phase: float = 0.0
    load_share: float = 0.0

    def __post_init__(self) -> None:
        check(self, "amplitude", 0)
        check(self, "omega")
        check(self, "phase")
        check(self, "load_share", 0, 1)


@dataclass(frozen=True)
class EncoderParams:
    """Azimuth encoder: reading = quantise(q + noise + subdiv_amplitude sin(2 pi q / subdiv_period)).

    * ``bits`` = 32: quantum 2 pi / 2^32 = 1.46e-9 rad, rounding to nearest (|error| <= quantum / 2).
    * ``noise_std`` (rad, white Gaussian, per sample): default 0 (off): the paper found its experiment
      consistent with noise-free simulation; about 5e-8 rad is a plausible value to switch on.
    * ``subdiv_amplitude`` (rad), ``subdiv_period`` (rad): sub-divisional (interpolation) error, periodic in
      the scale's line pitch; default off; the default period is one line of a 2^15-line scale.
    * ``delay``: if True the controller receives the previous sample (one-sample delay).
    """

    bits: int = 32
    noise_std: float = 0.0
    subdiv_amplitude: float = 0.0
    subdiv_period: float = 2.0 * math.pi / 2**15
    delay: bool = False

    def __post_init__(self) -> None:
        check(self, "bits", 1, 52, integer=True)
        check(self, "noise_std", 0)
        check(self, "subdiv_amplitude", 0)
        check(self, "subdiv_period", 0, strict=True)

    @property
    def quantum(self) -> float:
        """Encoder resolution 2 pi / 2^bits (rad)."""
        return 2.0 * math.pi / 2**self.bits


@dataclass(frozen=True)
class ElevationHold:
    """Sampled PD on ``el_motor`` holding the tube at ``q_ref`` (rad from zenith), at the control rate.

    ``tau_el = kp (q_ref - q_el) - kd q_el'`` from the true elevation motor state, held over the period.
    Defaults: kp = 1.28e4 N m/rad, kd = 448 N m s/rad, i.e. J_el w^2 and 2 zeta w J_el for J_el = 8 kg m^2,
    w = 40 rad/s, zeta = 0.7: a rigid-body bandwidth well below the 115 rad/s elevation mode and the
    500 Hz Nyquist rate; the gravity imbalance (1.18 N m at zenith) leaves a static error of ~1e-4 rad.
    """

    enabled: bool = True
    kp: float = 1.28e4
    kd: float = 448.0
    q_ref: float = 0.0

    def __post_init__(self) -> None:
        check(self, "kp", 0)
        check(self, "kd", 0)
        check(self, "q_ref")


@dataclass(frozen=True)
class AxisParams:
    """The vertical axis as a two-mass system, written into the model over the MJCF's values.

    * ``J``: total inertia about the vertical axis, tube at zenith (kg m^2); the controller's J_hat stays 30.
    * ``load_share``: the load's part of it (fork and tube, past the compliance), ``J_load = load_share J``.
    * ``mode``: the free mode (rad/s), ``mode^2 = k (J_rotor + J_load) / (J_rotor J_load)``, which sets the
      compliance's stiffness ``k``.
    * ``zeta``: its damping ratio, ``c = 2 zeta sqrt(k J_rotor J_load / J)``.

    The MJCF as authored is J = 30.0, load_share = 0.2, mode = 75, zeta = 0.03 (``MountParams.axis = None``).
    """

    J: float = 30.0
    load_share: float = 0.2
    mode: float = 75.0
    zeta: float = 0.03

    def __post_init__(self) -> None:
        check(self, "J", 0, strict=True)
        check(self, "load_share", 0.14, 0.95)  # the fork's own parts carry 4.03 kg m^2 of the load at J = 30
        check(self, "mode", 0, strict=True)
        check(self, "zeta", 0)


@dataclass(frozen=True)
class MountParams:
    """Every switch of the mount simulation.

    Ts : control period (s), default 1e-3; a positive integer multiple of the model timestep (0.5 ms).
    friction_az, friction_el : LuGre parameters of each motor joint, or None for no friction.
    disturbance : external torque on the azimuth motor (:class:`DisturbanceParams`).
    encoder : :class:`EncoderParams`.
    tau_i : current-loop time constant (s) of a first-order lag between the (saturated) command and the
        motor torque; 0 (default) = off, 3e-4 = the estimated loop.
    delay : computation delay (s, 0 to Ts): each command reaches the current loop ``delay`` after its sample,
        the previous one held until then; 0 (default) = off.
    torque_limit : saturation of the azimuth torque command (N m), inf (default) = off, e.g. 50.
    el_hold : :class:`ElevationHold`.
    axis : :class:`AxisParams` written into the model, or None (default) for the MJCF as authored.
    """

    Ts: float = 1e-3
    friction_az: LuGreParams | None = field(default_factory=LuGreParams)
    friction_el: LuGreParams | None = ELEVATION_FRICTION
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    tau_i: float = 0.0
    delay: float = 0.0
    torque_limit: float = math.inf
    el_hold: ElevationHold = field(default_factory=ElevationHold)
    axis: AxisParams | None = None

    def __post_init__(self) -> None:
        check(self, "Ts", 0, strict=True)  # a multiple of the model timestep: checked by Mount
        check(self, "tau_i", 0)
        check(self, "delay", 0, self.Ts)
        check(self, "torque_limit", 0, strict=True, allow_inf=True)
        for n, cls in (("friction_az", LuGreParams), ("friction_el", LuGreParams),
                       ("disturbance", DisturbanceParams), ("encoder", EncoderParams),
                       ("el_hold", ElevationHold), ("axis", AxisParams)):
            v = getattr(self, n)
            if v is None and (n.startswith("friction") or n == "axis"):
                continue
            _check(isinstance(v, cls), f"MountParams.{n} must be a {cls.__name__}, got {type(v).__name__}")


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (default :func:`model_path` ``("scene.xml")``) and check it is a mount model.

    The compiled model is cached per file (compiling takes about 20 ms, a fifth of a 20 s replay) and shared:
    simulations read it and never write it; copy it (``copy.copy``) to change a parameter."""
    path = Path(path).resolve() if path is not None else _default_model_path()
    return _load_model(path, path.stat().st_mtime_ns if path.is_file() else 0)


@functools.lru_cache(maxsize=16)
def _load_model(path: Path, mtime_ns: int) -> mujoco.MjModel:
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's compiler errors (e.g. negative inertia) are ValueErrors
        raise ValueError(f"invalid mount model {path}: {exc}") from exc
    validate_model(model, path)
    return model


def model_for(params: MountParams, path: str | Path | None = None) -> mujoco.MjModel:
    """The model of a simulation with ``params``: the MJCF (cached), with ``params.axis`` written into a copy."""
    base = load_model(path)
    if params.axis is None:
        return base
    return _axis_model(base, params.axis)


@functools.lru_cache(maxsize=256)
def _axis_model(base: mujoco.MjModel, axis: AxisParams) -> mujoco.MjModel:
    model = copy.copy(base)
    apply_axis(model, axis, base)
    return model


def apply_axis(model: mujoco.MjModel, axis: AxisParams, base: mujoco.MjModel) -> None:
    """Write ``axis`` into ``model`` (a copy of ``base``): the rotor's and the fork's vertical inertias and the
    compliance's stiffness and damping. Inertias are measured on ``base`` with ``mj_fullM`` (tube at zenith)."""
    d = mujoco.MjData(base)
    mujoco.mj_resetDataKeyframe(base, d, 0) if base.nkey else mujoco.mj_resetData(base, d)
    mujoco.mj_forward(base, d)
    M = np.zeros((base.nv, base.nv))
    mujoco.mj_fullM(base, d, M)
    jnt = {j: mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_JOINT, j) for j in ("az_motor", "az_flex")}
    i_m, i_f = int(base.jnt_dofadr[jnt["az_motor"]]), int(base.jnt_dofadr[jnt["az_flex"]])
    J_load_now, J_all_now = M[i_f, i_f], M[i_m, i_m]
    J_load = axis.load_share * axis.J
    J_rotor = axis.J - J_load
    rotor = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "az_rotor")
    fork = mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "fork")
    model.body_inertia[rotor, 2] = base.body_inertia[rotor, 2] + J_rotor - (J_all_now - J_load_now)
    izz = base.body_inertia[fork, 2] + J_load - J_load_now
    _check(izz > 0.0, f"axis.load_share={axis.load_share!r} at J={axis.J!r} leaves the fork no inertia of its own")
    model.body_inertia[fork, 2] = izz
    model.body_inertia[fork, :2] = np.maximum(base.body_inertia[fork, :2], 0.5 * izz)  # a physical body
    k = axis.mode**2 * J_rotor * J_load / axis.J
    model.jnt_stiffness[jnt["az_flex"]] = k
    model.dof_damping[i_f] = 2.0 * axis.zeta * math.sqrt(k * J_rotor * J_load / axis.J)


def validate_model(m: mujoco.MjModel, name="<given MjModel>") -> None:
    """The joints, actuators and physical values the engine relies on; ValueError naming what is wrong."""
    for j in _JOINTS:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        _check(i >= 0, f"mount model {name} has no joint named {j!r}")
        _check(m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE, f"joint {j!r} must be a hinge")
    for j in ("az_flex", "el_flex"):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        _check(m.jnt_stiffness[i] > 0.0, f"joint {j!r} needs a positive stiffness, got {m.jnt_stiffness[i]}")
        _check(m.dof_damping[m.jnt_dofadr[i]] >= 0.0, f"joint {j!r} needs a non-negative damping")
    for b in range(1, m.nbody):
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        _check(m.body_mass[b] > 0.0, f"body {body!r}: mass must be positive, got {m.body_mass[b]}")
        _check(bool(np.all(m.body_inertia[b] > 0.0)),
               f"body {body!r}: principal inertias must be positive, got {m.body_inertia[b].tolist()}")
    _check(m.opt.timestep > 0.0, f"model timestep must be positive, got {m.opt.timestep}")
    for actuator in ("az", "el"):
        _check(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator) >= 0,
               f"mount model {name} has no actuator named {actuator!r}")


class Mount:
    """The mount, stepped at the control period: one simulation of :class:`adrc_mj.engine.MountEngine`.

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
    :class:`adrc_mj.engine.SimulationFailed`.
    """

    def __init__(self, params: MountParams | None = None, model_path: str | Path | None = None,
                 model: mujoco.MjModel | None = None, data: mujoco.MjData | None = None) -> None:
        from .engine import STATE, MountEngine
        from .scenarios import MountScenario

        self.params = MountParams() if params is None else params
        _check(isinstance(self.params, MountParams),
               f"params must be a MountParams, got {type(self.params).__name__}")
        if model is None:
            model = load_model(model_path)
            self.model_file = Path(model_path) if model_path is not None else _default_model_path()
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
        from .engine import SimulationFailed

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
