"""adrc-mj: extended-state-observer architectures in a trajectory-tracking ADR controller (Lakomy, Patelski,
Pazderski), on the paper's linear plant and on a MuJoCo model of a two-axis gearless telescope mount."""
import os

# MuJoCo picks its OpenGL platform when it first renders; off-screen EGL (Mesa on a CPU-only machine) is the
# one that works headless. A user's own MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")
from .expectation import expected_costs
from .observers import OBSERVERS, am_kappa, check_am_kappa, make_observer
from .scenarios import SCENARIOS, get_scenario
from .simulation import Result, simulate
from .tuning import minimize, tune

__all__ = ["OBSERVERS", "SCENARIOS", "Result", "am_kappa", "check_am_kappa", "expected_costs", "get_scenario",
           "make_observer", "minimize", "simulate", "tune"]
__version__ = "0.1.0"

from .policy import ADRCPolicy  # noqa: E402
from .replay import replay_many  # noqa: E402

__all__ += ["ADRCPolicy", "replay_many"]


def _register_envs():
    import gymnasium

    if "adrc_mj/TelescopeMount-v0" not in gymnasium.registry:
        gymnasium.register(id="adrc_mj/TelescopeMount-v0", entry_point="adrc_mj.envs:make_telescope_mount",
                           vector_entry_point="adrc_mj.envs:TelescopeMountVectorEnv")


_register_envs()
