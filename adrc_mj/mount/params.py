"""The MuJoCo telescope mount's parameters: the switches of the simulation around the MJCF
(``models/scene.xml``), and the axis parameters written into a copy of it (:mod:`adrc_mj.mount.mjcf`).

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

Nothing here imports MuJoCo: the linear study's commands, which read these parameters through the scenarios, do
not pay for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from adrc_mj.core.friction import LuGreParams
from adrc_mj.core.validation import check

__all__ = ["TORQUE_LIMIT", "model_path", "AxisParams", "DisturbanceParams", "EncoderParams", "ElevationHold",
           "Friction", "MountParams", "ELEVATION_FRICTION", "ENCODER_QUANTUM", "TAU_I_MAX"]

#: The azimuth actuator's torque limit (N m) wherever one must be finite (the env's normalised action, the
#: replay): an estimate for a direct-drive motor of this class. ``Mount`` itself defaults to no limit.
TORQUE_LIMIT = 50.0

#: 32-bit encoder quantum (rad).
ENCODER_QUANTUM = 2.0 * math.pi / 2**32

#: Elevation-axis LuGre parameters: the vertical-axis estimates scaled by 0.5 (smaller bearing and motor;
#: an estimate, nothing about the elevation axis is published).
ELEVATION_FRICTION = LuGreParams().scaled(0.5)

#: the most physics steps in a control period (a 1 us step at the 1 kHz loop)
MAX_SUBSTEPS = 1000

#: the slowest current loop (s): ten control periods; beyond, the "current loop" would be the slowest part of
#: the position loop, which no drive of this class is
TAU_I_MAX = 1e-2



def model_path(name: str = "scene.xml") -> Path:
    """Absolute path of ``adrc_mj/models/<name>`` (package data; in the source tree a link to ``models/``)."""
    path = Path(__file__).resolve().parent.parent / "models" / name
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in {path.parent}")
    return path


def check_that(cond: bool, msg: str) -> None:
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
        check_that(isinstance(self.lugre, LuGreParams), f"Friction.lugre must be a LuGreParams, got {self.lugre!r}")

    def params(self) -> LuGreParams | None:
        """The LuGre set that acts (None when disabled)."""
        if not self.enabled:
            return None
        p, k = self.lugre, self.level
        return LuGreParams(Fc=p.Fc * k, Fs=p.Fs * k, vs=p.vs, s0=p.s0 * k, s1=p.s1 * k, s2=p.s2 * self.viscous)


@dataclass(frozen=True)
class MountParams:
    """Every switch of the mount simulation.

    Ts : control period (s), default 1e-3.
    substeps : physics steps per control period (the model's timestep is ``Ts / substeps``); one RK4 step of 1 ms
        is converged (every Table 3 cell within 1 % of its value at four; docs/mount.md, "The physics step").
    friction_az, friction_el : each motor joint's LuGre friction (:class:`Friction`).
    disturbance : external torque on the azimuth motor (:class:`DisturbanceParams`).
    encoder : :class:`EncoderParams`.
    tau_i : current-loop time constant (s, up to :data:`TAU_I_MAX`) of a first-order lag between the (saturated)
        command and the motor torque; 0 (default) = off, 3e-4 = the estimated loop.
    delay : computation delay (s, 0 to Ts): each command reaches the current loop ``delay`` after its sample,
        the previous one held until then; 0 (default) = off.
    torque_limit : saturation of the azimuth torque command (N m), inf (default) = off, e.g. 50.
    torque_limit_el : saturation of the elevation's (N m), inf (default) = off.
    el_hold : :class:`ElevationHold`.
    axis : the vertical axis's :class:`AxisParams`, written into the model (default: the MJCF as authored).
    """

    Ts: float = 1e-3
    substeps: int = 1
    friction_az: Friction = field(default_factory=Friction)
    friction_el: Friction = field(default_factory=lambda: Friction(lugre=ELEVATION_FRICTION))
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    tau_i: float = 0.0
    delay: float = 0.0
    torque_limit: float = math.inf
    torque_limit_el: float = math.inf
    el_hold: ElevationHold = field(default_factory=ElevationHold)
    axis: AxisParams = field(default_factory=AxisParams)

    def __post_init__(self) -> None:
        check(self, "Ts", 1e-5, 1.0)  # s: a sampled controller from 100 kHz to 1 Hz
        check(self, "substeps", 1, MAX_SUBSTEPS, integer=True)
        check(self, "tau_i", 0, TAU_I_MAX)
        check(self, "delay", 0, self.Ts)
        check(self, "torque_limit", 0, strict=True, allow_inf=True)
        check(self, "torque_limit_el", 0, strict=True, allow_inf=True)
        for n, cls in (("friction_az", Friction), ("friction_el", Friction), ("disturbance", DisturbanceParams),
                       ("encoder", EncoderParams), ("el_hold", ElevationHold), ("axis", AxisParams)):
            v = getattr(self, n)
            check_that(isinstance(v, cls), f"MountParams.{n} must be a {cls.__name__}, got {type(v).__name__}")
