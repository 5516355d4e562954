"""Named scenarios (paper section 5) as small dataclasses, with dotted-key overrides.

``sim-clean`` and ``sim-noisy`` are the paper's two simulation scenarios. Each parameter group is a frozen
dataclass that validates itself, so a bad value fails where it is set and the error names its key.

Measurement noise: the paper prints "white noise of variance 1e-5" but gives no sample time, and no sample time
reproduces Table 2 with that variance (ESO n=3's J_u comes out 40x to 2000x too large). Gaussian samples of
variance 1e-8 held for 10 ms reproduce all six rows within 5 %: that is ``sim-noisy``. The printed reading,
variance 1e-5 held for 1 ms, is kept as ``sim-noisy-printed``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from .controller import Controller
from .friction import LuGreParams
from .mount import AxisParams, MountParams
from .validation import check


@dataclass(frozen=True)
class Plant:
    """Linear plant ``J q'' + a1 q' + a0 q + tau* = tau``; the paper's 1/(s+1)^2 is J=1, a1=2, a0=1."""

    J: float = 1.0
    a1: float = 2.0
    a0: float = 1.0

    def __post_init__(self):
        check(self, "J", 0, strict=True)
        check(self, "a1")
        check(self, "a0")


@dataclass(frozen=True)
class Reference:
    """A step of ``amplitude`` at ``step_time`` through ``1/(tau s + 1)^order``; q_d and its derivatives are
    read from the filter's states, so q_d is C^(order-1)."""

    amplitude: float = 1.0
    step_time: float = 7.5
    tau: float = 0.5
    order: int = 5

    def __post_init__(self):
        check(self, "amplitude")
        check(self, "tau", 0, strict=True)
        check(self, "step_time", 0)
        check(self, "order", 3, integer=True)  # q_d'' must be continuous


@dataclass(frozen=True)
class Disturbance:
    """External torque ``tau* = amplitude sin(omega t)`` for ``t >= start`` (switched on, not restarted)."""

    amplitude: float = 2.5
    omega: float = 15.0
    start: float = 5.0

    def __post_init__(self):
        check(self, "amplitude")
        check(self, "omega")
        check(self, "start", 0)


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise on q: samples of ``variance`` held for ``hold`` seconds."""

    variance: float = 0.0
    hold: float = 0.01

    def __post_init__(self):
        check(self, "variance", 0)
        check(self, "hold", 0, strict=True)


@dataclass(frozen=True)
class ObserverParams:
    """Parameters shared by the observers of a scenario (``omega_o`` is chosen per observer)."""

    omega_r: float = 15.0

    def __post_init__(self):
        check(self, "omega_r", 0, strict=True)


@dataclass(frozen=True)
class LinearScenario:
    """The paper's simulation study: the linear plant under the ADR controller, propagated exactly."""

    name: str = "sim-clean"
    T: float = 20.0
    dt: float = 1e-3  # output grid; the propagation is exact, and the costs refine dt to the loop's fastest mode
    plant: Plant = field(default_factory=Plant)
    reference: Reference = field(default_factory=Reference)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise: Noise = field(default_factory=Noise)
    controller: Controller = field(default_factory=Controller)
    observer: ObserverParams = field(default_factory=ObserverParams)

    def __post_init__(self):
        check(self, "T", 0, strict=True)
        check(self, "dt", 0, self.T, strict=True)


@dataclass(frozen=True)
class SineReference:
    """``q_d = amplitude sin(omega t)``: the experiment's slow tracking task (2.89e-4 sin(0.4 pi t))."""

    amplitude: float = 2.89e-4
    omega: float = 0.4 * math.pi

    def __post_init__(self):
        check(self, "amplitude")
        check(self, "omega", 0, strict=True)

    def at(self, t: float) -> tuple[float, float, float]:
        """q_d, q_d', q_d'' at time t."""
        s, c = math.sin(self.omega * t), math.cos(self.omega * t)
        return self.amplitude * s, self.amplitude * self.omega * c, -self.amplitude * self.omega**2 * s


