"""The experiment replayed on the MuJoCo mount: the identified default reproduces Table 3 and the paper's findings;
the hand-estimated variant keeps its own (AM RESO at 450 unstable); divergence, costs, errors."""
import numpy as np
import pytest

from adrc_mj import OBSERVERS, replay_many, simulate
from adrc_mj.core.metrics import ARCSEC
from adrc_mj.core.paper import paper_omega, paper_row
from adrc_mj.mount.params import MountParams
from adrc_mj.mount.replay import Diverged


@pytest.fixture(scope="module")
def table3():
    return {obs: simulate("mount", obs, paper_row(3, obs)["omega_o"]) for obs in OBSERVERS}


@pytest.fixture(scope="module")
def fit():
    import json

    from adrc_mj.mount.params import model_path
    return json.loads(model_path("identified.json").read_text())


@pytest.mark.parametrize("obs", OBSERVERS)
def test_identified_mount_tracks_and_gives_its_identification_s_table3(table3, fit, obs):
    r = table3[obs]
    k = r.t >= 5.0
    assert np.abs(r.q_d - 2.89e-4 * np.sin(0.4 * np.pi * r.t)).max() < 1e-15  # the experiment's reference
    assert np.abs(r.e[k]).max() < 0.05 * 2.89e-4  # below 3 arcsec on a 60 arcsec motion
    assert r.costs["saturated"] == 0.0
    row = fit["table3"][obs]
    if obs == "am-reso":  # chaotic: the file's cell is the mean over the disturbance's phases, phase 0 first
        assert r.costs["J_e"] == pytest.approx(row["J_e_phases"][0], rel=0.03)
    else:  # bit for bit where the file was made; a fraction of a percent on another CPU
        assert r.costs["J_e"] == pytest.approx(row["J_e"], rel=5e-3)
        assert r.costs["J_u"] == pytest.approx(row["J_u"], rel=5e-3)


def test_identified_mount_has_the_findings_its_file_records(table3, fit):
    from adrc_mj.mount.identify import findings
    costs = {o: {"J_e": fit["table3"][o]["J_e"], "J_u": fit["table3"][o]["J_u"], "status": "ok"} for o in OBSERVERS}
    for o in OBSERVERS:
        if o != "am-reso":
            costs[o] = {"J_e": table3[o].costs["J_e"], "J_u": table3[o].costs["J_u"], "status": "ok"}
    bad = replay_many([{"observer": "am-reso", "omega_o": w, "overrides": {"T": 8.0}} for w in (380.0, 600.0)])
    am = costs["am-reso"]["J_e"]
    costs["destabilised"] = any(b.status != "ok" or b.costs["J_e"] > 3 * am for b in bad)  # "for some gains"
    assert findings(costs) == fit["findings"]


def test_j_u_is_the_friction_the_motor_overcomes(table3):
    # why no observer reaches the paper's 4.77 for AM RESO: J_u is the mean square of the friction torque along
    # the common reference, within 2.1 % whatever the observer (AM RESO's 78 rad/s oscillation adds 1.2 % at the
    # committed fit, 2.0 % at an earlier one; AM ESO n=5's 0.9 %), so the observers' J_u spread by under half the
    # paper's 52 % (the finding identify records)
    for r in table3.values():
        k = r.t > 5.0
        assert r.costs["J_u"] == pytest.approx(np.mean(r.tau_friction[k] ** 2), rel=0.021)
    ju = [r.costs["J_u"] for r in table3.values()]
    assert max(ju) / min(ju) - 1 < 0.5 * (7.25 / 4.77 - 1)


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
    """Every Table 3 cell at the default step (Ts / mount.substeps) is within 1 % of its value at a 4x finer step.
    AM RESO's is the mean over the disturbance's phase: a limit cycle at the torque limit on the estimated mount
    (its spread over steps is scripts/convergence.py's to show); on the identified one, within 1 % too, or, where
    its loop is chaotic (as at an earlier fit: a 1e-4 change moved one phase's J_e by 7-23 %), the two steps'
    distributions agree: their means within three standard errors, or, where its loop is marginal (the linearised
    sliding loop's spectral radius within 1e-3 of 1: at the committed fit 0.99944, J_e 1.0 % from the 4x step), the
    cell has no converged value and is reported as its distribution over steps and phases (docs/mount.md)."""
    from adrc_mj.mount.analysis import spectral_radius
    from adrc_mj.mount.identify import PHASES
    n = MountParams().substeps
    runs = [{"observer": o, "omega_o": paper_omega(o, "mount"), "overrides": {"mount.substeps": k}}
            for k in (n, 4 * n) for o in OBSERVERS if o != "am-reso"]
    am = [{"observer": "am-reso", "omega_o": 450.0, "overrides": {"mount.substeps": k, "mount.disturbance.phase": p}}
          for k in (n, 4 * n) for p in PHASES]
    results = replay_many(runs + am, scenario=scenario)
    for coarse, fine in zip(results[:5], results[5:10]):
        for cost in ("J_e", "J_u"):
            assert coarse.costs[cost] == pytest.approx(fine.costs[cost], rel=0.01), (coarse.run["observer"], cost)
    coarse, fine = results[10:14], results[14:]
    if all(r.status == "saturated" for r in coarse + fine):
        return  # mount-estimated: the limit cycle's spread over steps is scripts/convergence.py's to show
    for cost in ("J_e", "J_u"):
        a, b = (np.array([r.costs[cost] for r in rs]) for rs in (coarse, fine))
        error = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / len(PHASES))
        if abs(a.mean() - b.mean()) > max(0.01 * b.mean(), 3 * error):
            assert abs(spectral_radius("am-reso", 450.0, scenario, "sliding") - 1.0) < 1e-3, (cost, a, b)


def test_table3_gives_am_reso_as_its_mean_over_the_disturbance_phase():
    from adrc_mj.mount.identify import PHASES
    from adrc_mj.tables import request, rows
    got = {r["observer"]: r for r in rows(request(3, overrides={"T": 6.0}))}
    alone = [r.costs["J_e"] for r in replay_many([{"observer": "am-reso", "omega_o": 450.0, "overrides": {
        "T": 6.0, "mount.disturbance.phase": p}} for p in PHASES])]
    assert got["am-reso"]["J_e"] == pytest.approx(np.mean(alone), rel=1e-12)
    assert got["am-reso"]["J_e_std"] == pytest.approx(np.std(alone), rel=1e-9)
    assert "J_e_std" not in got["eso3"]  # one run: the other loops are not chaotic
    fixed = {r["observer"]: r for r in rows(request(3, overrides={"T": 6.0, "mount.disturbance.phase": PHASES[1]}))}
    assert fixed["am-reso"]["J_e"] == pytest.approx(alone[1], rel=1e-12) and "J_e_std" not in fixed["am-reso"]
    # beside the mean, the range over the phases at the step and at 2x and 4x finer ones (a marginal loop)
    n = MountParams().substeps
    finer = [r.costs["J_e"] for r in replay_many([{"observer": "am-reso", "omega_o": 450.0, "overrides": {
        "T": 6.0, "mount.disturbance.phase": p, "mount.substeps": k * n}} for k in (2, 4) for p in PHASES])]
    assert got["am-reso"]["J_e_range"] == pytest.approx([min(alone + finer), max(alone + finer)], rel=1e-12)
    assert got["am-reso"]["range_substeps"] == [n, 2 * n, 4 * n] and "J_e_range" not in got["eso3"]
    assert fixed["am-reso"]["J_e_range"] == pytest.approx([min(alone[1], *finer[1::4]), max(alone[1], *finer[1::4])],
                                                          rel=1e-12)
