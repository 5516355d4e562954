"""Identification: the unknowns' boxes and priors, recovery of known parameters from synthetic costs, resume, the
posterior sampler on a known density, the findings and the prediction score, the committed fits."""
import json
import math

import numpy as np
import pytest

from adrc_mj.core.paper import paper_row
from adrc_mj.mount.identify import (AT_BEST, FIXED, HYPOTHESES, PARAMETERS, ROUNDING, Problem, chain_diagnostics,
                                    findings, identify, laplace, mode_grid, nominal, paper_targets, posterior,
                                    refit_from_posterior, residual_names, scenario_overrides, typical_states, _cma_stop,
                                    _prediction_scores)
from adrc_mj.mount.params import model_path
from adrc_mj.mount.replay import replay_many
from adrc_mj.mount.scenario import load_identified

FIT = ["eso3", "reso"]
FREE = ["dist_amplitude", "friction_level"]
TRUTH = {"dist_amplitude": 0.5, "friction_level": 1.2}
QUICK = dict(fit=FIT, free=FREE, T=6.0, qualitative=False)


@pytest.mark.parametrize("name", list(PARAMETERS))
def test_every_parameter_has_a_box_around_its_prior_and_a_reason(name):
    p = PARAMETERS[name]
    assert p.low < p.centre < p.high and p.reason and (p.width is None or p.width > 0)
    for value in (p.low, p.centre, p.high):
        assert p.from_fit(p.to_fit(value)) == pytest.approx(value, rel=1e-12)
    assert p.from_fit(p.to_fit(p.high) + 1.0) == p.high  # a step past the box stays in it


def test_the_unknowns_map_onto_the_scenarios_keys():
    values = {**nominal(), "omega_c": 20.0, "zeta_c": 0.8, "delay": 0.25}
    keys = scenario_overrides(values)
    assert keys["controller.kp"] == 400.0 and keys["controller.kd"] == pytest.approx(32.0)
    assert keys["mount.delay"] == pytest.approx(2.5e-4) and keys["mount.axis.J"] == FIXED["J"].value
    scn = Problem().scenario(Problem().x0)
    assert scn.mount.axis.mode == pytest.approx(HYPOTHESES["mode-75"][0]) and scn.mount.encoder.noise_std == 0.0
    assert all(f.reason for f in FIXED.values()) and not set(FIXED) & set(PARAMETERS)


def _synthetic_targets():
    pb = Problem(**QUICK)
    x = [PARAMETERS[n].to_fit(TRUTH[n]) for n in FREE]
    results = replay_many(pb.runs(x))
    return {o: {"omega_o": pb.targets[o]["omega_o"], "J_e": r.costs["J_e"], "J_u": r.costs["J_u"]}
            for o, r in zip(FIT, results)}


def test_identification_recovers_known_parameters_from_their_costs():
    targets = _synthetic_targets()
    pb = Problem(**QUICK, targets=targets, use_prior=False)
    out = identify(pb, generations=8, population=8, starts=2, progress=False)
    found = pb.values(out["best"]["x"])
    assert found["friction_level"] == pytest.approx(TRUTH["friction_level"], rel=0.02)
    assert found["dist_amplitude"] == pytest.approx(TRUTH["dist_amplitude"], rel=0.15)
    assert out["best"]["loss"] < 0.05  # the costs are reproduced to well under a percent
    assert out["search"]["converged"] and out["search"]["starts_at_best"] == 2


@pytest.mark.parametrize("kill_at", [2, 5, 9])  # in the global search, in the first local one, in the second
def test_a_resumed_identification_gives_the_uninterrupted_result(tmp_path, kill_at):
    targets = _synthetic_targets()
    kw = dict(**QUICK, targets=targets)
    search = dict(generations=2, population=4, starts=2, polish_nfev=3, progress=False)
    whole = identify(Problem(**kw, log=tmp_path / "a.jsonl"), **search)
    log = tmp_path / "b.jsonl"
    first = Problem(**kw, log=log)
    calls = []

    def interrupted(X, real=first.evaluate):
        calls.append(1)
        if len(calls) == kill_at:
            raise KeyboardInterrupt
        return real(X)

    first.evaluate = interrupted
    with pytest.raises(KeyboardInterrupt):
        identify(first, **search)
    with open(log, "a") as fh:
        fh.write('{"x": [0.1, ')  # a line cut short by the kill
    again = Problem(**kw, log=log)
    known = len(again.cache)
    resumed = identify(again, **search)
    assert known > 0 and again.evaluations < resumed["evaluations"]  # the log's evaluations were not redone
    assert resumed["best"]["x"] == whole["best"]["x"] and resumed["best"]["loss"] == whole["best"]["loss"]
    with pytest.raises(ValueError, match="another identification"):
        Problem(fit=["eso3"], free=FREE, T=6.0, qualitative=False, targets=targets, log=log)