@dataclass(frozen=True)
class MountScenario:
    """The paper's experiment replayed on the MuJoCo mount (vertical axis; elevation held upward).

    The paper does not give the experiment's kp, kd; we keep its simulation's ``kp = kd = 4`` (error poles at
    -2 rad/s, double), with which the costs come out at the paper's size and ordering. The observer's ``f_hat``
    then does nearly all the work, and the loop leans on ``h_m_hat``: the README's table shows a 10 % friction-model
    error costing 13-27x in J_e, where ``kp = 100, kd = 20`` tolerates it. The controller switches on at
    ``t_on = 0``: the run starts at rest on the reference, so there is no initial error to cause peaking.
    ``h_m_hat`` is the controller's LuGre model (``friction_model``; None: the plant's own ``mount.friction_az``)
    on the estimated velocity, scaled by ``friction_scale``. Costs are taken over ``t >= t_from`` as in the
    paper's plots.
    """

    name: str = "mount"
    T: float = 20.0
    t_from: float = 5.0
    reference: SineReference = field(default_factory=SineReference)
    controller: Controller = field(default_factory=lambda: Controller(kp=4.0, kd=4.0, J_hat=30.0, t_on=0.0))
    observer: ObserverParams = field(default_factory=lambda: ObserverParams(omega_r=46.9))
    model_friction: bool = True
    friction_scale: float = 1.0
    mount: MountParams = field(default_factory=MountParams)
    friction_model: LuGreParams | None = None

    def __post_init__(self):
        check(self, "T", 0, strict=True)
        check(self, "friction_scale", 0, strict=True)
        check(self, "t_from", 0, self.T - 1e-9)  # the cost window t >= t_from must not be empty

    @property
    def divergence_limit(self) -> float:
        """|e| beyond which a run counts as diverged: ten times the reference amplitude (at least 1 mrad)."""
        return max(10.0 * abs(self.reference.amplitude), 1e-3)


@dataclass(frozen=True)
class Unknown:
    """One parameter of the experiment that the paper does not give: its nominal value, physical bounds, the
    prior's width (in the fitted coordinate: log for ``log=True``, else the value itself) and why."""

    nominal: float
    low: float
    high: float
    prior: float
    log: bool
    reason: str


#: Every parameter of the experiment's replay that the paper does not give (issue 10), with its bounds and prior.
UNKNOWNS = {
    "J": Unknown(30.0, 27.0, 33.0, 0.05, True,
                 "total vertical inertia (kg m^2): the authors identified J_hat = 30; an identification of a large "
                 "mount is good to about 10 %"),
    "load_share": Unknown(0.2, 0.16, 0.6, 0.5, True,
                          "share of the inertia past the compliance (fork and tube): at least the fork's own parts "
                          "(4.03 kg m^2, 0.15 of the least J); a direct-drive rotor and turntable usually carry "
                          "most of a fork mount's azimuth inertia"),
    "mode": Unknown(75.0, 40.0, 150.0, 0.5, True,
                    "free (two-mass) mode of the vertical axis (rad/s): 6-24 Hz brackets 0.5 m class fork mounts; "
                    "the paper's 75 rad/s is a closed-loop error peak, not this mode"),
    "zeta": Unknown(0.03, 0.005, 0.2, 1.0, True,
                    "damping ratio of that mode: 0.5-5 % is usual for bolted steel structures, up to 20 % with "
                    "bearing and cable damping"),
    "dist_amplitude": Unknown(0.2, 0.02, 2.0, 1.0, True,
                              "amplitude of the 46.9 rad/s disturbance (N m): its source is unknown; 1-100 % of "
                              "the Coulomb friction torque"),
    "dist_load_share": Unknown(0.0, 0.0, 1.0, 0.5, False,
                               "share of the disturbance that acts on the load (past the compliance) rather than "
                               "on the motor: 0 for motor torque ripple, 1 for wind or tube-mounted machinery"),
    "noise_std": Unknown(0.0, 0.0, 5e-8, 2.5e-8, False,
                         "encoder noise (rad RMS): the paper found the experiment consistent with noise-free "
                         "simulation; a 32-bit encoder's quantum is 1.5e-9 rad, interpolation noise rarely tops "
                         "5e-8"),
    "delay": Unknown(0.0, 0.0, 1.0, 0.5, False,
                     "computation delay as a fraction of the 1 ms sample: 0 for a command applied at once, 1 for a "
                     "full sample of computation and communication"),
    "tau_i": Unknown(0.0, 0.0, 1e-3, 5e-4, False,
                     "current-loop time constant (s): the paper calls the current loop much faster than the "
                     "mechanics and neglects it; a PI current loop of a large torque motor closes within 1 ms"),
    "friction_level": Unknown(1.0, 0.7, 1.4, 0.15, True,
                              "the mount's Coulomb, static and bristle friction relative to the controller's LuGre "
                              "model: a model identified on another day is good to about 20 %"),
    "friction_viscous": Unknown(1.0, 0.3, 3.0, 0.5, True,
                                "the mount's viscous friction relative to the model's s2: at 3.6e-4 rad/s it is "
                                "hard to identify, so a factor of 3 either way"),
    "kp": Unknown(4.0, 1.0, 400.0, 1.5, True,
                  "the experiment's kp (unpublished): error poles from 1 to 20 rad/s, below the 46.9 rad/s "
                  "disturbance and the observers; nominal the paper's simulation value"),
    "kd": Unknown(4.0, 1.0, 40.0, 1.0, True,
                  "the experiment's kd (unpublished), same reasoning; nominal the paper's simulation value"),
}


