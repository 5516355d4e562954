"""The observer core: poles, convergence, exact discretisation, the paper's typos, and bad input."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from adrc_mj.core.observers import (OBSERVERS, am_kappa, check_am_kappa, error_model, luenberger_gains, make_observer,
                                    paper_kappa)

W_R = 15.0


def binomial_poly(root, degree):
    return np.poly(np.full(degree, -root))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7])
def test_luenberger_eso_poles_all_at_minus_omega(n):
    obs = make_observer(f"eso{n}", 50.0)
    assert np.allclose(np.poly(obs.F), binomial_poly(50.0, n), rtol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_am_closed_form_puts_all_poles_at_minus_lam_omega(n):
    lam, w = 0.3, 40.0
    obs = make_observer(f"am-eso{n}", w, kappa=am_kappa(n, lam))
    assert obs.size == 2 * (n - 1)
    assert np.allclose(np.poly(obs.F), binomial_poly(lam * w, 2 * (n - 1)), rtol=1e-8)


def test_paper_kappa_is_the_closed_form():
    assert np.allclose(paper_kappa(3), [[0.8, 0.48], [0.8, 0.16]])
    assert np.allclose(paper_kappa(5), [[0.6, 0.36], [0.6, 0.135], [0.6, 0.06], [0.6, 0.0225]])


def test_am_n3_paper_set_is_hurwitz_with_slowest_pole_at_0_2_omega():
    obs = make_observer("am-eso3", 100.0)
    assert np.isclose(obs.poles.real.max(), -20.0, rtol=1e-9)


def test_printed_innovation_sign_is_unstable():
    # eq. (4) as printed: x_hat' = A x_hat + l (y_hat - y)  ->  error dynamics A + l c
    A, _, c = error_model(3)
    printed = A + np.outer(luenberger_gains(3, 10.0), c)
    assert np.linalg.eigvals(printed).real.max() > 0
    assert make_observer("eso3", 10.0).poles.real.max() < 0


def _estimation_error(obs, z0, A_true, t):
    """Run the true error-domain model z' = A_true z (u = 0) and the observer on y = z_1, exactly."""
    n, m = A_true.shape[0], obs.size
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A_true
    M[n:, :n] = np.outer(obs.G[:, 0], np.eye(n)[0])
    M[n:, n:] = obs.F
    X = expm(M * t) @ np.r_[z0, np.zeros(m)]
    return obs.C @ X[n:] - X[[0, 1, 2]]


# AM RESO is unstable for 2.14 < omega_o / omega_r < 8.05 and slow just above: give it a wide margin
BANDWIDTH = {"eso3": 40.0, "eso5": 40.0, "reso": 40.0, "am-eso3": 100.0, "am-eso5": 100.0, "am-reso": 400.0}


@pytest.mark.parametrize("name", OBSERVERS)
def test_every_observer_converges_to_a_constant_disturbance(name):
    obs = make_observer(name, BANDWIDTH[name], omega_r=W_R)
    A, _, _ = error_model(obs.order, obs.omega_r)
    z0 = np.zeros(obs.order)
    z0[2] = 1.7  # constant f
    assert np.abs(_estimation_error(obs, z0, A, 8.0)).max() < 1e-8


@pytest.mark.parametrize("name", ["reso", "am-reso"])
def test_resonant_observers_track_a_sinusoid_at_omega_r_exactly(name):
    obs = make_observer(name, 150.0, omega_r=W_R)
    A, _, _ = error_model(5, W_R)  # f = sin(omega_r t): f''' = -omega_r^2 f'
    z0 = np.array([0.0, 0.0, 0.0, W_R, 0.0])
    assert np.abs(_estimation_error(obs, z0, A, 10.0)).max() < 1e-8


@pytest.mark.parametrize("name", ["eso3", "eso5", "am-eso3", "am-eso5"])
def test_plain_esos_lag_a_sinusoid_with_an_error_that_falls_with_omega_o(name):
    A, _, _ = error_model(5, W_R)
    z0 = np.array([0.0, 0.0, 0.0, W_R, 0.0])  # f = sin(omega_r t)
    errors = []
    for w in (30.0, 300.0):
        obs = make_observer(name, w)
        errors.append(max(abs(_estimation_error(obs, z0, A, t)[2]) for t in np.linspace(10, 10.4, 9)))
    assert errors[0] > 1e-4 and errors[1] < errors[0] / 5


