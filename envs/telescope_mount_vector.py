"""``adrc_mj/TelescopeMount-v0`` as a native gymnasium vector env: N mounts in one compiled engine."""
from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from adrc_mj.metrics import ARCSEC
from adrc_mj.mount import TORQUE_LIMIT
from adrc_mj.validation import check_number

from .telescope_mount import env_scenario

#: the single env's info keys read straight off the engine's state, and the rest (costs, diverged)
_STATE_INFO = ("e", "q", "q_load", "tau_applied", "tau_friction", "tau_disturbance")
_INFO = ("t", *_STATE_INFO, "J_e", "J_e_arcsec", "J_u", "J_e_int", "J_u_int", "saturated", "diverged")


class TelescopeMountVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~adrc_mj.envs.TelescopeMountEnv` stepped together by
    :class:`adrc_mj.engine.MountEngine` (threads across the copies, the physics loop compiled).

    Spaces, reward, episode end and arguments are the single env's, batched: observations ``(num_envs, 5)``
    (7 with ``both_axes``), actions ``(num_envs, 1)`` (2), ``info`` a dict of arrays with gymnasium's ``_key``
    masks. Autoreset is gymnasium 1.x's default ``NEXT_STEP``: the step after an episode ends resets that copy
    (its action is ignored) and returns its first observation with reward 0. ``reset(seed=s)`` seeds copy ``i``
    with ``s + i``, as ``SyncVectorEnv`` does, so copy ``i`` sees what a single env reset with ``s + i`` sees.
    Rendering is the single env's business (``render_mode`` must be None here).

    A batch of :class:`~adrc_mj.ADRCPolicy` (``ADRCPolicy(observer, omega_o, n=num_envs)``) acts on the batched
    observation; reset the controllers of copies that the last step autoreset (``policy.reset(ids)``).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario="mount", overrides: dict | None = None,
                 torque_limit: float = TORQUE_LIMIT, both_axes: bool = False, render_mode: str | None = None,
                 max_episode_steps: int | None = None, **kwargs):
        from adrc_mj import engine

        check_number("num_envs", num_envs, 1, integer=True)
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not allowed in the vector env: None (render a single "
                             f"TelescopeMountEnv)")
        scn = env_scenario(scenario, overrides, kwargs, torque_limit, both_axes)
        self._e, self.scenario, self.both_axes = engine, scn, bool(both_axes)
        self.num_envs = int(num_envs)
        self.torque_limit = scn.mount.torque_limit
        self.render_mode = None
        self.engine = engine.MountEngine([scn] * self.num_envs)
        self._steps = int(round(scn.T / scn.mount.Ts))
        if max_episode_steps is not None:
            self._steps = min(self._steps, int(max_episode_steps))
        n_obs, n_act = (7, 2) if both_axes else (5, 1)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64)
        self.single_action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / scn.mount.Ts)))
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._done = np.zeros(self.num_envs, dtype=np.bool_)
        self._state_cols = [engine.S_E, engine.S_Q, engine.S_Q_LOAD, engine.S_TAU_APPLIED, engine.S_TAU_FR,
                            engine.S_TAU_D]  # the engine's columns of _STATE_INFO

    def _reset_ids(self, ids) -> None:
        self.engine.reset(ids, seeds=[int(self._rngs[i].integers(2**63)) for i in ids])
        self._done[ids] = False

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        if options:
            raise ValueError(f"options={options!r} are not taken by the vector env: give overrides at make_vec")
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list of length {len(seeds)} is not allowed: one seed per env "
                                 f"({self.num_envs})")
            self._rngs = [np.random.default_rng(s) for s in seeds]
        self._reset_ids(np.arange(self.num_envs))
        return self._obs(), {"t": np.zeros(self.num_envs), "_t": np.ones(self.num_envs, dtype=np.bool_)}

    def _obs(self) -> np.ndarray:
        return self.engine.observation(self.both_axes).copy()

    def step(self, actions):
        E, eng = self._e, self.engine
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {a.shape} are not allowed: {self.action_space.shape} "
                             f"(torque / torque_limit)")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite; got " + str(a[~np.isfinite(a)][:3]))
        stepping = ~self._done  # gymnasium's NEXT_STEP autoreset: the copies that ended reset, and do not step
        resetting = not stepping.all()
        if resetting:
            self._reset_ids(np.flatnonzero(self._done))
        cmd = a[:, 0] * self.torque_limit
        cmd_el = a[:, 1] * self.torque_limit if self.both_axes else None
        eng.step(cmd, cmd_el, stepping if resetting else None)
        S = eng.S
        status = S[:, E.S_STATUS]
        info = self._info(stepping)
        reward = np.where(stepping, np.abs(info["e"]) * -ARCSEC, 0.0)
        terminated = stepping & (status != E.OK)
        truncated = stepping & ~terminated & (S[:, E.S_K] >= self._steps)
        self._done = terminated | truncated
        return self._obs(), reward, terminated, truncated, info

    def _info(self, stepping) -> dict:
        E, eng = self._e, self.engine
        S = eng.S
        info = dict(zip(_STATE_INFO, S[:, self._state_cols].T))  # one gather: rows of a fresh (6, n) array
        info.update(t=S[:, E.S_K] * eng.Ts, **eng.costs(), diverged=S[:, E.S_STATUS] == E.DIVERGED)
        info.update({"_" + key: stepping for key in _INFO})
        return info