@dataclass(frozen=True)
class MountUnknowns:
    """Values of :data:`UNKNOWNS` (defaults: the nominal values); :meth:`scenario` writes them into the
    hand-estimated mount. The controller keeps the nominal LuGre model; the plant's friction is that model
    perturbed by ``friction_level`` and ``friction_viscous``."""

    J: float = UNKNOWNS["J"].nominal
    load_share: float = UNKNOWNS["load_share"].nominal
    mode: float = UNKNOWNS["mode"].nominal
    zeta: float = UNKNOWNS["zeta"].nominal
    dist_amplitude: float = UNKNOWNS["dist_amplitude"].nominal
    dist_load_share: float = UNKNOWNS["dist_load_share"].nominal
    noise_std: float = UNKNOWNS["noise_std"].nominal
    delay: float = UNKNOWNS["delay"].nominal
    tau_i: float = UNKNOWNS["tau_i"].nominal
    friction_level: float = UNKNOWNS["friction_level"].nominal
    friction_viscous: float = UNKNOWNS["friction_viscous"].nominal
    kp: float = UNKNOWNS["kp"].nominal
    kd: float = UNKNOWNS["kd"].nominal

    def __post_init__(self):
        for name, u in UNKNOWNS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not u.low <= value <= u.high:
                raise ValueError(f"unknown {name}={value!r} is not allowed: within its physical bounds "
                                 f"[{u.low:g}, {u.high:g}] ({u.reason})")

    def scenario(self, base: "MountScenario | None" = None) -> "MountScenario":
        """``base`` (default: the hand-estimated mount) with these values."""
        base = base if base is not None else SCENARIOS["mount-estimated"]
        model = base.friction_model or base.mount.friction_az
        plant = dataclasses.replace(model, Fc=model.Fc * self.friction_level, Fs=model.Fs * self.friction_level,
                                    s0=model.s0 * self.friction_level, s1=model.s1 * self.friction_level,
                                    s2=model.s2 * self.friction_viscous)
        m = base.mount
        mount = dataclasses.replace(
            m, axis=AxisParams(J=self.J, load_share=self.load_share, mode=self.mode, zeta=self.zeta),
            disturbance=dataclasses.replace(m.disturbance, amplitude=self.dist_amplitude,
                                            load_share=self.dist_load_share),
            encoder=dataclasses.replace(m.encoder, noise_std=self.noise_std), delay=self.delay * m.Ts,
            tau_i=self.tau_i, friction_az=plant)
        return dataclasses.replace(base, mount=mount, friction_model=model,
                                   controller=dataclasses.replace(base.controller, kp=self.kp, kd=self.kd))

    def vector(self) -> "np.ndarray":
        """The values in the fitted coordinates (log where :data:`UNKNOWNS` says so), in :data:`UNKNOWNS` order."""
        import numpy as np

        return np.array([math.log(getattr(self, n)) if u.log else getattr(self, n) for n, u in UNKNOWNS.items()])

    @classmethod
    def from_vector(cls, x) -> "MountUnknowns":
        return cls(**{n: float(math.exp(v) if u.log else v) for (n, u), v in zip(UNKNOWNS.items(), x)})


SCENARIOS = {
    "sim-clean": LinearScenario(),
    "sim-noisy": LinearScenario(name="sim-noisy", noise=Noise(variance=1e-8, hold=0.01)),
    "sim-noisy-printed": LinearScenario(name="sim-noisy-printed", noise=Noise(variance=1e-5, hold=1e-3)),
    "mount-estimated": MountScenario(name="mount-estimated"),
}


