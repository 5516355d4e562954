"""``adrc_mj/TelescopeMount-v0``: the paper's experiment on the MuJoCo mount as a gymnasium environment."""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv

from adrc_mj.metrics import ARCSEC
from adrc_mj.mount import TORQUE_LIMIT, model_path
from adrc_mj.scenarios import MountScenario, get_scenario, with_overrides
from adrc_mj.validation import check_number
from adrc_mj.video import QUALITIES


def _overrides(kwargs: dict) -> dict:
    """``make`` keywords to dotted override keys: ``mount__encoder__noise_std`` -> ``mount.encoder.noise_std``."""
    return {key.replace("__", "."): value for key, value in kwargs.items()}


def env_scenario(scenario, overrides, kwargs, torque_limit, both_axes) -> MountScenario:
    """The scenario an env runs: ``scenario`` with the dotted ``overrides`` and the ``make`` keywords, its torque
    limit ``torque_limit`` where it has none, and the elevation hold off with ``both_axes``."""
    check_number("torque_limit", torque_limit, 0, strict=True)
    scn = get_scenario(scenario, {**(overrides or {}), **_overrides(kwargs)})
    if not isinstance(scn, MountScenario):
        raise ValueError(f"scenario {scn.name!r} is not a mount scenario")
    if math.isinf(scn.mount.torque_limit):
        scn = with_overrides(scn, {"mount.torque_limit": torque_limit})
    if both_axes:
        scn = with_overrides(scn, {"mount.el_hold.enabled": False})
    return scn


