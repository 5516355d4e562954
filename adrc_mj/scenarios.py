"""Every named scenario, of both worlds: the paper's linear study (``sim-clean``, ``sim-noisy``,
``sim-noisy-printed``) and the MuJoCo mount (``mount``, ``mount-estimated``), with dotted-key overrides."""
from __future__ import annotations

from adrc_mj.core.overrides import override_keys, with_overrides
from adrc_mj.mount.scenario import MOUNT_SCENARIOS, MountScenario
from adrc_mj.study.scenarios import LINEAR_SCENARIOS, LinearScenario

__all__ = ["SCENARIOS", "get_scenario", "with_overrides", "override_keys"]

SCENARIOS = {**LINEAR_SCENARIOS, **MOUNT_SCENARIOS}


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