def test_the_profile_spans_the_range_the_mode_s_prior_allows():
    box = PARAMETERS["mode"]
    flat = np.exp(mode_grid(Problem(hypothesis="mode-free"), 5))
    assert flat[0] == pytest.approx(box.low) and flat[-1] == pytest.approx(box.high)
    assert np.allclose(np.diff(np.log(flat)), math.log(box.high / box.low) / 4)  # evenly in log frequency
    centre, width, _ = HYPOTHESES["mode-75"]
    near = np.exp(mode_grid(Problem(hypothesis="mode-75"), 3))
    assert np.allclose(near, centre * np.exp(np.array([-3, 0, 3]) * width))


def test_the_profile_stage_holds_the_mode_at_each_value_and_refits_from_its_best(tmp_path):
    """The global stage's points: each the mode held at its grid value and the others fitted from the priors'
    centres; the joint search starts from the best of them, and a kill inside it resumes to the same result."""
    kw = dict(fit=["eso3"], free=["mode", "friction_level"], T=6.0, qualitative=False, hypothesis="mode-free")
    search = dict(grid=3, starts=2, polish_nfev=3, progress=False)
    pb = Problem(**kw, log=tmp_path / "a.jsonl")
    out = identify(pb, **search)
    points = out["search"]["global"]["points"]
    assert [p["mode"] for p in points] == pytest.approx(np.exp(mode_grid(pb, 3)).tolist())
    for p, m in zip(points, mode_grid(pb, 3)):
        assert p["x"][0] == m and p["start"][1] == pb.x0[1]  # held there; the others from the priors' centres
        assert p["loss"] == pytest.approx(pb.evaluate([p["x"]])[0]["loss"])
    best_points = sorted(points, key=lambda p: p["loss"])[:2]
    assert [r["start"] for r in out["search"]["runs"]] == [p["x"] for p in best_points]
    assert out["best"]["loss"] <= min(p["loss"] for p in points)
    confined = identify(Problem(**{**kw, "hypothesis": "mode-75"}), generations=1, population=4, polish_nfev=1,
                        progress=False)
    assert confined["search"]["global"]["method"].startswith("CMA-ES")  # a prior on the mode: CMA-ES by default
    with pytest.raises(ValueError, match="holds the mode, which is not fitted"):
        identify(Problem(**{**kw, "free": ["friction_level"]}), global_stage="profile", **search)
    with pytest.raises(ValueError, match="global_stage='grid' is not allowed"):
        identify(pb, global_stage="grid", **search)
    first = Problem(**kw, log=tmp_path / "b.jsonl")
    calls = []

    def interrupted(X, real=first.evaluate):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(X)

    first.evaluate = interrupted
    with pytest.raises(KeyboardInterrupt):
        identify(first, **search)
    resumed = identify(Problem(**kw, log=tmp_path / "b.jsonl"), **search)
    assert resumed["best"]["x"] == out["best"]["x"] and resumed["search"] == {**out["search"]}


def test_a_lower_state_of_the_chains_is_refitted_from_and_the_fit_moves_there():
    pb = Problem(**QUICK, targets=_synthetic_targets())
    far = [PARAMETERS[n].to_fit(v) for n, v in zip(FREE, (0.2, 0.8))]
    result = identify(pb, start=far, polish_nfev=1, progress=False)  # stopped short of the optimum
    assert refit_from_posterior(pb, result, {"chain": [result["best"]]}) is result  # nothing lower: no refit
    near = pb.evaluate([[PARAMETERS[n].to_fit(1.03 * TRUTH[n]) for n in FREE]])[0]
    assert near["loss"] < result["best"]["loss"] - AT_BEST
    out = refit_from_posterior(pb, result, {"chain": [result["best"], near]}, polish_nfev=3, progress=False)
    last = out["search"]["runs"][-1]
    assert last["start"] == near["x"] and "posterior" in last["from"] and out["search"]["starts"] == 2
    assert out["best"]["loss"] <= last["loss"] <= near["loss"]


