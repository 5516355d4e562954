"""Gymnasium environments of adrc-mj, installed as ``adrc_mj.envs`` (``import adrc_mj`` registers them)."""
from .telescope_mount import TORQUE_LIMIT, TelescopeMountEnv
from .telescope_mount_vector import TelescopeMountVectorEnv

__all__ = ["TORQUE_LIMIT", "TelescopeMountEnv", "TelescopeMountVectorEnv", "make_telescope_mount"]


def make_telescope_mount(**kwargs) -> TelescopeMountEnv:
    """The registered entry point. A function rather than the class, so that ``gymnasium.make`` hands every
    argument to the env: given the class, it would meet ``render_mode="human"`` with a window wrapper (and a
    pygame import) instead of the env's own error on a headless machine."""
    return TelescopeMountEnv(**kwargs)
