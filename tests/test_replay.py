"""The experiment replayed on the MuJoCo mount: the identified default reproduces Table 3 and the paper's findings;
the hand-estimated variant keeps its own (AM RESO at 450 unstable); divergence, costs, errors."""
import numpy as np
import pytest

from adrc_mj import OBSERVERS, replay_many, simulate
from adrc_mj.core.metrics import ARCSEC, amplitude_spectrum
from adrc_mj.core.paper import paper_omega, paper_row
from adrc_mj.mount.params import MountParams
from adrc_mj.mount.replay import Diverged


@pytest.fixture(scope="module")
def table3():
    return {obs: simulate("mount", obs, paper_row(3, obs)["omega_o"]) for obs in OBSERVERS}


@pytest.mark.parametrize("obs", OBSERVERS)
def test_identified_mount_tracks_and_meets_table3_j_e(table3, obs):
    r = table3[obs]
    k = r.t >= 5.0
    assert np.abs(r.q_d - 2.89e-4 * np.sin(0.4 * np.pi * r.t)).max() < 1e-15  # the experiment's reference
    assert np.abs(r.e[k]).max() < 0.05 * 2.89e-4  # below 3 arcsec on a 60 arcsec motion
    assert r.costs["saturated"] == 0.0
    assert r.costs["J_e"] == pytest.approx(paper_row(3, obs)["J_e_1e-6"] * 1e-6, rel=0.15)


def test_identified_mount_has_the_papers_pattern(table3):
    ratio = table3["reso"].costs["J_e"] / table3["eso3"].costs["J_e"]
    assert 0.41 <= ratio <= 0.51  # the paper's 1.20 / 2.60 = 0.46
    am = table3["am-reso"]  # AM RESO at 450 works, with its closed-loop error peak near the 75 rad/s of Fig. 4
    k = am.t >= 5.0
    w, amp = amplitude_spectrum(am.t[k], am.e[k])
    band = (w > 50) & (w < 110)
    assert 70.0 <= w[band][np.argmax(amp[band])] <= 80.0
    bad = replay_many([{"observer": "am-reso", "omega_o": w, "overrides": {"T": 10.0}} for w in (380.0, 600.0)])
    assert any(b.status != "ok" or b.costs["J_e"] > 3 * am.costs["J_e"] for b in bad)  # "for some gains"


def test_j_u_is_the_friction_the_motor_overcomes(table3):
    # why no observer reaches the paper's 4.77 for AM RESO: J_u is the mean square of the friction torque along
    # the common reference, within a percent, whatever the observer
    for r in table3.values():
        k = r.t > 5.0
        assert r.costs["J_u"] == pytest.approx(np.mean(r.tau_friction[k] ** 2), rel=0.01)
        assert r.costs["J_u"] > 5.5


def test_means_and_integrals_are_both_reported(table3):
    c = table3["eso3"].costs
    assert c["J_e_int"] == pytest.approx(15.0 * c["J_e"], rel=1e-3)
    assert c["J_u_int"] == pytest.approx(15.0 * c["J_u"], rel=1e-3)
    assert c["J_e_arcsec"] == pytest.approx(c["J_e"] * ARCSEC)


def test_estimated_mount_am_reso_at_450_goes_unstable_into_a_saturated_limit_cycle():
    r = simulate("mount-estimated", "am-reso", 450.0)  # the observer alone is stable there (ratio 9.6 > 8.05)
    assert r.costs["saturated"] > 0.2 and np.abs(r.tau).max() == pytest.approx(50.0)
    assert r.costs["J_e"] > 20 * simulate("mount-estimated", "eso3", 140.0).costs["J_e"]
    with pytest.raises(Diverged, match="am-reso at omega_o=450 diverged"):  # without the limit it runs away
        simulate("mount-estimated", "am-reso", 450.0, {"mount.torque_limit": 1e9})


def test_replay_is_repeatable_with_encoder_noise():
    ov = {"mount.encoder.noise_std": 5e-8, "T": 6.0}
    a, b = simulate("mount", "eso3", 140.0, ov, seed=4), simulate("mount", "eso3", 140.0, ov, seed=4)
    c = simulate("mount", "eso3", 140.0, ov, seed=5)
    assert np.array_equal(a.tau, b.tau)
    assert not np.array_equal(a.tau, c.tau)


def test_soft_pd_leans_on_the_friction_model_a_stiffer_one_does_not():
    def J_e(scale, kp, kd):
        ov = {"controller.friction_model.level": scale, "controller.kp": kp, "controller.kd": kd}
        return simulate("mount-estimated", "eso3", 140.0, ov).costs["J_e"]
    assert J_e(1.1, 4, 4) > 5 * J_e(1.0, 4, 4)  # kp = kd = 4: a 10 % friction-model error costs >5x in J_e
    assert J_e(1.1, 100, 20) < 2 * J_e(1.0, 100, 20)


def test_bad_mount_parameters_are_clear_errors():
    with pytest.raises(ValueError, match="Ts"):
        simulate("mount", "eso3", 140.0, {"mount.Ts": 0.0})
    with pytest.raises(ValueError, match="substeps=0"):
        simulate("mount", "eso3", 140.0, {"mount.substeps": 0})
    with pytest.raises(ValueError, match="unknown observer"):
        simulate("mount", "eso-three", 140.0)
    with pytest.raises(ValueError, match="t_from"):
        simulate("mount", "eso3", 140.0, {"T": 4.0})


@pytest.mark.parametrize("scenario", ["mount", "mount-estimated"])
def test_table3_is_converged_in_the_physics_step(scenario):
    """Every Table 3 cell at the default step (Ts / mount.substeps) is within 1 % of its value at a 4x finer step,
    but a run whose torque saturates (a limit cycle at the limit: AM RESO on the estimated mount, whose value over
    steps is a spread, docs/mount.md)."""
    n = MountParams().substeps
    runs = [{"observer": o, "omega_o": paper_omega(o, "mount"), "overrides": {"mount.substeps": k}}
            for k in (n, 4 * n) for o in OBSERVERS]
    results = replay_many(runs, scenario=scenario)
    for coarse, fine in zip(results[:6], results[6:]):
        if coarse.status == "saturated":
            continue
        for cost in ("J_e", "J_u"):
            assert coarse.costs[cost] == pytest.approx(fine.costs[cost], rel=0.01), (coarse.run["observer"], cost)
