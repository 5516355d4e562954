"""The paper's simulation study: Tables 1-2 as regressions, the readings of the printed paper, exactness."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from adrc_mj import OBSERVERS, make_observer, simulate
from adrc_mj.study import linear
from adrc_mj.core.metrics import COSTS, simpson_weights
from adrc_mj.core.observers import paper_kappa
from adrc_mj.core.paper import TABLES, paper_row
from adrc_mj.scenarios import get_scenario


@pytest.fixture(scope="module")
def table1():
    return {obs: simulate("sim-clean", obs) for obs in OBSERVERS}


@pytest.mark.parametrize("obs", OBSERVERS)
def test_table1_within_one_percent(table1, obs):
    paper = paper_row(1, obs)
    costs = table1[obs].costs
    assert round(costs["J_e"], 2) == paper["J_e"]
    assert costs["J_u"] == pytest.approx(paper["J_u"], rel=0.01)
    assert costs["J_f"] == pytest.approx(paper["J_f"], rel=0.01)


def test_costs_are_integrals_not_means(table1):
    # the paper prints (1/T) int ...; with it J_u would be 20x below Table 1
    J_u = table1["eso3"].costs["J_u"]
    assert J_u / 20.0 < 0.06 * paper_row(1, "eso3")["J_u"] < J_u


def test_J_f_is_against_f_without_the_reference_acceleration(table1):
    r = table1["reso"]
    # against the full f of eq. (2) RESO's estimate error is much smaller than the table's 1.05
    assert r.costs["J_f_true"] < 0.5 * paper_row(1, "reso")["J_f"]


def _costs_with(obs):
    run = linear.propagate(get_scenario("sim-clean"), obs)
    return {k: float(v[0]) for k, v in linear.costs(run).items()}


def test_printed_am_gain_0_025_fits_the_table_worse_than_0_0225(table1):
    printed = paper_kappa(5).copy()
    printed[3, 1] = 0.025
    alt = _costs_with(make_observer("am-reso", 129.61, 15.0, kappa=printed))
    paper = paper_row(1, "am-reso")["J_f"]
    assert abs(alt["J_f"] / paper - 1) > 0.1  # printed gain: J_f 2.44 against 2.15
    assert abs(table1["am-reso"].costs["J_f"] / paper - 1) < 0.01


def test_am_reso_with_the_paper_map_xi32_is_30_percent_off_in_J_f():
    obs = make_observer("am-reso", 129.61, 15.0)
    F = obs.F.copy()
    F[7, 6] += 15.0**2  # move -omega_r^2 from xi_41 (own block) to xi_32 (z_hat_4 of the map L)
    F[7, 5] -= 15.0**2
    alt = _costs_with(dataclasses.replace(obs, F=F))
    assert alt["J_f"] / paper_row(1, "am-reso")["J_f"] - 1 < -0.25


@pytest.mark.parametrize("obs", OBSERVERS)
def test_table2_mean_within_ten_percent_over_20_seeds(obs):
    res = simulate("sim-noisy", obs, seeds=range(20))
    paper = paper_row(2, obs)
    for key in ("J_u", "J_f"):
        mean, std = np.mean(res.costs[key]), np.std(res.costs[key])
        assert abs(mean / paper[key] - 1) < 0.10, (key, mean, paper[key])
        assert std < 0.1 * mean


def test_printed_noise_variance_does_not_fit_table2():
    res = simulate("sim-noisy-printed", "eso3", seeds=range(3))
    assert np.mean(res.costs["J_u"]) > 40 * paper_row(2, "eso3")["J_u"]


def test_seeded_batch_equals_single_runs():
    batch = simulate("sim-noisy", "eso5", seeds=[3, 7])
    single = simulate("sim-noisy", "eso5", seed=7)
    assert np.allclose(batch.signals["tau"][:, 1], single.tau, rtol=0, atol=1e-9)
    assert batch.costs["J_u"][1] == pytest.approx(single.costs["J_u"], rel=1e-10)
    assert not np.array_equal(batch.signals["tau"][:, 0], single.tau)


@pytest.mark.parametrize("obs", ["eso3", "reso", "am-reso"])
def test_clean_costs_are_converged_at_the_default_grid(obs):
    """No rule spans the disturbance's switch-on at 5 s: a trapezoid across it added (dt/2) |jump of f_ref| =
    4.85e-4 to every J_f (2e-4 of ESO n=3's)."""
    coarse = simulate("sim-clean", obs, trace=False).costs
    fine = simulate("sim-clean", obs, overrides={"dt": 1e-5}, trace=False).costs
    for key in COSTS:
        assert coarse[key] == pytest.approx(fine[key], rel=1e-5), key


@pytest.mark.parametrize("obs", ["eso3", "am-eso3"])
def test_noisy_costs_are_converged_at_the_default_grid(obs):
    """Each new noise sample starts a transient of the fastest modes (about 1/omega_o long); on the 1 ms output
    grid the trapezoid missed 4 % of ESO n=3's J_u and J_f. The cost grid follows the fastest pole."""
    coarse = simulate("sim-noisy", obs, seeds=range(4), trace=False)
    fine = simulate("sim-noisy", obs, overrides={"dt": 1e-5}, seeds=range(4), trace=False)
    assert coarse.cost_dt < 2e-4 and fine.cost_dt == 1e-5
    for key in COSTS:
        assert coarse.costs[key] == pytest.approx(fine.costs[key], rel=5e-4), key


@pytest.mark.parametrize("K", [2, 3, 4, 5, 8, 11])
def test_simpson_weights_integrate_cubics_exactly(K):
    x = np.arange(K + 1.0)
    for p in range(4):
        assert simpson_weights(K) @ x**p == pytest.approx(K ** (p + 1) / (p + 1), rel=1e-13)
    assert simpson_weights(1) @ np.array([1.0, 3.0]) == 2.0
    with pytest.raises(ValueError, match="K=0"):
        simpson_weights(0)


def test_a_switched_on_signal_integrates_to_its_closed_form():
    """x = A sin(w t) + B from t_s on, 0 before, as every cost signal of a hand-made loop: J_e = int |x| and
    J_u = int x^2 in closed form. A rule across the switch-on would be off by (dt/2) x(t_s) (4.5e-4 of J_e here),
    a piecewise trapezoid by (dt^2/12) [x'] (6e-6). The switch-on at 0.301 s makes a chunk of odd length (the 3/8
    rule)."""
    A, B, w, t_s, T = 1.0, 2.0, 60.0, 0.301, 1.0
    scn = get_scenario("sim-clean", {"T": T})
    M = np.array([[0.0, w, 0.0], [-w, 0.0, 0.0], [0.0, 0.0, 0.0]])  # s' = w c, c' = -w s, held k
    x = np.array([A, 0.0, 1.0])
    loop = linear.ClosedLoop((M, M), (np.zeros((len(linear.OUTPUTS), 3)),) * 2, {"w": 2}, (np.tile(x, (4, 1)),) * 2)
    k_s = round(t_s / scn.dt)
    sched = linear.Schedule(round(T / scn.dt), 0, {k_s: [(0, math.sin(w * t_s)), (1, math.cos(w * t_s)), (2, B)]},
                            np.zeros(0, dtype=int))
    run = linear.propagate_loop(scn, loop, sched, np.zeros((0, 1)))
    assert 45 in run.lengths.tolist()
    J = {k: float(v[0]) for k, v in linear.costs(run).items()}
    cos_part = (math.cos(w * t_s) - math.cos(w * T)) / w
    int_x = A * cos_part + B * (T - t_s)
    int_x2 = (A**2 * ((T - t_s) / 2 - (math.sin(2 * w * T) - math.sin(2 * w * t_s)) / (4 * w)) + 2 * A * B * cos_part
              + B**2 * (T - t_s))
    assert J["J_e"] == pytest.approx(int_x, rel=1e-8) and J["J_f"] == pytest.approx(int_x, rel=1e-8)
    assert J["J_u"] == pytest.approx(int_x2, rel=1e-8)


def test_costs_without_a_trace_equal_those_with_one():
    full = simulate("sim-noisy", "reso", seeds=[1, 2])
    bare = simulate("sim-noisy", "reso", seeds=[1, 2], trace=False)
    for key in COSTS:
        assert np.array_equal(full.costs[key], bare.costs[key])
    assert bare.t is None and bare.cost_dt == full.cost_dt == 1e-3  # reso's fastest pole needs no sub-steps
    with pytest.raises(AttributeError, match="trace=True"):
        bare.e


def test_exact_propagation_matches_an_independent_ode_integration():
    """Integrate plant, filter, disturbance, observer and eq. (3) as written, with an adaptive solver."""
    scn = get_scenario("sim-clean", {"T": 9.0})
    obs = make_observer("eso5", 68.58)
    ctl, ref, dist = scn.controller, scn.reference, scn.disturbance

    def rhs(t, s):
        q, qd, x_ref, xo = s[0], s[1], s[2:7], s[7:]
        r = ref.amplitude if t >= ref.step_time else 0.0
        dx = np.empty(5)
        dx[0] = (r - x_ref[0]) / ref.tau
        dx[1:] = (x_ref[:-1] - x_ref[1:]) / ref.tau
        e = x_ref[-1] - q
        e_hat, e_dot_hat, f_hat = obs.C @ xo
        tau = ctl.torque(t, e, e_dot_hat, f_hat)
        tau_star = dist.amplitude * math.sin(dist.omega * t) if t >= dist.start else 0.0
        qdd = tau - 2 * qd - q - tau_star
        return np.r_[qd, qdd, dx, obs.derivative(xo, e, tau)]

    t_eval = np.arange(0, 9.0 + 1e-9, 0.01)
    s, segments = np.zeros(7 + obs.size), [0.0, 1.0, 5.0, 7.5, 9.0]
    e_ode = []
    for a, b in zip(segments[:-1], segments[1:]):
        k = (t_eval >= a - 1e-12) & (t_eval < b - 1e-12)
        sol = solve_ivp(rhs, (a, b), s, method="Radau", t_eval=t_eval[k], rtol=1e-10, atol=1e-12)
        e_ode.append(sol.y[6] - sol.y[0])
        s = solve_ivp(rhs, (a, b), s, method="Radau", rtol=1e-10, atol=1e-12).y[:, -1]
    e_ode = np.concatenate(e_ode)
    res = simulate(scn, "eso5", 68.58)
    e_exact = res.e[::10][: len(e_ode)]
    assert np.abs(e_exact - e_ode).max() < 1e-6 * np.abs(e_ode).max() + 1e-9


def test_unknown_override_and_bad_values_name_the_key():
    with pytest.raises(ValueError, match="unknown override key 'controller.kq'"):
        simulate(overrides={"controller.kq": 1})
    with pytest.raises(ValueError, match="noise.variance"):
        simulate(overrides={"noise.variance": -1})
    with pytest.raises(ValueError, match="T=nan"):
        simulate(overrides={"T": "nan"})
    with pytest.raises(ValueError, match="not a multiple"):
        simulate(overrides={"disturbance.start": 5.0003})
    with pytest.raises(ValueError, match="unknown scenario"):
        simulate("sim-dirty")


def test_overrides_change_the_run():
    base = simulate("sim-clean", "eso3")
    quiet = simulate("sim-clean", "eso3", overrides={"disturbance.amplitude": 0.0, "T": "10"})
    assert quiet.t[-1] == pytest.approx(10.0)
    assert quiet.costs["J_u"] < base.costs["J_u"]


def test_unstable_parameter_sets_and_saturation_are_errors():
    with pytest.raises(ValueError, match="unstable"):
        simulate("sim-clean", "am-reso", 60.0)  # AM RESO is unstable for 2.14 < omega_o/omega_r < 8.05
    with pytest.raises(ValueError, match=r"controller.tau_max=1.0 at t=\d"):
        simulate("sim-clean", "eso3", overrides={"controller.tau_max": 1.0})
    with pytest.raises(ValueError, match="seeds"):
        simulate("sim-clean", "eso3", seeds=[])


def test_an_unstable_closed_loop_is_refused_and_a_diverging_run_raises(monkeypatch):
    with pytest.raises(ValueError, match="closed loop with eso3 is unstable"):
        simulate("sim-clean", "eso3", overrides={"controller.J_hat": 20.0})
    monkeypatch.setattr(linear, "check_stable", lambda loop, name: None)  # let it run: it must not return NaN
    with np.errstate(all="ignore"), pytest.raises(FloatingPointError, match="diverged"):
        simulate("sim-clean", "eso3", overrides={"controller.J_hat": 20.0})


def test_table_data_match_the_paper_rows():
    assert set(TABLES[1]["rows"]) == set(OBSERVERS) == set(TABLES[2]["rows"]) == set(TABLES[3]["rows"])
