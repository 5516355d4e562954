"""The sampled ADR controller: predictive estimator, applied-torque feedback, friction model, errors."""
import numpy as np
import pytest

from adrc_mj.core.controller import Controller
from adrc_mj.core.friction import LuGre, LuGreParams
from adrc_mj.core.observers import make_observer
from adrc_mj.mount.params import Friction
from adrc_mj.mount.policy import ADRCPolicy
from adrc_mj.mount.scenario import MountController


def test_policy_runs_the_exact_zoh_observer():
    pol = ADRCPolicy("am-eso5", 300.0, Ts=1e-3, controller=Controller(J_hat=30.0, t_on=0.0))  # h_m_hat = 0
    disc = make_observer("am-eso5", 300.0).discretise(1e-3)
    rng = np.random.default_rng(0)
    x = np.zeros(disc.Ad.shape[0])
    for q_meas, q_d, tau_applied in rng.normal(size=(50, 3)) * [1e-4, 1e-4, 3.0]:
        pol.torque(q_meas, q_d, 0.0)
        pol.update(tau_applied)
        x = disc.step(x, q_d - q_meas, tau_applied / 30.0)
    assert np.allclose(pol.x, x, rtol=1e-12, atol=1e-15)


def test_estimator_is_predictive_the_estimate_at_k_ignores_y_k():
    def run(last_reading):
        pol = ADRCPolicy("eso3", 100.0, controller=Controller(J_hat=30.0, t_on=0.0))
        for k in range(10):
            pol.torque(1e-5 * k, 0.0, 0.0)
            pol.update(0.5)
        tau = pol.torque(last_reading, 0.0, 0.0)
        return tau, pol.e_dot_hat, pol.f_hat
    (tau_a, v_a, f_a), (tau_b, v_b, f_b) = run(0.0), run(1e-4)
    assert (v_a, f_a) == (v_b, f_b)  # x_k has seen y up to k-1 only
    assert tau_a - tau_b == pytest.approx(30.0 * 4.0 * 1e-4)  # y_k enters through kp e alone


def test_observer_is_fed_the_applied_torque():
    pols = [ADRCPolicy("reso", 80.0, controller=Controller(J_hat=30.0, t_on=0.0)) for _ in range(2)]
    for pol, applied in zip(pols, (1.0, 2.0)):
        pol.torque(0.0, 1e-5, 0.0)
        pol.update(applied)
    assert not np.allclose(pols[0].x, pols[1].x)


def test_h_m_hat_is_the_scaled_lugre_model_on_the_estimated_velocity():
    params = LuGreParams()
    model = Friction(level=1.2, viscous=1.2, lugre=params)
    pol = ADRCPolicy("eso3", 100.0, controller=MountController(J_hat=30.0, t_on=0.0, friction_model=model))
    ref = LuGre(params.scaled(1.2))
    for k in range(20):
        dq_d = 1e-3 * np.cos(0.1 * k)
        pol.torque(0.0, 0.0, dq_d)
        assert pol.h_m_hat == pytest.approx(ref.step(dq_d - pol.e_dot_hat, 1e-3), rel=1e-12)
        pol.update(pol.h_m_hat)


def test_switch_on_and_saturation():
    pol = ADRCPolicy("eso3", 100.0, controller=Controller(J_hat=30.0, t_on=0.005, tau_max=0.01))
    taus = []
    for _ in range(10):
        taus.append(pol.torque(0.0, 1e-3, 0.0))
        pol.update(taus[-1])
    assert taus[:5] == [0.0] * 5
    assert max(abs(t) for t in taus[5:]) == pytest.approx(0.01)


def test_call_order_and_bad_input_are_errors():
    pol = ADRCPolicy("eso5", 80.0)
    with pytest.raises(RuntimeError, match="update"):
        pol.update(0.0)
    pol.torque(0.0, 0.0, 0.0)
    with pytest.raises(RuntimeError, match="twice"):
        pol.torque(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="unknown observer"):
        ADRCPolicy("eso-x", 80.0)
    with pytest.raises(ValueError, match="Ts"):
        ADRCPolicy("eso3", 80.0, Ts=0.0)
    with pytest.raises(ValueError, match="not Hurwitz"):
        ADRCPolicy("am-reso", 200.0, omega_r=46.9)  # inside AM RESO's unstable band


def test_reset_of_some_controllers_clears_their_pending_measurement():
    """After the vector env's autoreset, a controller that was reset must not feed its observer the torque of the
    episode that ended: its first action is a fresh controller's."""
    rng = np.random.default_rng(1)
    obs = np.column_stack([rng.normal(0, 1e-5, (3, 2)), rng.normal(0, 1e-4, (3, 2)), rng.normal(0, 3, (3, 1))])
    batch = ADRCPolicy("reso", 80.0, n=3)
    for _ in range(5):
        batch(obs)  # every controller now holds a measurement to correct its observer with
    batch.reset([1])
    first = batch(obs)
    fresh = ADRCPolicy("reso", 80.0)(obs[1])
    assert first[1] == fresh[0] and first[0] != first[1]


def test_a_batch_refuses_bad_observations_and_names_the_controller_that_diverged():
    pol = ADRCPolicy("reso", 80.0, n=3)
    obs = np.zeros((3, 5))
    with pytest.raises(ValueError, match=r"a batch of 2 observations .* build the policy with n=2"):
        pol(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="shape"):
        pol(np.zeros((3, 4)))
    bad = obs.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        pol(bad)
    assert not pol._pending.any() and pol.k == 0  # refused before anything was done
    big = obs.copy()
    big[2, 0] = 1e308  # an encoder reading whose command overflows
    with pytest.raises(FloatingPointError, match="in controller 2"):
        pol(big)
    fresh, single = ADRCPolicy("reso", 80.0, n=3), ADRCPolicy("reso", 80.0)
    obs[:, 0] = [1e-5, 2e-5, 3e-5]
    action = fresh(obs)
    assert action.shape == (3, 1) and single(obs[1]).shape == (1,)
    assert action[1, 0] == ADRCPolicy("reso", 80.0)(obs[1])[0] != action[2, 0]  # each its own observation


def test_a_batch_on_the_worker_pool_is_bit_for_bit_each_controller_alone():
    # 64 controllers: the step is shared between the caller and the pool's workers (chunks of 32)
    from adrc_mj.mount import engine as E

    n, rng = 64, np.random.default_rng(3)
    batch = ADRCPolicy.stack([ADRCPolicy(obs, w, n=n // 4) for obs, w in
                              (("reso", 80.0), ("eso3", 140.0), ("am-eso5", 300.0), ("am-reso", 600.0))])
    alone = [ADRCPolicy(obs, w) for obs, w in (("reso", 80.0), ("eso3", 140.0), ("am-eso5", 300.0),
                                               ("am-reso", 600.0)) for _ in range(n // 4)]
    assert E.POOL.size() >= 1 or E.numba.get_num_threads() == 1
    obs = np.zeros((n, 5))
    for k in range(300):
        obs[:, 0] = 1e-4 * np.sin(1e-2 * k + np.arange(n)) + 1e-7 * rng.standard_normal(n)
        obs[:, 1:4] = [1e-4, 1e-3, 0.0]
        action = batch(obs)
        expected = [p(obs[i])[0] for i, p in enumerate(alone)]
        assert np.array_equal(action[:, 0], expected), k
        obs[:, 4] = 50.0 * np.clip(action[:, 0], -1, 1)
    assert len(set(action[:, 0])) == n  # each its own observation and controller