@pytest.mark.parametrize("name", OBSERVERS)
def test_exact_discretisation_equals_continuous_solution(name):
    obs = make_observer(name, 150.0, omega_r=W_R)
    Ts = 2e-3
    disc = obs.discretise(Ts)
    rng = np.random.default_rng(1)
    inputs = rng.normal(size=(25, 2))
    x = np.zeros(obs.size)
    x_ode = x.copy()
    for y, u in inputs:
        x = disc.step(x, y, u)
        sol = solve_ivp(lambda t, s, y=y, u=u: obs.derivative(s, y, u), (0, Ts), x_ode, rtol=1e-11, atol=1e-12,
                        method="DOP853")
        x_ode = sol.y[:, -1]
    assert np.allclose(x, x_ode, rtol=1e-7, atol=1e-9 * np.abs(x_ode).max())


def test_am_reso_last_block_uses_its_own_z4_estimate():
    obs = make_observer("am-reso", 200.0, omega_r=W_R)
    k42 = paper_kappa(5)[3, 1]
    # xi_42' = -omega_r^2 xi_41 + omega_o^2 k42 (xi_32 - xi_41)
    assert np.isclose(obs.F[7, 6], -W_R**2 - 200.0**2 * k42)
    assert np.isclose(obs.F[7, 5], 200.0**2 * k42)


@pytest.mark.parametrize("bad", ["eso", "eso1", "am-reso3", "luenberger", "", None])
def test_unknown_observer_names_the_value(bad):
    with pytest.raises(ValueError, match="unknown observer|2 <= n"):
        make_observer(bad, 10.0)


@pytest.mark.parametrize("omega", [0.0, -5.0, math.nan, math.inf, True, "10", None])
def test_bad_bandwidth_is_rejected(omega):
    with pytest.raises(ValueError, match="omega_o"):
        make_observer("eso3", omega)


def test_reso_needs_omega_r_and_rejects_an_unstable_pairing():
    with pytest.raises(ValueError, match="omega_r"):
        make_observer("reso", 10.0)
    with pytest.raises(ValueError, match="not Hurwitz"):
        make_observer("reso", 3.0, omega_r=W_R)  # binomial gains cannot hold omega_r far above omega_o


def test_non_hurwitz_kappa_is_rejected_with_its_values():
    with pytest.raises(ValueError, match="not Hurwitz"):
        check_am_kappa([[0.6, 0.36], [-0.6, 0.135]])
    with pytest.raises(ValueError, match="shape"):
        make_observer("am-eso5", 10.0, kappa=paper_kappa(3))
    with pytest.raises(ValueError, match="lam"):
        am_kappa(4, lam=-0.1)
    with pytest.raises(ValueError, match="Astolfi"):
        make_observer("eso3", 10.0, kappa=paper_kappa(3))


def test_discretise_rejects_non_positive_period():
    with pytest.raises(ValueError, match="Ts"):
        make_observer("eso3", 10.0).discretise(0.0)


def test_orders_whose_repeated_poles_drift_in_double_precision_are_refused():
    # eso13's 13-fold pole at -10 comes out between -11 and -9 (eps^(1/13) of rounding): not the observer asked for
    with pytest.raises(ValueError, match=r"eso13 at omega_o=10 cannot be represented.*designed at -10.*allowed 10 %"):
        make_observer("eso13", 10.0)
    with pytest.raises(ValueError, match=r"am_kappa\(8, lam=0.3\) cannot be represented"):
        make_observer("am-eso8", 10.0)  # its 14-fold pole would otherwise read as "not Hurwitz"
    with pytest.raises(ValueError, match=r"n=50 in 'eso50' is not allowed: 2 <= n <= 20"):
        make_observer("eso50", 10.0)  # refused before its matrices are built
    with pytest.raises(ValueError, match=r"am_kappa\(9, lam=0.3\) cannot be represented"):
        check_am_kappa(am_kappa(9))
    for name in ("eso11", "am-eso6"):  # the highest orders that hold their poles at any omega_o
        poles = make_observer(name, 10.0).poles
        design = -10.0 * (0.3 if name.startswith("am") else 1.0)
        assert np.abs(poles - design).max() < 0.1 * abs(design)


def test_a_resonant_frequency_must_be_a_positive_number():
    for bad in (True, "15", 0.0, math.nan):
        with pytest.raises(ValueError, match="omega_r"):
            make_observer("reso", 80.0, omega_r=bad)