def test_bad_problems_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown parameter"):
        Problem(free=["stiffness"])
    with pytest.raises(ValueError, match="--fit observer"):
        Problem(fit=["eso7"])
    with pytest.raises(ValueError, match="regular file"):
        Problem(fit=FIT, log=tmp_path)
    with pytest.raises(ValueError, match="hypothesis='mode-90' is not allowed"):
        Problem(hypothesis="mode-90")
    with pytest.raises(ValueError, match="fixed=\\['stiffness'\\] are no unknowns"):
        Problem(fixed={"stiffness": 1.0})


def test_the_identify_command_refuses_a_bad_posterior_before_it_searches(tmp_path, capsys):
    from adrc_mj.front.cli import main

    for bad, match in (("-1", "posterior proposals=-1 is not allowed"),
                       ("100000000", "a posterior of 100,000,000 proposals")):
        assert main(["identify", "--out", str(tmp_path / "fit.json"), "--posterior", bad, "--no-progress"]) == 2
        assert match in capsys.readouterr().err
    assert not (tmp_path / "fit.json").exists()
    assert len((tmp_path / "fit.log.jsonl").read_text().splitlines()) == 1  # its header: nothing was evaluated


class _Gaussian:
    """A stand-in for Problem whose loss is a known Gaussian's, to check the sampler against it."""

    def __init__(self, mean, cov, lower=None):
        self.mean, self.inv = np.asarray(mean), np.linalg.inv(cov)
        self.lower, self.upper = self.mean - 50.0 if lower is None else np.asarray(lower), self.mean + 50.0
        self.free = [f"x{k}" for k in range(len(self.mean))]

    def evaluate(self, X):
        X = np.atleast_2d(X)
        return [{"x": list(x), "loss": 0.5 * float((x - self.mean) @ self.inv @ (x - self.mean)), "costs": {}}
                for x in X]


