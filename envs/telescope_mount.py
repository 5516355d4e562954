"""``adrc_mj/TelescopeMount-v0``: the paper's experiment on the MuJoCo mount as a gymnasium environment."""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv

from adrc_mj.core.metrics import ARCSEC
from adrc_mj.core.overrides import with_overrides
from adrc_mj.core.validation import check_number
from adrc_mj.mount import engine, layout
from adrc_mj.mount.params import TORQUE_LIMIT, model_path
from adrc_mj.mount.policy import POLICY_KEYS
from adrc_mj.mount.render import QUALITIES
from adrc_mj.mount.scenario import MountScenario, mount_scenario

MAX_FRAME = 8192  # px: a frame's side; Mesa's off-screen buffers go to 16384, and one such frame is 800 MB


def _overrides(kwargs: dict) -> dict:
    """``make`` keywords to dotted override keys: ``mount__encoder__noise_std`` -> ``mount.encoder.noise_std``."""
    return {key.replace("__", "."): value for key, value in kwargs.items()}


def plant_keys(overrides: dict) -> dict:
    """``overrides`` if no key is the controller's: the env has none (the policy is the agent), so such a key
    could not act; ValueError naming where it goes."""
    for key in overrides:
        if str(key).startswith(POLICY_KEYS):
            raise ValueError(f"{key!r} is the controller's, and the env has no controller (the policy is the agent): "
                             f"give it to the policy, ADRCPolicy.for_env(env, observer, omega_o, "
                             f"overrides={{{str(key)!r}: ...}})")
    return overrides


def cost_window(scn, overrides: dict) -> dict:
    """``overrides`` (dotted keys for ``scn``) under the env's rule for the cost window: ``T`` given without
    ``t_from`` and no later than ``scn.t_from`` (5 s) puts ``t_from`` at ``T / 2``, the costs of the episode's
    second half; otherwise ``t_from`` stays, and the costs are the replay's (``adrc_mj.simulate``) for that ``T``."""
    if "T" not in overrides or "t_from" in overrides:
        return overrides
    T = with_overrides(scn, {"T": overrides["T"], "t_from": 0.0}).T  # parsed and checked as the scenario does
    return {**overrides, "t_from": T / 2} if T <= scn.t_from else overrides


def elevation_limit(scn: MountScenario, torque_limit: float) -> float:
    """The torque (N m) an elevation action of 1 commands: the scenario's elevation limit, or the azimuth's."""
    return scn.mount.torque_limit_el if math.isfinite(scn.mount.torque_limit_el) else torque_limit


def env_scenario(scenario, overrides, kwargs, torque_limit, both_axes) -> MountScenario:
    """The scenario an env runs: ``scenario`` with the dotted ``overrides`` and the ``make`` keywords (the cost
    window by :func:`cost_window`), its torque limit ``torque_limit`` where it has none, and the elevation hold off
    with ``both_axes``; a sky scenario, which moves both axes, needs ``both_axes``."""
    check_number("torque_limit", torque_limit, 0, strict=True)
    if overrides is not None and not isinstance(overrides, dict):
        raise ValueError(f"overrides={overrides!r} is not allowed: a dict of dotted keys of the mount")
    base = mount_scenario(scenario)
    scn = with_overrides(base, cost_window(base, plant_keys({**(overrides or {}), **_overrides(kwargs)})))
    if math.isinf(scn.mount.torque_limit):
        scn = with_overrides(scn, {"mount.torque_limit": torque_limit})
    if both_axes:
        scn = with_overrides(scn, {"mount.el_hold.enabled": False})
    elif scn.both_axes:
        raise ValueError(f"scenario {scn.name!r} moves both axes on the sky: make the env with both_axes=True")
    return scn


