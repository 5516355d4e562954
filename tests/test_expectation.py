"""Expected costs in closed form: exact against unit-sample responses, and against Monte Carlo."""
import numpy as np
import pytest

from adrc_mj import linear, make_observer, simulate
from adrc_mj.expectation import expected_costs, moments
from adrc_mj.scenarios import get_scenario

# A short run with every event inside it (disturbance, switch-on, reference step) and a hold (13 ms) that does
# not divide the propagation's chunks.
SHORT = {"T": 1.5, "disturbance.start": 0.3, "controller.t_on": 0.5, "reference.step_time": 0.7,
         "noise.hold": 0.013}


def _unit_responses(scn, obs):
    """Response of every output to each held noise sample alone, shape (len(t), outputs, samples)."""
    loop = linear.closed_loop(scn, obs)
    holds = linear.schedule(scn, loop).holds
    _, mean = linear.propagate(scn, obs, noise=np.zeros((len(holds), 1)))
    _, unit = linear.propagate(scn, obs, noise=np.eye(len(holds)))
    return mean, {k: unit[k] - mean[k] for k in unit}


@pytest.mark.parametrize("obs", ["eso3", "am-reso"])
def test_variance_is_the_sum_of_squared_unit_sample_responses(obs):
    scn = get_scenario("sim-noisy", SHORT)
    o = make_observer(obs, 140.34 if obs == "am-reso" else 586.76, omega_r=15.0)
    mean, h = _unit_responses(scn, o)
    t, mu, var = moments(scn, o)
    s2 = scn.noise.variance
    for col, signal in enumerate([h["e"], h["tau"], h["f_ref"] - h["f_hat"], h["f"] - h["f_hat"]]):
        want = s2 * np.sum(signal**2, axis=1)
        assert np.max(np.abs(var[:, col] - want)) <= 1e-9 * np.max(want)
    assert np.allclose(mu[:, 1], mean["tau"][:, 0], rtol=0, atol=1e-12)
    k_on = int(round(scn.controller.t_on / scn.dt))
    assert var[k_on - 1, 1] == 0.0 < var[k_on, 1]  # no torque, hence no torque noise, before switch-on


def test_J_u_standard_deviation_is_exact():
    scn = get_scenario("sim-noisy", SHORT)
    o = make_observer("eso5", 76.94)
    mean, h = _unit_responses(scn, o)
    dt = scn.dt
    c = np.full(len(mean["tau"]), dt)
    c[[0, -1]] /= 2
    mu, H, s2 = mean["tau"][:, 0], h["tau"], scn.noise.variance
    # J_u = sum_k c_k (mu_k + H_k w)^2, w ~ N(0, s2 I): a Gaussian quadratic form
    lin = H.T @ (c * mu)
    Q = H.T @ (c[:, None] * H)
    var = 4 * s2 * lin @ lin + 2 * s2**2 * np.sum(Q * Q)
    mean_J_u = np.sum(c * mu**2) + s2 * np.trace(Q)
    row = expected_costs(scn, "eso5", 76.94)
    assert row["J_u"] == pytest.approx(mean_J_u, rel=1e-9)
    assert row["J_u_std"] == pytest.approx(np.sqrt(var), rel=1e-8)


def test_expected_costs_agree_with_monte_carlo():
    scn = get_scenario("sim-noisy", SHORT)
    S = 400
    mc = simulate(scn, "eso3", 586.76, seeds=range(S)).costs
    row = expected_costs(scn, "eso3", 586.76)
    for key in ("J_e", "J_u", "J_f", "J_f_true"):
        sample = mc[key]
        se = sample.std(ddof=1) / np.sqrt(S)
        assert abs(row[key] - sample.mean()) < 3 * se, key
        # the one-run std: J_u's is exact, the others a lower bound within 6 %; a 400-run std is good to ~4 %
        assert row[key + "_std"] == pytest.approx(sample.std(ddof=1), rel=0.12), key


def test_noise_free_expectation_is_the_run_itself():
    row = expected_costs("sim-clean", "am-reso")
    run = simulate("sim-clean", "am-reso").costs
    for key in run:
        assert row[key] == pytest.approx(run[key], rel=1e-12)
        assert row[key + "_std"] == 0.0


def test_expected_costs_refuse_the_mount_and_bad_observers():
    with pytest.raises(ValueError, match="linear"):
        expected_costs("mount", "reso", 80.0)
    with pytest.raises(ValueError, match="eso9x"):
        expected_costs("sim-noisy", "eso9x", 80.0)
