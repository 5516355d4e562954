"""Expected costs in closed form: exact against unit-sample responses, and against Monte Carlo."""
import numpy as np
import pytest

from adrc_mj import make_observer, simulate
from adrc_mj.study import linear
from adrc_mj.study.expectation import expected_costs, moments
from adrc_mj.scenarios import get_scenario

# A short run with every event inside it (disturbance, switch-on, reference step) and a hold (13 ms) that does
# not divide the propagation's chunks.
SHORT = {"T": 1.5, "disturbance.start": 0.3, "controller.t_on": 0.5, "reference.step_time": 0.7,
         "noise.hold": 0.013}


def _unit_responses(scn, obs):
    """Response of every output to each held noise sample alone, shape (len(t), outputs, samples)."""
    holds = _holds(scn, obs)
    _, mean = linear.trace(linear.propagate(scn, obs, noise=np.zeros((len(holds), 1))))
    _, unit = linear.trace(linear.propagate(scn, obs, noise=np.eye(len(holds))))
    return mean, {k: unit[k] - mean[k] for k in unit}


def _holds(scn, obs):
    return linear.schedule(scn, linear.closed_loop(scn, obs)).holds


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
    """J_u = sum over chunks c and cost-grid samples i of w_i (rho_i X_c)^2, and X_c is the noise-free state plus
    G_c w: a Gaussian quadratic form in the held samples w ~ N(0, s2 I), whose mean and variance are known."""
    scn = get_scenario("sim-noisy", SHORT)
    o = make_observer("eso5", 76.94)
    H = len(_holds(scn, o))
    mean, unit = (linear.propagate(scn, o, noise=noise) for noise in (np.zeros((H, 1)), np.eye(H)))
    grid = mean.grid
    assert grid.m == 2  # eso5's fastest pole (140 rad/s) splits the 1 ms output step
    mu, G, c = [], [], []
    for k, (L, mode) in enumerate(zip(mean.lengths.tolist(), mean.modes.tolist())):
        tau = grid.rows(mode, L * grid.m)[1]  # the torque's row at each cost-grid sample of chunk k
        mu.append(tau @ mean.X[k, :, 0])
        G.append(tau @ (unit.X[k] - mean.X[k]))
        c.append(grid.weights(L))
    mu, G, c, s2 = np.concatenate(mu), np.concatenate(G), np.concatenate(c), scn.noise.variance
    lin = G.T @ (c * mu)
    Q = G.T @ (c[:, None] * G)
    var = 4 * s2 * lin @ lin + 2 * s2**2 * np.sum(Q * Q)
    row = expected_costs(scn, "eso5", 76.94)
    assert row["J_u"] == pytest.approx(np.sum(c * mu**2) + s2 * np.trace(Q), rel=1e-9)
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


def test_expected_costs_are_converged_at_the_default_grid():
    coarse = expected_costs("sim-noisy", "eso3", 586.76)
    fine = expected_costs("sim-noisy", "eso3", 586.76, overrides={"dt": 1e-5})
    assert coarse["cost_dt"] < 2e-4 and fine["cost_dt"] == 1e-5
    for key in ("J_e", "J_u", "J_f", "J_f_true"):
        assert coarse[key] == pytest.approx(fine[key], rel=5e-4), key
        assert coarse[key + "_std"] == pytest.approx(fine[key + "_std"], rel=5e-4), key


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


@pytest.mark.parametrize("mu", [0.0, 0.7, -1.9])
def test_mehler_terms_of_the_absolute_value_are_the_exact_covariance_to_second_order(mu):
    """Cov(|x|, |y|) of two N(mu, s^2) samples with covariance C is a^2 C + b^2 C^2 + O(C^3) (module doc):
    the exact covariance, by one quadrature over x of |x| E[|y| | x], isolates each term."""
    from scipy.integrate import quad
    from scipy.special import erf

    from adrc_mj.study.expectation import _expected

    def folded(m, s):  # E|y| for y ~ N(m, s^2)
        return s * np.sqrt(2 / np.pi) * np.exp(-m**2 / (2 * s**2)) + m * erf(m / (np.sqrt(2) * s))

    s, rho = 1.3, 0.04
    C = rho * s**2
    g, a, b = (v[0, 0] for v in _expected(np.full((4, 1), mu), np.full((4, 1), s**2)))  # row 0: J_e, |x|
    assert g == pytest.approx(folded(mu, s), rel=1e-12)
    joint = quad(lambda x: abs(x) * folded(mu + rho * (x - mu), s * np.sqrt(1 - rho**2))
                 * np.exp(-(x - mu)**2 / (2 * s**2)) / (s * np.sqrt(2 * np.pi)), -np.inf, np.inf,
                 epsabs=1e-13, epsrel=1e-13)[0]
    cov = joint - g**2
    assert cov == pytest.approx(a**2 * C + b**2 * C**2, rel=2e-3)
    assert cov - a**2 * C == pytest.approx(b**2 * C**2, rel=0.05)  # the second-order term alone
