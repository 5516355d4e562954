"""The paper's simulation study (section 5) as scenarios: the linear plant, its reference, disturbance and noise.

``sim-clean`` and ``sim-noisy`` are the paper's two simulation scenarios. Each parameter group is a frozen
dataclass that validates itself, so a bad value fails where it is set and the error names its key.

Measurement noise: the paper prints "white noise of variance 1e-5" but gives no sample time, and no sample time
reproduces Table 2 with that variance (ESO n=3's J_u comes out 40x to 2000x too large). Gaussian samples of
variance 1e-8 held for 10 ms reproduce all six rows within 5 %: that is ``sim-noisy``. The printed reading,
variance 1e-5 held for 1 ms, is kept as ``sim-noisy-printed``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from adrc_mj.core.controller import Controller
from adrc_mj.core.observers import ObserverParams
from adrc_mj.core.overrides import with_overrides
from adrc_mj.core.validation import check

__all__ = ["Plant", "Reference", "Disturbance", "Noise", "LinearScenario", "LINEAR_SCENARIOS", "linear_scenario"]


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
        check(self, "order", 3, 20, integer=True)  # q_d'' must be continuous; 20: the observers' highest order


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


#: the paper's simulation scenarios by name
LINEAR_SCENARIOS = {
    "sim-clean": LinearScenario(),
    "sim-noisy": LinearScenario(name="sim-noisy", noise=Noise(variance=1e-8, hold=0.01)),
    "sim-noisy-printed": LinearScenario(name="sim-noisy-printed", noise=Noise(variance=1e-5, hold=1e-3)),
}


def linear_scenario(scenario="sim-clean", overrides: dict | None = None) -> LinearScenario:
    """A linear scenario by name (or a :class:`LinearScenario`) with dotted ``overrides``."""
    if isinstance(scenario, str):
        if scenario not in LINEAR_SCENARIOS:
            raise ValueError(f"{scenario!r} is not one of the linear scenarios ({', '.join(LINEAR_SCENARIOS)}): "
                             f"the linear-Gaussian methods (closed-form expectations) do not apply to it")
        scenario = LINEAR_SCENARIOS[scenario]
    elif not isinstance(scenario, LinearScenario):
        raise ValueError(f"scenario={scenario!r} is not a linear scenario: a name ({', '.join(LINEAR_SCENARIOS)}) "
                         f"or a LinearScenario")
    return with_overrides(scenario, overrides)
