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
from .mount import MountParams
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
    dt: float = 1e-3  # output grid; the propagation is exact, dt only sets the cost quadrature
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
    ``h_m_hat`` is the controller's LuGre model on the estimated velocity, scaled by ``friction_scale``.
    Costs are taken over ``t >= t_from`` as in the paper's plots.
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

    def __post_init__(self):
        check(self, "T", 0, strict=True)
        check(self, "friction_scale", 0, strict=True)
        check(self, "t_from", 0, self.T - 1e-9)  # the cost window t >= t_from must not be empty

    @property
    def divergence_limit(self) -> float:
        """|e| beyond which a run counts as diverged: ten times the reference amplitude (at least 1 mrad)."""
        return max(10.0 * abs(self.reference.amplitude), 1e-3)


SCENARIOS = {
    "sim-clean": LinearScenario(),
    "sim-noisy": LinearScenario(name="sim-noisy", noise=Noise(variance=1e-8, hold=0.01)),
    "sim-noisy-printed": LinearScenario(name="sim-noisy-printed", noise=Noise(variance=1e-5, hold=1e-3)),
    "mount": MountScenario(),
}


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