def test_the_posterior_sampler_draws_a_known_density():
    mean, cov = np.array([1.0, -2.0]), np.array([[0.04, 0.018], [0.018, 0.09]])
    post = posterior(_Gaussian(mean, cov), mean + 0.05, cov, proposals=6000, seed=3, progress=False)
    chain = np.array([r["x"] for r in post["chain"]])
    assert 0.2 < post["acceptance"] < 0.5 and post["distinct"] <= post["accepted"] + 4
    assert post["chains"] == 4 and post["kept"] == len(post["chain"]) == 4 * (6000 // 4 - 32)
    assert np.allclose(chain.mean(axis=0), mean, atol=0.03)
    assert np.allclose(np.cov(chain.T), cov, rtol=0.2, atol=0.004)


def test_the_posterior_sampler_takes_the_shape_of_a_ridge_the_given_covariance_misses():
    # the given covariance knows only the ridge's width (0.01), not its length (1) along the diagonal: a random walk
    # of that covariance needs ~100^2 rounds to cross the ridge; the differential-evolution steps grow with the
    # chains' own spread along it
    R = np.array([[1.0, 1.0], [-1.0, 1.0]]) / np.sqrt(2.0)
    ridge = R @ np.diag([1.0, 1e-4]) @ R.T
    post = posterior(_Gaussian(np.zeros(2), ridge), np.zeros(2), 1e-4 * np.eye(2), proposals=3200, seed=1,
                     progress=False)
    chain = np.array([r["x"] for r in post["chain"]])
    assert (chain @ R[:, 0]).var() > 0.6 and 0.7 < (chain @ R[:, 1]).var() / 1e-4 < 1.4
    assert max(post["r_hat"].values()) < 1.1 and "DE-MCz" in post["method"]


def test_an_archive_that_spans_the_ridge_lets_the_chains_cross_it_in_few_proposals():
    # the ridge above at a tenth of the proposals: the chains from the optimum alone have not yet spread along it;
    # from an archive that starts with states along it (as the search's profile leaves them) they have
    R = np.array([[1.0, 1.0], [-1.0, 1.0]]) / np.sqrt(2.0)
    ridge = R @ np.diag([1.0, 1e-4]) @ R.T
    along = [t * R[:, 0] for t in np.linspace(-2.0, 2.0, 9)]
    spread = {}
    for name, start in (("alone", ()), ("archive", along)):
        post = posterior(_Gaussian(np.zeros(2), ridge), np.zeros(2), 1e-4 * np.eye(2), proposals=320, seed=1,
                         archive=start, progress=False)
        spread[name] = (np.array([r["x"] for r in post["chain"]]) @ R[:, 0]).var()
    assert spread["alone"] < 0.3 and 0.5 < spread["archive"] < 2.0
    with pytest.raises(ValueError, match=r"archive state \[1.0\] is not allowed: each state a row of 2"):
        posterior(_Gaussian(np.zeros(2), ridge), np.zeros(2), ridge, proposals=320, archive=[[0.0, 1.0], [1.0]])


def test_the_typical_states_are_the_evaluated_ones_within_the_posteriors_typical_set_of_the_optimum():
    class Visited(_Gaussian):
        def __init__(self):
            super().__init__(np.zeros(2), np.eye(2))
            self.visited = {tuple(r["x"]): r for r in self.evaluate([[0.0, 0.0], [3.0, 0.0], [3.1, 0.0], [0, 1.0]])}
            self.visited[(12.0, 0.0)] = {"x": [12.0, 0.0], "loss": 0.5}  # as low, but in another basin

    # chi2_2(0.99) = 9.21: loss at most 4.61 above x's (4.5 and 0.5 in, 4.8 out) and a squared distance from x in
    # cov's units of at most 9.21 (144 out); from x = (0, 1) (loss 0.5) the loss may reach 5.11, but (3, 0) lies at
    # 10 (out), unless cov is 4 I (2.5 and 2.65 in)
    pb = Visited()
    assert typical_states(pb, np.zeros(2), np.eye(2)) == [[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]]
    assert typical_states(pb, np.array([0.0, 1.0]), np.eye(2)) == [[0.0, 0.0], [0.0, 1.0]]
    assert typical_states(pb, np.array([0.0, 1.0]), 4 * np.eye(2)) == [[0.0, 0.0], [3.0, 0.0], [3.1, 0.0], [0.0, 1.0]]


def test_the_chain_diagnostics_tell_mixed_chains_from_stuck_and_correlated_ones():
    rng = np.random.default_rng(0)
    iid = rng.standard_normal((400, 16, 1))
    mixed = chain_diagnostics(iid)
    assert mixed["r_hat"][0] == pytest.approx(1.0, abs=0.01) and 0.7 * 6400 < mixed["ess"][0] < 1.3 * 6400
    apart = chain_diagnostics(iid + np.arange(16)[None, :, None])  # each chain stuck in its own place
    assert apart["r_hat"][0] > 2.0
    ar = np.zeros((400, 16, 1))  # AR(1) at 0.9: tau = (1 + 0.9) / (1 - 0.9) = 19
    for k in range(1, 400):
        ar[k] = 0.9 * ar[k - 1] + rng.standard_normal((16, 1))
    assert 6400 / 19 * 0.6 < chain_diagnostics(ar)["ess"][0] < 6400 / 19 * 1.5


def test_the_global_search_stops_at_its_own_criteria():
    spread = np.full(3, 0.5)
    assert _cma_stop([10.0, 9.0], spread) is None
    assert "spread" in _cma_stop([10.0, 9.0], np.full(3, 0.01))
    assert _cma_stop([10.0, 9.0], np.array([0.01, 0.01, 0.5])) is None  # one parameter still spread wide
    flat = [10.0] + [5.0 - 0.01 * k for k in range(7)]
    assert "moved by less than" in _cma_stop(flat, spread)
    assert _cma_stop(flat[:-1] + [4.0], spread) is None  # still finding better


def test_a_longer_posterior_extends_a_shorter_ones_chains():
    # the burn-in is fixed, so a rerun with more proposals repeats the logged rounds and goes on from them
    mean, cov = np.zeros(2), np.diag([0.04, 0.04])
    short = posterior(_Gaussian(mean, cov), mean, cov, proposals=16 * 12, seed=2, progress=False)
    long = posterior(_Gaussian(mean, cov), mean, cov, proposals=16 * 20, seed=2, progress=False)
    assert long["kept"] == 16 * 12 and long["chain"][:len(short["chain"])] == short["chain"]
    with pytest.raises(ValueError, match="proposals=128 is 32 round"):
        posterior(_Gaussian(mean, cov), mean, cov, proposals=128, progress=False)


def test_the_posterior_is_truncated_to_the_box_not_piled_on_its_faces():
    # a flat-prior parameter whose posterior meets its box (the delay at 0): a half-normal, mean sigma sqrt(2/pi)
    mean, cov = np.zeros(2), np.diag([0.04, 0.04])
    post = posterior(_Gaussian(mean, cov, lower=[0.0, -50.0]), np.array([0.1, 0.0]), cov, proposals=6000, seed=5,
                     progress=False)
    first = np.array([r["x"][0] for r in post["chain"]])
    assert first.min() > 0.0 and post["outside_box"] > 100  # clipping would pile them on 0
    assert first.mean() == pytest.approx(0.2 * np.sqrt(2 / np.pi), rel=0.1)


def test_findings_say_what_the_costs_show():
    esos = {o: {"J_e": 2.6e-6, "J_u": 6.4, "status": "ok"} for o in ("eso3", "eso5", "am-eso3", "am-eso5")}
    costs = {**esos, "reso": {"J_e": 1.2e-6, "J_u": 6.7, "status": "ok"},
             "am-reso": {"J_e": 1.5e-6, "J_u": 6.5, "status": "ok"}, "destabilised": True}
    f = findings(costs)
    assert all(f.values()) and len(f) == 4
    worse = findings({**costs, "reso": {"J_e": 2.0e-6, "J_u": 6.7, "status": "ok"}, "destabilised": False,
                      "am-eso5": {"J_e": 3.2e-6, "J_u": 4.0, "status": "ok"}})
    assert not any(worse.values())


def test_the_prediction_scores_against_the_naive_baseline():
    table = {o: {"fitted": not o.startswith("am-"), "paper_J_e": paper_row(3, o)["J_e_1e-6"] * 1e-6,
                 "paper_J_u": paper_row(3, o)["J_u"]} for o in ("eso3", "am-eso3")}
    table["am-eso3"].update(J_e=2.56e-6 * math.exp(0.1), J_u=6.1)
    scores = _prediction_scores(table)
    assert scores["model"] == pytest.approx(0.01) and scores["held_out"] == ["am-eso3"]
    naive = math.log(2.60 / 2.56) ** 2 + math.log(6.39 / 6.10) ** 2  # eso3's paper row for am-eso3's
    assert scores["naive_baseline"] == pytest.approx(naive) and scores["predicts"] == (0.01 < naive)


def test_a_rounding_draw_stays_within_the_printed_digits():
    printed = paper_targets()
    draws = [paper_targets(rounding_seed=s) for s in (0, 1)]
    for o, row in printed.items():
        for d in draws:
            assert abs(d[o]["J_e"] - row["J_e"]) <= ROUNDING * 1e-6 + 1e-18
            assert abs(d[o]["J_u"] - row["J_u"]) <= ROUNDING + 1e-12
    assert draws[0] != draws[1] and paper_targets(rounding_seed=0) == draws[0]


def _committed(name):
    path = model_path(name)
    return path, json.loads(path.read_text())


@pytest.mark.parametrize("name", ["identified.json", "identified-mode-free.json", "identified-luenberger.json"])
def test_the_committed_fits_reproduce_their_own_residuals(name):
    path, data = _committed(name)
    pb = Problem(fit=data["fit"], free=data["free"], hypothesis=data["hypothesis"], T=data["T"])
    x = [PARAMETERS[n].to_fit(data["unknowns"][n]) for n in data["free"]]
    row = pb.evaluate([x])[0]
    # bit for bit on the machine that made the file; another CPU (its libm and fused multiply-adds) moves the
    # friction-driven costs by a fraction of a percent, a twentieth of the data's scatter (SIGMA)
    assert row["loss"] == pytest.approx(data["loss"], rel=5e-3)
    assert np.allclose(row["residuals"], list(data["residuals"].values()), rtol=0, atol=0.1)
    assert residual_names(pb) == list(data["residuals"])
    scn = load_identified(path)
    assert scn.mount.axis.mode == data["unknowns"]["mode"] and scn.controller.kp == data["overrides"]["controller.kp"]


@pytest.mark.parametrize("name", ["identified.json", "identified-mode-free.json"])
def test_the_committed_fits_record_a_converged_search_and_a_posterior(name):
    _, data = _committed(name)
    opt, glob = data["optimiser"], data["optimiser"]["search"]["global"]
    # a search from scratch records its global stage; a refit from --start has none, its local stage is the search
    assert opt["search"]["converged"] and (glob["converged"] if glob else "--start" in opt["command"].split())
    post = data["posterior"]
    assert set(post["r_hat"]) == set(post["ess"]) == set(data["free"]) and min(post["ess"].values()) > 0
    # a few hundred distinct states of the 896 kept, at an acceptance neither stuck nor a walk of tiny steps
    assert post["distinct"] >= 200 and 0.1 < post["acceptance"] < 0.6 and len(post["samples"]) == post["kept"]
    assert post["distinct"] <= post["accepted"] + post["chains"] and post["outside_box"] < post["proposals"]
    assert post["archive_start"] > 0  # the differential-evolution archive starts with the search's states
    for claim, share in post["findings"].items():  # each chain's share: their mean is the share, their spread its se
        by_chain = np.array(post["findings_by_chain"][claim])
        assert len(by_chain) == post["chains"] and by_chain.mean() == pytest.approx(share, abs=1e-3)
        assert post["findings_se"][claim] == pytest.approx(by_chain.std(ddof=1) / np.sqrt(post["chains"]),
                                                           abs=1e-3)
    assert len(data["laplace"]["singular_values"]) == len(data["free"]) and data["sigma_hat"] > 0


def test_the_seeds_file_holds_cma_es_searches_and_the_committed_fits_end_at_or_below_them():
    """``scripts/search_seeds.py``'s file: CMA-ES (``--global cma``) under each hypothesis and seed. Each committed fit
    is the best point known under its hypothesis: at or below every one of its hypothesis's searches. mode-free's is
    the profile's search from scratch (the reason the profile is its global stage); mode-75's a search from scratch
    or a refit from an earlier committed fit (``--start``: a CMA-ES search from scratch ends in a basin that depends
    on the seed and the CPU's rounding, 16.3-17.2); every search is recorded as it ended."""
    searches = json.loads(model_path("identified-seeds.json").read_text())["searches"]
    for name in ("identified-mode-75.json", "identified-mode-free.json"):
        _, data = _committed(name)
        command, glob = data["optimiser"]["command"].split(), data["optimiser"]["search"]["global"]
        mine = [r for r in searches if r["hypothesis"] == data["hypothesis"]]
        assert mine and data["loss"] <= min(r["loss"] for r in mine) + 1e-9
        if data["hypothesis"] == "mode-free":
            assert "--start" not in command and "points" in glob  # the profile, from scratch
        else:
            assert (glob is None) == ("--start" in command)
    assert {r["hypothesis"] for r in searches} == set(HYPOTHESES) and all(r["global"]["stopped"] for r in searches)


@pytest.mark.slow
def test_a_repolish_from_the_committed_optimum_lowers_its_loss_by_under_a_percent(tmp_path):
    _, data = _committed("identified.json")
    pb = Problem(fit=data["fit"], free=data["free"], hypothesis=data["hypothesis"], T=data["T"])
    x = [PARAMETERS[n].to_fit(data["unknowns"][n]) for n in data["free"]]
    again = identify(pb, start=x, polish_nfev=4, progress=False)
    assert again["best"]["loss"] >= 0.99 * data["loss"]


@pytest.mark.slow
def test_the_dask_backend_gives_the_local_numbers():
    pytest.importorskip("dask.distributed")
    from adrc_mj.core.backends import parallel_backend
    x = Problem(**QUICK).x0
    local = Problem(**QUICK).evaluate([x, x + 0.05])
    with parallel_backend("dask", None, 2):
        remote = Problem(**QUICK, backend="dask").evaluate([x, x + 0.05])
    assert [r["residuals"] for r in remote] == [r["residuals"] for r in local]


def test_laplace_reads_the_jacobian_in_prior_units():
    pb = Problem(**QUICK, targets=_synthetic_targets())
    x = [PARAMETERS[n].to_fit(TRUTH[n]) for n in FREE]
    lap = laplace(pb, x)
    J = np.array(lap["jacobian"])
    assert np.allclose(np.array(lap["covariance"]) @ (J.T @ J), np.eye(len(FREE)), atol=1e-6)
    widths = np.array([PARAMETERS[n].width for n in FREE])
    data = [i for i, n in enumerate(lap["residual_names"]) if not n.startswith("prior ")]
    assert np.allclose(lap["singular_values"], np.linalg.svd(J[data] * widths, compute_uv=False))
    assert 0 < lap["effective_parameters"] <= len(FREE) + 1e-9


def test_am_reso_s_cell_is_its_mean_over_the_phases_and_fails_with_any():
    from types import SimpleNamespace

    from adrc_mj.mount.identify import PHASES, cell_costs, cell_runs
    from adrc_mj.mount.scenario import ESTIMATED

    runs = cell_runs(ESTIMATED, ["eso3", "am-reso"], paper_targets(), 20.0, True)
    assert [r["overrides"].get("mount.disturbance.phase") for r in runs] == [None, *PHASES]
    assert [r["record"] for r in runs] == [False] + [True] * len(PHASES)

    def res(je, status="ok"):
        return SimpleNamespace(costs=None if status in ("diverged", "unstable") else {"J_e": je, "J_u": 2 * je},
                               status=status)
    ok = cell_costs(["eso3", "am-reso"], [res(1.0), res(1.0), res(2.0), res(3.0), res(6.0), res(9.0)])
    assert ok["eso3"]["J_e"] == 1.0 and ok["am-reso"]["J_e"] == 3.0 and ok["am-reso"]["J_u"] == 6.0
    bad = cell_costs(["am-reso"], [res(1.0), res(1.0, "saturated"), res(1.0, "diverged"), res(1.0)])
    assert bad["am-reso"]["status"] == "saturated" and "J_e" not in bad["am-reso"]


def test_the_profile_file_is_the_fits_curve():
    """``scripts/profile_mode.py``'s file: every point's loss under mode-75 is its loss plus that hypothesis's mode
    prior; each fit's own mode is a point, refitted from the fit (mode-free's within a percent of its fit's loss;
    mode-75's, its prior dropped, at or below its nested value); and a point re-evaluated gives its recorded
    loss."""
    points = json.loads(model_path("identified-profile.json").read_text())["points"]
    centre, width, _ = HYPOTHESES["mode-75"]
    for p in points:
        assert p["loss_mode_75"] == pytest.approx(p["loss"] + 0.5 * (math.log(p["mode"] / centre) / width) ** 2)
        assert p["inside_box"] == (PARAMETERS["mode"].low <= p["mode"] <= PARAMETERS["mode"].high)
    for name in ("identified-mode-free.json", "identified-mode-75.json"):
        _, data = _committed(name)
        own = [p for p in points if p["from"] == name and p["mode"] == data["unknowns"]["mode"]]
        nested = data["loss"] - 0.5 * data["residuals"].get("prior mode", 0.0) ** 2
        assert len(own) == 1 and own[0]["loss"] <= nested + 1e-9
        if "prior mode" not in data["residuals"]:  # the same problem as the fit's: a re-polish, under a percent
            assert own[0]["loss"] >= 0.99 * nested
    p = min(points, key=lambda p: p["loss"])
    free = [n for n in PARAMETERS if n != "mode"]
    pb = Problem(free=free, hypothesis="mode-free", fixed={"mode": p["mode"]})
    row = pb.evaluate([[PARAMETERS[n].to_fit(p["unknowns"][n]) for n in free]])[0]
    assert row["loss"] == pytest.approx(p["loss"], rel=5e-3)