class TelescopeMountEnv(MujocoEnv):
    """Track the paper's slow sinusoid with the vertical (azimuth) axis of a two-axis gearless telescope mount.

    One step is one control period (``mount.Ts``, 1 ms by default): the commanded torque is held while the physics
    substeps run with LuGre friction injected through ``qfrc_applied``, the 46.9 rad/s disturbance, the optional
    current-loop lag and the torque limit; then the encoder is read. The physics, sensors and costs are
    :class:`adrc_mj.engine.MountEngine`'s, the engine of the experiment replay (``adrc-mj table 3``), on this env's
    own ``MjData``.

    **Action** ``Box(-1, 1, (1,))``: the azimuth torque command as a fraction of ``torque_limit`` (commands beyond
    are saturated by the actuator, and the applied torque is observed). With ``both_axes=True`` a second entry
    commands the elevation motor and its holding loop is switched off.

    **Observation** ``Box(-inf, inf, (5,))``, what a real controller can see and never the true state:
    ``[encoder reading, q_d, q_d', q_d'', last applied torque]`` (rad, rad, rad/s, rad/s^2, N m), at the end of
    the step. ``both_axes=True`` appends ``[elevation encoder reading, last elevation torque]``.

    **Reward**: minus the true tracking error in arcsec at the end of the step, ``-|q_d - q| * 206265``.

    **Episode end**: truncated when ``t`` reaches the scenario's ``T``; terminated if ``|e|`` exceeds the
    divergence limit (10x the reference amplitude), with ``info["diverged"] = True``, or if MuJoCo warned and reset
    the simulation, with ``info["failure"]`` saying why (and a ``RuntimeWarning``).

    **info**: ``t``, ``e`` (true error, rad), ``q`` (true motor angle), ``q_load`` (true tube azimuth, past the
    flexible joint), ``tau_applied``, ``tau_friction``,
    ``tau_disturbance`` (N m, means over the step), and the running Table 3 costs over ``t > t_from``: ``J_e``
    (mean |e|, rad), ``J_e_arcsec``, ``J_u`` (mean tau^2), ``J_e_int``, ``J_u_int`` (the integrals), and
    ``saturated``, the fraction of steps so far whose azimuth command exceeded the torque limit.

    **Arguments**: ``scenario`` (``"mount"`` or a :class:`MountScenario`), ``overrides`` (dotted keys, as
    ``adrc-mj --set``), any scenario parameter as a keyword with ``__`` for the dots (``friction_scale=1.2``,
    ``mount__encoder__noise_std=5e-8``, ``mount__encoder__delay=True``, ``mount__tau_i=3e-4``, ``T=10``),
    ``torque_limit`` (N m, used when the scenario's ``mount.torque_limit`` is infinite), ``both_axes``,
    ``render_mode`` (``"rgb_array"`` or ``"depth_array"``), ``width``, ``height``, ``camera_name``
    (``"fixed"`` or ``"track"``). ``reset(options={...})`` takes dotted override keys for that episode
    (on top of the ``make`` arguments; the control period cannot change).

    **Version history**: v0, first release.
    """

    metadata = {"render_modes": ["rgb_array", "depth_array"]}

    def __init__(self, scenario="mount", overrides: dict | None = None, torque_limit: float = TORQUE_LIMIT,
                 both_axes: bool = False, render_mode: str | None = None, width: int = 640, height: int = 480,
                 camera_name: str = "fixed", **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not allowed: one of "
                             f"{self.metadata['render_modes']} or None (headless: no 'human' mode)")
        scn = env_scenario(scenario, overrides, kwargs, torque_limit, both_axes)
        self.scenario = self._base = scn
        self.both_axes = bool(both_axes)
        self.torque_limit = scn.mount.torque_limit
        n_obs = 7 if both_axes else 5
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
        from adrc_mj import engine

        self._e = engine
        self._make_mount(scn)
        self.frame_skip = self.engine.n_substeps
        self.metadata["render_fps"] = int(round(1.0 / self.dt))

    def _make_mount(self, scn: MountScenario):
        from adrc_mj.engine import MountEngine

        self.engine = MountEngine([scn], model=self.model, datas=[self.data])
        self._steps = int(round(scn.T / scn.mount.Ts))
        self._cmd, self._cmd_el = np.zeros(1), np.full(1, np.nan)

    def reset_model(self):
        self.engine.reset(seeds=[int(self.np_random.integers(2**63))])
        return self._get_obs()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options={options!r} is not allowed: a dict of dotted override keys")
        scn = with_overrides(self._base, options) if options else self._base
        if scn.mount.Ts != self._base.mount.Ts:
            raise ValueError(f"mount.Ts cannot change at reset (the env's dt is {self.dt} s); make a new env")
        if scn is not self.scenario:
            self.scenario = scn
            self._make_mount(scn)
        obs, info = super().reset(seed=seed, options=options)
        return obs, {"t": 0.0, "e": float(self.engine.S[0, self._e.S_E])}

    def _get_obs(self) -> np.ndarray:
        return self.engine.observation(self.both_axes)[0].copy()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action {action!r} is not allowed: an array of shape {self.action_space.shape} "
                             f"(torque / torque_limit)")
        if not np.isfinite(a).all():
            raise ValueError(f"action {action!r} is not allowed: it must be finite")
        eng, E = self.engine, self._e
        if eng.S[0, E.S_STATUS] != E.OK:
            raise RuntimeError(f"step() after the episode ended ({eng.failure(0)}): call reset()")
        self._cmd[0] = a[0] * self.torque_limit
        if self.both_axes:
            self._cmd_el[0] = a[1] * self.torque_limit
        eng.step(self._cmd, self._cmd_el)
        S = eng.S[0]
        status = int(S[E.S_STATUS])
        e = float(S[E.S_E])
        info = {"t": float(S[E.S_K]) * eng.Ts, "e": e, "q": float(S[E.S_Q]), "q_load": float(S[E.S_Q_LOAD]),
                "tau_applied": float(S[E.S_TAU_APPLIED]), "tau_friction": float(S[E.S_TAU_FR]),
                "tau_disturbance": float(S[E.S_TAU_D]), **{k: float(v[0]) for k, v in eng.costs().items()},
                "diverged": status == E.DIVERGED}
        if status == E.FAILED:
            info["failure"] = eng.failure(0)
        return self._get_obs(), -abs(e) * ARCSEC, status != E.OK, bool(S[E.S_K] >= self._steps), info