def load_identified(path) -> MountScenario:
    """The mount scenario of an identification file (``adrc-mj identify --out``; ``models/identified.json`` is the
    committed fit): the hand-estimated mount with the file's ``unknowns``."""
    import json
    from pathlib import Path

    try:
        data = json.loads(Path(path).read_text())
        values = data["unknowns"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not an identification file with an 'unknowns' table ({err})") from None
    if not isinstance(values, dict) or set(values) - set(UNKNOWNS):
        raise ValueError(f"{path}: 'unknowns' must map names of {', '.join(UNKNOWNS)} to numbers")
    scn = MountUnknowns(**values).scenario(SCENARIOS["mount-estimated"])
    return dataclasses.replace(scn, name="mount")


def _identified() -> MountScenario:
    """``mount``: the committed identification where the package has one, else the hand-estimated mount."""
    from .mount import model_path

    try:
        path = model_path("identified.json")
    except FileNotFoundError:
        return MountScenario()
    return load_identified(path)


SCENARIOS["mount"] = _identified()


def _parse(value, current, key):
    if isinstance(current, bool):
        text = str(value).strip().lower()
        if text in ("1", "true", "on", "yes"):
            return True
        if text in ("0", "false", "off", "no"):
            return False
        raise ValueError(f"override {key}={value!r}: expected true or false")
    if not isinstance(current, (int, float)):
        raise ValueError(f"override {key}: not a numeric parameter")
    if isinstance(value, bool):  # float(True) is 1.0: a flag given for a number is a mistake, not a 1
        raise ValueError(f"override {key}={value!r}: expected a number, not a bool")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"override {key}={value!r}: expected a number") from None
    if isinstance(current, int):
        if not number.is_integer():
            raise ValueError(f"override {key}={value!r}: expected an integer")
        return int(number)
    return number


def with_overrides(scenario, overrides: dict | None):
    """Return ``scenario`` with dotted keys replaced, e.g. ``{"disturbance.amplitude": 3.0, "T": 10}``.

    Values may be strings (from the command line). All keys of one parameter group are replaced together, so
    ``{"T": 1, "t_from": 0}`` is checked as a whole. An unknown key or a bad value raises ValueError naming it.
    """
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ValueError(f"overrides={overrides!r} is not allowed: a dict of dotted keys to values, e.g. "
                         f"{{'T': 10, 'disturbance.amplitude': 3}}")
    tree: dict = {}
    for key, value in (overrides or {}).items():
        node, branch = scenario, tree
        path = str(key).split(".")
        for part in path[:-1]:
            node = getattr(node, part) if part in _fields(node) else None
            if not dataclasses.is_dataclass(node):
                raise ValueError(f"unknown override key {key!r}; known keys: {', '.join(override_keys(scenario))}")
            branch = branch.setdefault(part, {})
        leaf = path[-1]
        if leaf not in _fields(node) or dataclasses.is_dataclass(getattr(node, leaf)) or leaf == "name":
            raise ValueError(f"unknown override key {key!r}; known keys: {', '.join(override_keys(scenario))}")
        branch[leaf] = (key, _parse(value, getattr(node, leaf), key))
    return _replace(scenario, tree)


def _replace(node, tree: dict):
    changes = {name: _replace(getattr(node, name), sub) if isinstance(sub, dict) else sub[1]
               for name, sub in tree.items()}
    if not changes:
        return node
    try:
        return dataclasses.replace(node, **changes)
    except ValueError as err:
        keys = ", ".join(f"{sub[0]}={sub[1]!r}" for sub in tree.values() if isinstance(sub, tuple))
        raise ValueError(f"override {keys}: {err}" if keys else str(err)) from None


def _fields(obj):
    return {f.name for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) else set()


def override_keys(scenario, prefix: str = "") -> list[str]:
    """All dotted keys that :func:`with_overrides` accepts for ``scenario``."""
    keys = []
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        if dataclasses.is_dataclass(value):
            keys += override_keys(value, f"{prefix}{f.name}.")
        elif f.name != "name":
            keys.append(prefix + f.name)
    return keys


def get_scenario(name, overrides: dict | None = None):
    """A named scenario (or a scenario object) with ``overrides`` applied."""
    if isinstance(name, str):
        if name not in SCENARIOS:
            raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
        name = SCENARIOS[name]
    elif not isinstance(name, (LinearScenario, MountScenario)):
        raise ValueError(f"scenario={name!r} is not allowed: a scenario name ({', '.join(SCENARIOS)}) or a "
                         f"LinearScenario / MountScenario")
    return with_overrides(name, overrides)
