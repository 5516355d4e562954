"""``adrc_mj/TelescopeMount-v0`` as a native gymnasium vector env: N mounts in one compiled engine."""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from adrc_mj.core.jit import jit
from adrc_mj.core.metrics import ARCSEC
from adrc_mj.core.validation import check_number
from adrc_mj.mount import engine
from adrc_mj.mount import layout as E
from adrc_mj.mount.params import TORQUE_LIMIT

from .telescope_mount import elevation_limit, env_scenario


@jit
def _commands(actions, limit, limit_el, cmd, cmd_el):
    """The engine's torque commands (N m) from the actions: -1, or the first env whose action is not finite."""
    for i in range(actions.shape[0]):
        for j in range(actions.shape[1]):
            if not abs(actions[i, j]) < math.inf:
                return i
        cmd[i] = actions[i, 0] * limit
        if actions.shape[1] > 1:
            cmd_el[i] = actions[i, 1] * limit_el
    return -1


@jit
def _returns(S, Ts, steps, stepping, cols, sky, values, obs, reward, flags, done):
    """A step's returns off the engine's state, in one pass (numpy's dozen small operations cost a tenth of the
    physics of 64 envs): the info values (``engine.READOUT``), the observation, the reward and the flags
    (terminated, truncated, diverged); on the ``sky`` the reward is the on-sky error's. The copies that did not step
    (autoreset) get reward 0 and no flags. Marks the copies whose episode ended in ``done``, and returns how many
    did."""
    engine._readout(S, Ts, values)
    ended_total = 0
    for i in range(S.shape[0]):
        for j in range(cols.shape[0]):
            obs[i, j] = S[i, cols[j]]
        ended = stepping[i] and S[i, E.S_STATUS] != E.OK
        error = engine.sky_error_now(S, i) if sky else abs(values[1, i])
        reward[i] = error * -ARCSEC if stepping[i] else 0.0
        flags[0, i], flags[1, i] = ended, stepping[i] and not ended and S[i, E.S_K] >= steps
        flags[2, i] = S[i, E.S_STATUS] == E.DIVERGED
        done[i] = flags[0, i] or flags[1, i]
        ended_total += done[i]
    return ended_total


class TelescopeMountVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~adrc_mj.envs.TelescopeMountEnv` stepped together by
    :class:`adrc_mj.mount.engine.MountEngine` (threads across the copies, the physics loop compiled).

    Spaces, reward, episode end and arguments are the single env's, batched: observations ``(num_envs, 5)``
    (10 with ``both_axes``), actions ``(num_envs, 1)`` (2), ``info`` a dict of arrays with gymnasium's ``_key``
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
        num_envs = check_number("num_envs", num_envs, 1, integer=True)
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not allowed in the vector env: None (render a single "
                             f"TelescopeMountEnv)")
        scn = env_scenario(scenario, overrides, kwargs, torque_limit, both_axes)
        self.scenario, self.both_axes = scn, bool(both_axes)
        self.num_envs = int(num_envs)
        self.torque_limit = scn.mount.torque_limit
        self.torque_limit_el = elevation_limit(scn, self.torque_limit)
        self.render_mode = None
        self._steps = int(round(scn.T / scn.mount.Ts))
        if max_episode_steps is not None:
            self._steps = min(self._steps, check_number("max_episode_steps", max_episode_steps, 1, integer=True))
        self.engine = engine.MountEngine([scn] * self.num_envs)
        n_obs, n_act = (10, 2) if both_axes else (5, 1)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64)
        self.single_action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / scn.mount.Ts)))
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._done, self._any_done = np.zeros(self.num_envs, dtype=np.bool_), False
        self._sky = scn.both_axes  # on the sky, info carries the two-axis costs too (E.SKY_COSTS)
        self._masks = ["_" + key for key in (*E.READOUT, "diverged", *(E.SKY_COSTS if self._sky else ()))]
        self._cols = np.array(E.observation_columns(self.both_axes))
        self._cmd, self._cmd_el = np.zeros(self.num_envs), np.zeros(self.num_envs)
        self._needs_reset = True

    def _reset_ids(self, ids) -> None:
        self.engine.reset(ids, seeds=[int(self._rngs[i].integers(2**63)) for i in ids])
        self._done[ids] = False
        self._any_done = bool(self._done.any())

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
        self._needs_reset = False
        return (self.engine.observation(self.both_axes),
                {"t": np.zeros(self.num_envs), "_t": np.ones(self.num_envs, dtype=np.bool_)})

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("step() before reset(): call reset() first")
        eng = self.engine
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {a.shape} are not allowed: {self.action_space.shape} "
                             f"(torque / torque_limit)")
        if (bad := _commands(a, self.torque_limit, self.torque_limit_el, self._cmd, self._cmd_el)) >= 0:
            raise ValueError(f"actions must be finite; got {a[bad]} for env {bad}")
        stepping = ~self._done  # gymnasium's NEXT_STEP autoreset: the copies that ended reset, and do not step
        mask = None
        if self._any_done:
            self._reset_ids(np.flatnonzero(self._done))
            mask = stepping
        eng.step(self._cmd, self._cmd_el if self.both_axes else None, mask)
        n = self.num_envs
        values, obs, reward = np.empty((len(E.READOUT), n)), np.empty((n, len(self._cols))), np.empty(n)
        flags = np.empty((3, n), dtype=np.bool_)
        self._any_done = _returns(eng.S, eng.Ts, self._steps, stepping, self._cols, self._sky, values, obs, reward,
                                  flags, self._done) > 0
        terminated, truncated, diverged = flags
        info = dict.fromkeys(self._masks, stepping)
        info.update(zip(E.READOUT, values))
        info["diverged"] = diverged
        if self._sky:
            info.update(eng.sky_costs())
        return obs, reward, terminated, truncated, info