class TelescopeMountEnv(MujocoEnv):
    """Track the paper's slow sinusoid with the vertical (azimuth) axis of a two-axis gearless telescope mount.

    One step is one control period (``mount.Ts``, 1 ms by default): the commanded torque is held while the physics
    substeps run with LuGre friction injected through ``qfrc_applied``, the 46.9 rad/s disturbance, the optional
    current-loop lag and the torque limit; then the encoder is read. The physics, sensors and costs are
    :class:`adrc_mj.mount.engine.MountEngine`'s, the engine of the experiment replay (``adrc-mj table 3``), on this
    env's own ``MjData``.

    **Action** ``Box(-1, 1, (1,))``: the azimuth torque command as a fraction of ``torque_limit`` (commands beyond
    are saturated by the actuator, and the applied torque is observed). With ``both_axes=True`` a second entry
    commands the elevation motor, as a fraction of its own limit (``mount.torque_limit_el``, else
    ``torque_limit``), and its holding loop is switched off; ``scenario="sky"`` (both axes on a star track)
    needs it.

    **Observation** ``Box(-inf, inf, (5,))``, what a real controller can see and never the true state:
    ``[encoder reading, q_d, q_d', q_d'', last applied torque]`` (rad, rad, rad/s, rad/s^2, N m), at the end of
    the step. ``both_axes=True`` appends the elevation's five, ``[encoder reading, q_d, q_d', q_d'', last applied
    torque]`` (the elevation's reference: the hold's angle, or the sky track's zenith distance), so that each axis's
    block is what one :class:`adrc_mj.ADRCPolicy` reads (:class:`adrc_mj.mount.policy.BothAxesPolicy`).

    **Reward**: minus the true tracking error in arcsec at the end of the step, ``-|q_d - q| * 206265``; on the
    sky, where the astronomer sees it, minus the on-sky error ``sqrt((dAz cos El)^2 + dEl^2) * 206265``.

    **Episode end**: truncated when ``t`` reaches the scenario's ``T``; terminated if ``|e|`` exceeds the
    divergence limit (10x the reference amplitude), with ``info["diverged"] = True``, or if MuJoCo warned and reset
    the simulation, with ``info["failure"]`` saying why (and a ``RuntimeWarning``). ``T`` given without
    ``t_from`` (in ``make`` or ``reset`` options) and no later than the scenario's ``t_from`` (5 s) moves the cost
    window to the episode's second half, ``t_from = T / 2``; a longer ``T`` keeps ``t_from``, as the replay does.
    ``gym.make`` adds gymnasium's ``TimeLimit`` at the registered ``max_episode_steps`` = 20000, the default
    ``T / Ts``: the same step as the env's own truncation by default and never before it for ``T <= 20`` s; a
    longer ``T`` through ``gym.make`` needs ``max_episode_steps=round(T / Ts)`` (or -1) as well, as gymnasium
    cannot hand ``make``'s ``max_episode_steps`` to the env (``make`` warns of it).

    **info**: ``t``, ``e`` (true error, rad), ``q`` (true motor angle), ``q_load`` (true tube azimuth, past the
    flexible joint), ``tau_applied``, ``tau_friction``,
    ``tau_disturbance`` (N m, means over the step), and the running Table 3 costs over ``t > t_from``: ``J_e``
    (mean |e|, rad), ``J_e_arcsec``, ``J_u`` (mean tau^2), ``J_e_int``, ``J_u_int`` (the integrals), and
    ``saturated``, the fraction of steps so far whose azimuth command exceeded the torque limit; on the sky also
    :data:`adrc_mj.mount.layout.SKY_COSTS` (the elevation's J_e, J_u, saturated share, the on-sky RMS and peak
    error in arcsec). ``reset()``'s info has the same keys at ``t = 0`` (torques and costs 0, ``diverged`` False).

    **Arguments**: ``scenario`` (``"mount"``, ``"mount-estimated"`` or a :class:`MountScenario`), ``overrides``
    (dotted keys of the mount, as ``adrc-mj --set``), any such key as a keyword with ``__`` for the dots
    (``mount__friction_az__level=1.2``, ``mount__encoder__noise_std=5e-8``, ``mount__encoder__delay=True``,
    ``mount__tau_i=3e-4``, ``T=10``); the controller's keys (``controller.*``, ``observer.*``) are the policy's
    (:meth:`adrc_mj.ADRCPolicy.for_env`) and an error here,
    ``torque_limit`` (N m, used when the scenario's ``mount.torque_limit`` is infinite), ``both_axes``,
    ``render_mode`` (``"rgb_array"`` or ``"depth_array"`` off-screen, or ``"human"``), ``width``, ``height``,
    ``camera_name`` (``"fixed"`` or ``"track"``), ``viewer`` (``"human"`` only: an
    :class:`adrc_mj.mount.window.MountViewer`, for its exaggeration and the controller its overlay names; default
    ``MountViewer()``). ``reset(options={...})`` takes dotted override keys for that episode (on top of the
    ``make`` arguments; the control period cannot change).

    **Human rendering**: every ``step`` (and ``reset``) hands the state to MuJoCo's passive viewer in a window,
    which is synced 30 times per second of simulated time and paced to the wall clock, with the azimuth motion
    exaggerated x1000 and the video's overlay (:mod:`adrc_mj.mount.window`); ``close()`` closes the window. It needs a
    display (a RuntimeError says so). ``metadata["render_fps"]`` stays ``1 / dt``, as gymnasium's MuJoCo envs
    require.

    **Version history**: v0, first release.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(self, scenario="mount", overrides: dict | None = None, torque_limit: float = TORQUE_LIMIT,
                 both_axes: bool = False, render_mode: str | None = None, width: int = 640, height: int = 480,
                 camera_name: str = "fixed", viewer=None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not allowed: one of "
                             f"{self.metadata['render_modes']} or None")
        # checked here: MuJoCo meets a bad size only at the first frame, with a GL error that names nothing
        width, height = (check_number(name, v, 1, MAX_FRAME, integer=True)
                         for name, v in (("width", width), ("height", height)))
        if viewer is not None and render_mode != "human":
            raise ValueError(f"viewer={viewer!r} is not allowed with render_mode={render_mode!r}: "
                             f"only with render_mode='human'")
        if render_mode == "human" and viewer is None:
            from adrc_mj.mount.window import MountViewer

            viewer = MountViewer()
        self._viewer = viewer
        scn = env_scenario(scenario, overrides, kwargs, torque_limit, both_axes)
        self.scenario = self._base = scn
        self.both_axes = bool(both_axes)
        self.torque_limit = scn.mount.torque_limit
        self.torque_limit_el = elevation_limit(scn, self.torque_limit)
        n_obs = 10 if both_axes else 5
        # frame_skip is known once the model is loaded (Ts / timestep); MujocoEnv checks render_fps against dt
        self.metadata = dict(self.metadata)
        super().__init__(str(model_path("scene.xml")), 1, spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64),
                         render_mode=render_mode, width=width, height=height, camera_name=camera_name)
        self.action_space = spaces.Box(-1.0, 1.0, (2 if both_axes else 1,), dtype=np.float64)
        # the video's "medium" look (shadows, no multisampling, no floor reflection): a third of the scene as
        # authored on a CPU's Mesa; visual fields only, the physics does not read them
        quality = QUALITIES["medium"]
        self.model.vis.quality.shadowsize, self.model.vis.quality.offsamples = (quality["shadowsize"],
                                                                                quality["offsamples"])
        if not quality["reflection"]:
            self.model.mat_reflectance[:] = 0.0
        # the off-screen buffer of the frame's size, not the scene's 1280x720 (MujocoEnv keeps the larger):
        # every frame clears and shadows the whole buffer
        self.model.vis.global_.offwidth, self.model.vis.global_.offheight = width, height
        cameras = [self.model.camera(i).name for i in range(self.model.ncam)]
        if camera_name not in cameras:
            raise ValueError(f"camera_name={camera_name!r} is not allowed: one of {cameras}")
        self._make_mount(scn)
        self.frame_skip = self.engine.n_substeps
        self.metadata["render_fps"] = int(round(1.0 / self.dt))

    def _make_mount(self, scn: MountScenario):
        self.engine = engine.MountEngine([scn], model=self.model, datas=[self.data])
        self.episode_steps = int(round(scn.T / scn.mount.Ts))  # the env's own truncation
        self._cmd, self._cmd_el = np.zeros(1), np.full(1, np.nan)
        self._needs_reset = True

    def reset_model(self):
        self.engine.reset(seeds=[int(self.np_random.integers(2**63))])
        self._needs_reset = False
        return self._get_obs()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options={options!r} is not allowed: a dict of dotted override keys")
        scn = with_overrides(self._base, cost_window(self._base, plant_keys(options))) if options else self._base
        if scn.mount.Ts != self._base.mount.Ts:
            raise ValueError(f"mount.Ts cannot change at reset (the env's dt is {self.dt} s); make a new env")
        if scn is not self.scenario:
            self.scenario = scn
            self._make_mount(scn)
        obs, _ = super().reset(seed=seed, options=options)
        return obs, self._info()

    def _get_obs(self) -> np.ndarray:
        return self.engine.observation(self.both_axes)[0].copy()

    def _info(self) -> dict:
        eng, E = self.engine, layout
        status = int(eng.S[0, E.S_STATUS])
        info = dict(zip(E.READOUT, eng.readout()[:, 0].tolist()), diverged=status == E.DIVERGED)
        if self.scenario.both_axes:  # on the sky: the elevation's costs and the on-sky error too
            info.update({k: float(v[0]) for k, v in eng.sky_costs().items()})
        if status == E.FAILED:
            info["failure"] = eng.failure(0)
        return info

    def render(self):
        if self.render_mode is None:
            raise ValueError("render() needs a render_mode: make the env with render_mode='rgb_array', "
                             "'depth_array' or 'human'")
        if self.render_mode != "human":
            return super().render()
        S = self.engine.S[0]
        self._viewer.show(self.model, self.data, float(S[layout.S_K]) * self.engine.Ts, float(S[layout.S_E]))
        return None

    def close(self):
        if self._viewer is not None:
            self._viewer.close()
        super().close()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action {action!r} is not allowed: an array of shape {self.action_space.shape} "
                             f"(torque / torque_limit)")
        if not np.isfinite(a).all():
            raise ValueError(f"action {action!r} is not allowed: it must be finite")
        eng, E = self.engine, layout
        if self._needs_reset:
            raise RuntimeError("step() before reset(): call reset() first")
        if eng.S[0, E.S_STATUS] != E.OK:
            raise RuntimeError(f"step() after the episode ended ({eng.failure(0)}): call reset()")
        self._cmd[0] = a[0] * self.torque_limit
        if self.both_axes:
            self._cmd_el[0] = a[1] * self.torque_limit_el
        eng.step(self._cmd, self._cmd_el)
        if self.render_mode == "human":
            self.render()
        info = self._info()
        S = eng.S[0]
        error = eng.sky_error()[0] if self.scenario.both_axes else abs(info["e"])
        return (self._get_obs(), -error * ARCSEC, int(S[E.S_STATUS]) != E.OK,
                bool(S[E.S_K] >= self.episode_steps), info)
