"""The replay's recorded signals, the env's reward and saturation count, the spectrum: properties that fail when
the physics or the bookkeeping is wrong (a flipped sign, two swapped signals, a lost factor)."""
import math

import gymnasium as gym
import numpy as np
import pytest

import adrc_mj  # noqa: F401
from adrc_mj import replay_many
from adrc_mj.core.friction import LuGre
from adrc_mj.core.metrics import ARCSEC, amplitude_spectrum
from adrc_mj.mount.params import ENCODER_QUANTUM
from adrc_mj.scenarios import SCENARIOS

ENV_ID = "adrc_mj/TelescopeMount-v0"
SCN = SCENARIOS["mount"]


@pytest.fixture(scope="module")
def reso():
    (res,) = replay_many([{"observer": "reso", "omega_o": 80.0, "overrides": {"T": 6.0}, "record": True}])
    return res


def test_reward_is_minus_the_true_error_in_arcsec():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    for a in (0.0, 0.02, -0.05):
        _, reward, _, _, info = env.step(np.array([a]))
        assert reward == -abs(info["e"]) * ARCSEC and reward <= 0.0
        assert info["e"] == pytest.approx(2.89e-4 * math.sin(0.4 * math.pi * info["t"]) - info["q"], abs=1e-18)


def test_saturation_counts_only_saturated_steps():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    for _ in range(5):
        *_, info = env.step(np.array([0.5]))
    assert info["saturated"] == 0.0  # a command inside the limit
    for _ in range(5):
        *_, info = env.step(np.array([1.5]))
    limit = env.unwrapped.torque_limit  # the current loop (0.7 ms) has nearly reached the limit after 5 ms
    assert info["saturated"] == 0.5 and 0.998 * limit < info["tau_applied"] <= limit


def test_amplitude_spectrum_of_a_known_sinusoid():
    t = np.arange(0, 15, 1e-3)
    w, amp = amplitude_spectrum(t, 3e-6 * np.sin(46.9 * t) + 1e-6 * np.cos(75.0 * t))
    for freq, a in ((46.9, 3e-6), (75.0, 1e-6)):
        near = np.abs(w - freq) < 0.6
        assert amp[near].max() == pytest.approx(a, rel=0.02)
        assert abs(w[near][np.argmax(amp[near])] - freq) < 0.45  # the peak sits on its bin


def test_recorded_signals_rebuild_eq3(reso):
    s, ctl = reso.signals, SCN.controller
    # the command of period k comes from the estimates used at k and the reading that opened it (end of k-1)
    e_meas = s["q_d"][:-1] - s["q_meas"][:-1]
    tau = s["h_m_hat"][1:] + ctl.J_hat * (s["f_hat"][1:] + ctl.kp * e_meas + ctl.kd * s["e_dot_hat"][1:])
    assert np.allclose(s["tau_cmd"][1:], tau, rtol=1e-9, atol=1e-12)
    assert np.allclose(s["e"], s["q_d"] - s["q"], rtol=0, atol=1e-18)


def test_recorded_h_m_hat_is_the_friction_model_on_the_estimated_velocity(reso):
    s = reso.signals
    model = LuGre(SCN.controller.friction_model.params())
    t0 = np.arange(len(s["q"])) * 1e-3  # the start of each period
    dq_d = 2.89e-4 * 0.4 * np.pi * np.cos(0.4 * np.pi * t0)
    h = [model.step(v - ed, 1e-3) for v, ed in zip(dq_d, s["e_dot_hat"])]
    assert np.allclose(s["h_m_hat"], h, rtol=1e-9, atol=1e-12)


def test_recorded_disturbance_is_the_rk4_mean_over_the_period(reso):
    # the torque RK4 applies over a step: its stages' weights 1/6, 4/6 (two stages at the middle) and 1/6
    d = SCN.mount.disturbance
    k = np.arange(len(reso.t))
    at = [d.amplitude * np.sin(d.omega * (k * 1e-3 + c) + d.phase) for c in (0.0, 5e-4, 1e-3)]
    # the engine's time is a running sum of substeps: 1e-12 s off the exact product after 6000 periods
    assert np.allclose(reso.signals["tau_disturbance"], (at[0] + 4 * at[1] + at[2]) / 6, rtol=0, atol=1e-9)


def test_encoder_quantises_to_its_32_bit_quantum():
    (res,) = replay_many([{"observer": "eso3", "omega_o": 140.0, "record": True,
                           "overrides": {"T": 5.2, "mount.encoder.noise_std": 0.0, "mount.encoder.delay": False}}])
    q_meas, q = res.signals["q_meas"], res.signals["q"]
    steps = q_meas / ENCODER_QUANTUM
    assert np.allclose(steps, np.round(steps), rtol=0, atol=1e-6) and len(np.unique(np.round(steps))) > 100
    assert np.max(np.abs(q_meas - q)) <= ENCODER_QUANTUM / 2 * (1 + 1e-9)


def test_the_controller_switches_on_at_t_on():
    (res,) = replay_many([{"observer": "eso3", "omega_o": 140.0, "record": True,
                           "overrides": {"T": 5.2, "controller.t_on": 0.5}}])
    k_on = int(round(0.5 / 1e-3))
    assert np.all(res.signals["tau_cmd"][:k_on] == 0.0) and np.all(res.signals["tau_cmd"][k_on:k_on + 50] != 0.0)


def test_reso_notches_the_disturbance_at_omega_r_not_elsewhere():
    def line(w):  # RESO's residual disturbance line against ESO n=3's, the disturbance at w
        runs = [{"observer": o, "omega_o": om, "record": True, "overrides": {"mount.disturbance.omega": w}}
                for o, om in (("eso3", 140.0), ("reso", 80.0))]
        amps = []
        for r in replay_many(runs):
            k = r.t >= 5.0
            f, a = amplitude_spectrum(r.t[k], r.signals["e"][k])
            amps.append(a[np.abs(f - w) < 1.0].max())
        return amps[1] / amps[0]
    at, off = line(46.9), line(40.0)
    assert at < 0.1 and at < 0.5 * off  # measured 0.073 at omega_r = 46.9, 0.23 at 40 rad/s
