"""Gymnasium environments of adrc-mj, installed as ``adrc_mj.envs`` (``import adrc_mj`` registers them)."""
from .telescope_mount import TORQUE_LIMIT, TelescopeMountEnv
from .telescope_mount_vector import TelescopeMountVectorEnv

__all__ = ["TORQUE_LIMIT", "TelescopeMountEnv", "TelescopeMountVectorEnv", "make_telescope_mount"]


def make_telescope_mount(**kwargs) -> TelescopeMountEnv:
    """The registered entry point. ``gym.make`` wraps the env in a ``TimeLimit`` at the registered
    ``max_episode_steps`` (the default T / Ts) and does not tell the env whether ``make`` was given another, so an
    episode longer than the default warns here rather than ending early without a word."""
    import warnings

    import gymnasium

    env = TelescopeMountEnv(**kwargs)
    limit = gymnasium.spec("adrc_mj/TelescopeMount-v0").max_episode_steps
    if env.episode_steps > limit:
        warnings.warn(f"T={env.scenario.T:g} s is {env.episode_steps} steps, longer than the registered "
                      f"max_episode_steps={limit}: unless gym.make was given max_episode_steps="
                      f"{env.episode_steps} (or -1), its TimeLimit ends every episode at step {limit}",
                      UserWarning, stacklevel=2)
    return env
