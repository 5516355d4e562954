import pytest

from adrc_mj import simulate, tune
from adrc_mj.core.paper import paper_row


@pytest.mark.parametrize("obs", ["eso3", "reso", "am-eso5"])
def test_tune_hits_the_target_near_the_papers_omega(obs):
    omega = tune(obs, "sim-clean", 0.01)
    assert simulate("sim-clean", obs, omega).costs["J_e"] == pytest.approx(0.01, rel=1e-5)
    assert omega == pytest.approx(paper_row(1, obs)["omega_o"], rel=0.02)


def test_unreachable_target_is_a_clear_error():
    with pytest.raises(ValueError, match="no omega_o in"):
        tune("eso3", "sim-clean", 1e-5, bracket=(10.0, 200.0), points=5)
    with pytest.raises(ValueError, match="already below"):
        tune("eso3", "sim-clean", 0.5, bracket=(200.0, 500.0), points=5)
    with pytest.raises(ValueError, match="target"):
        tune("eso3", "sim-clean", -1.0)


def test_minimize_finds_a_local_minimum_of_the_expected_tracking_error():
    from adrc_mj.study.expectation import expected_costs
    from adrc_mj.tuning import minimize
    omega, J_e = minimize("reso", "sim-noisy", "J_e", bracket=(20.0, 2000.0), points=21, max_J_u=100.0)
    assert expected_costs("sim-noisy", "reso", omega, std=False)["J_e"] == pytest.approx(J_e, rel=1e-12)
    for nearby in (0.97 * omega, 1.03 * omega):
        row = expected_costs("sim-noisy", "reso", nearby, std=False)
        assert row["J_e"] > J_e
    assert expected_costs("sim-noisy", "reso", omega, std=False)["J_u"] < 100.0  # an interior minimum


def test_minimize_with_an_active_effort_bound_lands_on_it():
    from adrc_mj.study.expectation import expected_costs
    from adrc_mj.tuning import minimize
    omega, J_e = minimize("eso3", "sim-noisy", "J_e", bracket=(20.0, 2000.0), points=21, max_J_u=100.0)
    row = expected_costs("sim-noisy", "eso3", omega, std=False)
    assert row["J_u"] == pytest.approx(100.0, rel=1e-6)
    assert expected_costs("sim-noisy", "eso3", 0.97 * omega, std=False)["J_e"] > J_e


def test_minimize_errors_name_the_problem():
    from adrc_mj.tuning import minimize
    from adrc_mj.tuning import AtBracketEdge
    with pytest.raises(AtBracketEdge, match="bracket's edge"):  # J_e alone keeps falling toward the noise floor
        minimize("eso3", "sim-noisy", "J_e", bracket=(20.0, 2000.0), points=11)
    with pytest.raises(ValueError, match="max_J_u=-1"):
        minimize("eso3", "sim-noisy", "J_e", max_J_u=-1.0)
    with pytest.raises(ValueError, match="cost 'J_x'"):
        minimize("eso3", "sim-noisy", "J_x")


def test_a_target_inside_an_unstable_band_is_no_crossing():
    # creso's binomial gains cannot hold its resonators below about omega_o = 19: there J_e jumps from unstable
    # (inf) to under the target, and the stability edge is not an omega_o that gives the target
    with pytest.raises(ValueError, match="jumps past 0.01 where the loop turns stable"):
        tune("creso", "sim-clean", 0.01, bracket=(5.0, 100.0), points=9)
