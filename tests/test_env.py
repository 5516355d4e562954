"""The gymnasium environment: API conformance, seeding, observations, vector envs, the policy, bad input."""
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

import adrc_mj  # noqa: F401  (registers the env, sets MUJOCO_GL=egl when unset)
from adrc_mj import ADRCPolicy, simulate
from adrc_mj.envs import TelescopeMountEnv
from adrc_mj.mount.scenario import MountScenario

ENV_ID = "adrc_mj/TelescopeMount-v0"


# the observation is unbounded, as in gymnasium's own MuJoCo envs: the checker's warning about it is expected
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is")
def test_check_env_passes():
    # the checker's render check makes the env in every render mode, "human" too, which needs a display: that
    # check runs in tests/test_viewer.py under Xvfb; here the off-screen modes get the same render check
    env = gym.make(ENV_ID, render_mode="rgb_array", T=6.0).unwrapped
    check_env(env, skip_render_check=True)
    for mode in ("rgb_array", "depth_array"):
        made = gym.make(ENV_ID, render_mode=mode).unwrapped
        made.reset(seed=0)
        env_render_passive_checker(made)
        made.close()
    assert env.metadata["render_fps"] == round(1 / env.dt) == 1000
    assert env.metadata["render_modes"] == ["human", "rgb_array", "depth_array"]


def test_render_rgb_and_depth_off_screen():
    for mode, shape in (("rgb_array", (480, 640, 3)), ("depth_array", (480, 640))):
        env = TelescopeMountEnv(render_mode=mode)
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == shape and np.ptp(frame) > 0
        env.close()


def _episode(env, seed, steps=300):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = [obs]
    for _ in range(steps):
        obs, reward, *_ = env.step(rng.uniform(-0.02, 0.02, size=env.action_space.shape))
        out.append(np.r_[obs, reward])
    return np.concatenate(out)


def test_seeded_episodes_are_bit_for_bit_repeatable():
    env = gym.make(ENV_ID, mount__encoder__noise_std=5e-8)
    a, b, c = _episode(env, 3), _episode(env, 3), _episode(env, 4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_observation_is_what_a_controller_sees_never_the_true_state():
    env = TelescopeMountEnv(mount__encoder__noise_std=5e-8)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([0.01]))
        q_true = info["q"]
        assert obs[0] != q_true and abs(obs[0] - q_true) < 1e-6  # the noisy, quantised encoder reading
        assert obs[1] - obs[0] != pytest.approx(info["e"], abs=1e-15)  # the true error is not recoverable
        assert obs[4] == info["tau_applied"]
        assert not np.any(np.isin(env.data.qvel, obs))


def test_both_axes_exposes_elevation_and_switches_its_hold_off():
    env = gym.make(ENV_ID, both_axes=True)
    obs, _ = env.reset(seed=0)
    assert env.action_space.shape == (2,) and obs.shape == (10,)
    assert obs[6] == env.unwrapped.scenario.mount.el_hold.q_ref and not obs[7:9].any()  # the hold's angle
    obs, *_ = env.step(np.array([0.0, 0.02]))
    assert obs[9] == pytest.approx(0.02 * env.unwrapped.torque_limit)


def test_truncation_at_the_scenario_end_and_reset_options():
    env = gym.make(ENV_ID, T=0.01, t_from=0.0)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1))[3] for _ in range(10)]
    assert flags == [False] * 9 + [True]
    env.reset(seed=0, options={"reference.amplitude": 1e-3})
    assert env.unwrapped.scenario.reference.amplitude == 1e-3
    env.reset(seed=0)
    assert env.unwrapped.scenario.reference.amplitude == pytest.approx(2.89e-4)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_step(mode):
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, T=6.0)
    obs, _ = envs.reset(seed=[0, 1])
    for _ in range(20):
        obs, reward, term, trunc, info = envs.step(np.full((2, 1), 0.01))
    assert obs.shape == (2, 5) and reward.shape == (2,) and not term.any()
    envs.close()


def test_policy_through_gym_make_reproduces_the_replay():
    replay = simulate("mount", "reso", 80.0, {"T": 7.0}, seed=2)
    env = gym.make(ENV_ID, T=7.0)
    policy = ADRCPolicy("reso", 80.0)
    obs, _ = env.reset(seed=2)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert info["J_e"] == replay.costs["J_e"] and info["J_u"] == replay.costs["J_u"]


@pytest.mark.slow
def test_compare_script_prints_table3_identical_to_the_cli(tmp_path):
    script = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "scripts", "compare_observers.py"))
    args = ["--json", "--set", "T=6"]
    exe = os.path.join(os.path.dirname(sys.executable), "adrc-mj")
    ours = subprocess.run([sys.executable, script, *args], cwd=tmp_path, capture_output=True, text=True,
                          check=True).stdout
    cli = subprocess.run([exe, "table", "3", *args], cwd=tmp_path, capture_output=True, text=True, check=True).stdout
    import json
    a, b = json.loads(ours), json.loads(cli)
    assert [r["observer"] for r in a] == [r["observer"] for r in b]
    for ra, rb in zip(a, b):
        assert ra.get("J_e") == rb.get("J_e") and ra.get("J_u") == rb.get("J_u")


