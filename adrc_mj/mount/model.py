"""The MuJoCo telescope mount's model and parameters: the MJCF (``models/scene.xml``), the switches of the
simulation around it, and the axis parameters written into a copy of it.

The MJCF is a two-axis gearless fork mount, each axis a two-mass system (motor rotor + a compliant hinge).
What the MJCF does not hold is a parameter dataclass here, used by :mod:`adrc_mj.mount.engine`, which every
physics substep writes, through ``data.ctrl`` and ``data.qfrc_applied``:

* azimuth motor joint ``az_motor``: motor torque (commanded torque, saturated, then optionally lagged by the
  current loop) + external disturbance ``A sin(omega t + phase)`` - LuGre friction;
* elevation motor joint ``el_motor``: a sampled PD holding the tube at ``q_ref`` (zenith) - LuGre friction.

The controller sees only the encoder of the azimuth motor joint (32-bit quantum, optional noise,
sub-divisional error and one-sample delay), sampled at the end of each control period; the commanded
torque is held (ZOH) over the period.

Sign conventions: all ``tau_*`` are torques *on* the azimuth rotor, so that over one period
``J q'' ~ tau_applied + tau_friction + tau_disturbance + (flexible coupling)``; ``tau_friction = -F_LuGre``.

Models: the MJCF is compiled once per file and cached privately; :func:`load_model` and :func:`model_for` hand
out copies, which the caller owns, so that nothing one run writes into its model reaches another.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from adrc_mj.core.friction import LuGreParams
from adrc_mj.core.validation import check

__all__ = ["TORQUE_LIMIT", "model_path", "load_model", "model_for", "apply_axis", "validate_model", "AxisParams",
           "DisturbanceParams", "EncoderParams", "ElevationHold", "Friction", "MountParams", "ELEVATION_FRICTION",
           "ENCODER_QUANTUM", "TAU_I_MAX"]

#: The azimuth actuator's torque limit (N m) wherever one must be finite (the env's normalised action, the
#: replay): an estimate for a direct-drive motor of this class. ``Mount`` itself defaults to no limit.
TORQUE_LIMIT = 50.0

#: 32-bit encoder quantum (rad).
ENCODER_QUANTUM = 2.0 * math.pi / 2**32

#: Elevation-axis LuGre parameters: the vertical-axis estimates scaled by 0.5 (smaller bearing and motor;
#: an estimate, nothing about the elevation axis is published).
ELEVATION_FRICTION = LuGreParams().scaled(0.5)

#: the slowest current loop (s): ten control periods; beyond, the "current loop" would be the slowest part of
#: the position loop, which no drive of this class is
TAU_I_MAX = 1e-2

#: the largest MJCF file read (the committed scene is 8 kB): /dev/zero or a huge file is refused unread
MAX_MJCF_BYTES = 2**24

_JOINTS = ("az_motor", "az_flex", "el_motor", "el_flex")


def model_path(name: str = "scene.xml") -> Path:
    """Absolute path of ``adrc_mj/models/<name>`` (package data; in the source tree a link to ``models/``)."""
    path = Path(__file__).resolve().parent.parent / "models" / name
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in {path.parent}")
    return path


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

    The defaults are the MJCF as authored: J = 30, load_share = 0.2, mode = 75, zeta = 0.03.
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
class Friction:
    """One axis's LuGre friction: the set ``lugre`` with its Coulomb, static and bristle torques (Fc, Fs, s0, s1)
    scaled by ``level`` and its viscous term (s2) by ``viscous``; ``enabled=False``: none.

    The mount's (``mount.friction_az``, ``mount.friction_el``) and the controller's model of it
    (``controller.friction_model``, for ``h_m_hat``) are each one of these, set apart: ``--set
    mount.friction_az.level=1.2`` makes the mount's friction 20 % stronger than the controller believes.
    """

    enabled: bool = True
    level: float = 1.0
    viscous: float = 1.0
    lugre: LuGreParams = field(default_factory=LuGreParams)

    def __post_init__(self) -> None:
        check(self, "level", 0, 1e3, strict=True)
        check(self, "viscous", 0, 1e3)
        _check(isinstance(self.lugre, LuGreParams), f"Friction.lugre must be a LuGreParams, got {self.lugre!r}")

    def params(self) -> LuGreParams | None:
        """The LuGre set that acts (None when disabled)."""
        if not self.enabled:
            return None
        p, k = self.lugre, self.level
        return LuGreParams(Fc=p.Fc * k, Fs=p.Fs * k, vs=p.vs, s0=p.s0 * k, s1=p.s1 * k, s2=p.s2 * self.viscous)


@dataclass(frozen=True)
class MountParams:
    """Every switch of the mount simulation.

    Ts : control period (s), default 1e-3; a positive integer multiple of the model timestep (0.5 ms).
    friction_az, friction_el : each motor joint's LuGre friction (:class:`Friction`).
    disturbance : external torque on the azimuth motor (:class:`DisturbanceParams`).
    encoder : :class:`EncoderParams`.
    tau_i : current-loop time constant (s, up to :data:`TAU_I_MAX`) of a first-order lag between the (saturated)
        command and the motor torque; 0 (default) = off, 3e-4 = the estimated loop.
    delay : computation delay (s, 0 to Ts): each command reaches the current loop ``delay`` after its sample,
        the previous one held until then; 0 (default) = off.
    torque_limit : saturation of the azimuth torque command (N m), inf (default) = off, e.g. 50.
    el_hold : :class:`ElevationHold`.
    axis : the vertical axis's :class:`AxisParams`, written into the model (default: the MJCF as authored).
    """

    Ts: float = 1e-3
    friction_az: Friction = field(default_factory=Friction)
    friction_el: Friction = field(default_factory=lambda: Friction(lugre=ELEVATION_FRICTION))
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    tau_i: float = 0.0
    delay: float = 0.0
    torque_limit: float = math.inf
    el_hold: ElevationHold = field(default_factory=ElevationHold)
    axis: AxisParams = field(default_factory=AxisParams)

    def __post_init__(self) -> None:
        check(self, "Ts", 0, strict=True)  # a multiple of the model timestep: checked by Mount
        check(self, "tau_i", 0, TAU_I_MAX)
        check(self, "delay", 0, self.Ts)
        check(self, "torque_limit", 0, strict=True, allow_inf=True)
        for n, cls in (("friction_az", Friction), ("friction_el", Friction), ("disturbance", DisturbanceParams),
                       ("encoder", EncoderParams), ("el_hold", ElevationHold), ("axis", AxisParams)):
            v = getattr(self, n)
            _check(isinstance(v, cls), f"MountParams.{n} must be a {cls.__name__}, got {type(v).__name__}")


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """A mount model compiled from an MJCF file (default :func:`model_path` ``("scene.xml")``) and checked: a
    copy that the caller owns (the compiled model is cached per file: compiling takes about 20 ms)."""
    return copy.copy(_compiled(path))


def _compiled(path: str | Path | None = None) -> mujoco.MjModel:
    """The cached compiled model of ``path``, shared: never handed out, never written."""
    path = Path(path).resolve() if path is not None else model_path()
    return _compile(path, path.stat().st_mtime_ns if path.is_file() else 0)


@functools.lru_cache(maxsize=16)
def _compile(path: Path, mtime_ns: int) -> mujoco.MjModel:
    if path.exists() and not path.is_file():  # a folder, a FIFO (MuJoCo would wait on it for ever), a device
        raise ValueError(f"mount model {str(path)!r} is not a regular file")
    if path.is_file() and path.stat().st_size > MAX_MJCF_BYTES:
        raise ValueError(f"mount model {str(path)!r} is {path.stat().st_size:,} bytes: no MJCF of a mount is "
                         f"larger than {MAX_MJCF_BYTES:,}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's compiler errors (e.g. negative inertia) are ValueErrors
        raise ValueError(f"invalid mount model {path}: {exc}") from exc
    validate_model(model, path)
    return model


def model_for(params: MountParams, path: str | Path | None = None) -> mujoco.MjModel:
    """A model for a simulation with ``params``, owned by the caller: the MJCF with ``params.axis`` written in."""
    model = load_model(path)
    apply_axis(model, params.axis, _compiled(path))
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