@pytest.mark.parametrize("kwargs, word", [
    ({"render_mode": "ascii"}, "render_mode='ascii' is not allowed: one of"),
    ({"viewer": object()}, "only with render_mode='human'"),
    ({"torque_limit": -1.0}, "torque_limit"),
    ({"mount__friction_az__level": -0.5}, "level"),
    ({"friction_scale": 1.2}, "unknown override key 'friction_scale'"),
    ({"controller__friction_model__level": 1.2},
     r"the controller's, and the env has no controller .* ADRCPolicy.for_env"),
    ({"controller__J_hat": 50}, "the controller's"),
    ({"mount__encoder__bits": 0}, "bits"),
    ({"no_such_parameter": 1}, "unknown override key"),
    ({"scenario": "sim-clean"}, "unknown mount scenario 'sim-clean'"),
    ({"render_mode": "rgb_array", "width": 0}, r"width=0 is not allowed: it must be an integer >= 1 and <= 8192"),
    ({"render_mode": "rgb_array", "height": -5}, "height=-5 is not allowed"),
    ({"render_mode": "rgb_array", "width": 100000}, "width=100000 is not allowed"),
    ({"width": 640.5}, "width=640.5 is not allowed"),
])
def test_bad_kwargs_are_clear_errors(kwargs, word):
    with pytest.raises(ValueError, match=word):
        TelescopeMountEnv(**kwargs)


def test_bad_actions_and_reset_options_are_errors():
    env = TelescopeMountEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="render\\(\\) needs a render_mode"):
        env.render()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="Ts cannot change"):
        env.reset(options={"mount.Ts": 2e-3})


@pytest.mark.slow
def test_residual_policy_example_runs_and_changes_the_result(tmp_path):
    script = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "scripts", "residual_policy.py"))
    out = subprocess.run([sys.executable, script, "--seconds", "6"], cwd=tmp_path, capture_output=True, text=True,
                         check=True).stdout.splitlines()
    plain, boosted = (float(line.split("J_e = ")[1].split()[0]) for line in out[-2:])
    assert boosted != plain and 0 < boosted < 10 * plain  # the residual acts, and the loop still tracks


def test_gym_make_refuses_unknown_render_modes_and_cameras():
    with pytest.raises(ValueError, match="render_mode='ascii' is not allowed"):
        gym.make(ENV_ID, render_mode="ascii")
    with pytest.raises(ValueError, match="camera_name='nope'"):
        gym.make(ENV_ID, render_mode="rgb_array", camera_name="nope")


def test_human_mode_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make(ENV_ID, render_mode="human")  # the window opens with the first frame, at reset
    assert env.unwrapped.render_mode == "human"
    with pytest.raises(RuntimeError, match="needs a display.*adrc-mj video"):
        env.reset(seed=0)
    env.close()


def test_a_short_T_moves_the_cost_window_to_its_second_half():
    env = gym.make(ENV_ID, T=0.2)  # t_from = 5 s would leave no cost window
    assert env.unwrapped.scenario.t_from == pytest.approx(0.1)
    env.reset(seed=0)
    infos = [env.step(np.array([0.01]))[4] for _ in range(200)]
    assert infos[99]["J_e_int"] == 0.0 < infos[101]["J_e_int"]  # costs count from t > 0.1 s
    # a T the default t_from fits keeps it: the costs are the replay's (adrc_mj.simulate with that T)
    assert gym.make(ENV_ID, T=7.0).unwrapped.scenario.t_from == MountScenario().t_from == 5.0
    assert gym.make(ENV_ID, T=2.0, t_from=0.5).unwrapped.scenario.t_from == 0.5
    env = gym.make(ENV_ID)  # reset options: the same rule, on the env's scenario
    env.reset(seed=0, options={"T": 1.0})
    assert env.unwrapped.scenario.t_from == pytest.approx(0.5)
    with pytest.raises(ValueError, match="t_from"):
        gym.make(ENV_ID, T=2.0, t_from=3.0)


def test_time_limit_and_the_env_truncate_at_the_same_step():
    spec = gym.spec(ENV_ID)
    scn = MountScenario()
    assert spec.max_episode_steps == round(scn.T / scn.mount.Ts) == 20_000
    limited, own = gym.make(ENV_ID), gym.make(ENV_ID, max_episode_steps=-1)  # TimeLimit, and the env alone
    for env in (limited, own):
        env.reset(seed=0)
        flags = [env.step(np.zeros(1))[3] for _ in range(spec.max_episode_steps)]
        assert flags.index(True) == spec.max_episode_steps - 1
    short = gym.make(ENV_ID, T=0.5)  # a shorter T: the env's own truncation, long before the TimeLimit's
    short.reset(seed=0)
    assert [short.step(np.zeros(1))[3] for _ in range(500)].index(True) == 499


def test_make_warns_when_its_time_limit_would_end_a_longer_episode_early():
    import warnings
    with pytest.warns(UserWarning, match="T=30 s is 30000 steps, longer than the registered max_episode_steps="
                                         "20000: unless gym.make was given max_episode_steps=30000"):
        gym.make(ENV_ID, T=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        gym.make(ENV_ID, T=20.0)


def test_reset_info_has_the_step_info_keys_at_t_zero():
    env = TelescopeMountEnv()
    _, info0 = env.reset(seed=0)
    az = {name: env.data.qpos[env.model.jnt_qposadr[env.model.joint(name).id]] for name in ("az_motor", "az_flex")}
    _, _, _, _, info1 = env.step(np.array([0.01]))
    assert set(info0) == set(info1)
    assert info0["t"] == 0.0 and info0["diverged"] is False
    assert info0["q"] == az["az_motor"] and info0["q_load"] == az["az_motor"] + az["az_flex"]
    assert all(info0[k] == 0.0 for k in ("J_e", "J_u", "J_e_int", "J_u_int", "saturated", "tau_applied"))


def test_step_before_reset_is_a_clear_error():
    env = TelescopeMountEnv()
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        env.step(np.zeros(1))
    env.reset(seed=0)
    env.step(np.zeros(1))
