"""Identification: the unknowns' bounds, recovery of known parameters from synthetic costs, resume, the
committed fits reproduce their own residuals."""
import json

import numpy as np
import pytest

from adrc_mj.mount.identify import Problem, identify
from adrc_mj.mount.params import model_path
from adrc_mj.mount.replay import replay_many
from adrc_mj.mount.identify import KEYS, UNKNOWNS, MountUnknowns
from adrc_mj.mount.scenario import load_identified

FIT = ["eso3", "reso"]
FREE = ["dist_amplitude", "friction_level"]
TRUTH = MountUnknowns(dist_amplitude=0.5, friction_level=1.2)


@pytest.mark.parametrize("name", list(UNKNOWNS))
def test_every_unknown_has_a_search_box_and_only_physics_bounds_its_value(name):
    u = UNKNOWNS[name]
    assert u.low <= u.nominal <= u.high and u.reason
    with pytest.raises(ValueError, match=name):
        MountUnknowns(**{name: True})
    with pytest.raises(ValueError, match=KEYS[name].rpartition(".")[2]):
        MountUnknowns(**{name: -1.0}).scenario()  # no unknown may be negative


def test_a_value_outside_the_search_box_is_still_a_mount():
    assert MountUnknowns(J=50.0).scenario().mount.axis.J == 50.0  # the box is the fit's, not physics' (J: 27-33)


def _synthetic_targets(T=6.0):
    pb = Problem(fit=FIT, free=FREE, T=T)
    results = replay_many(pb.runs(TRUTH))
    return {o: {"omega_o": pb.targets[o]["omega_o"], "J_e": r.costs["J_e"], "J_u": r.costs["J_u"]}
            for o, r in zip(FIT, results)}


def test_identification_recovers_known_parameters_from_their_costs():
    targets = _synthetic_targets()
    pb = Problem(fit=FIT, free=FREE, T=6.0, targets=targets, use_prior=False)
    out = identify(pb, maxiter=8, popsize=5, starts=1, progress=False)
    found = pb.unknowns(out["best"]["x"])
    assert found.friction_level == pytest.approx(TRUTH.friction_level, rel=0.02)
    assert found.dist_amplitude == pytest.approx(TRUTH.dist_amplitude, rel=0.15)
    assert out["best"]["loss"] < 0.05  # the costs are reproduced to well under a percent


@pytest.mark.parametrize("kill_at", [3, 7])  # during the evolution, during the least-squares polish
def test_a_resumed_identification_gives_the_uninterrupted_result(tmp_path, kill_at):
    targets = _synthetic_targets()
    kw = dict(fit=FIT, free=FREE, T=6.0, targets=targets)
    whole = identify(Problem(**kw, log=tmp_path / "a.jsonl"), maxiter=3, popsize=3, starts=1, polish_nfev=2,
                     progress=False)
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
        identify(first, maxiter=3, popsize=3, starts=1, polish_nfev=2, progress=False)
    with open(log, "a") as fh:
        fh.write('{"x": [0.1, ')  # a line cut short by the kill
    again = Problem(**kw, log=log)
    known = len(again.cache)
    resumed = identify(again, maxiter=3, popsize=3, starts=1, polish_nfev=2, progress=False)
    assert known > 0 and again.evaluations < resumed["evaluations"]  # the log's evaluations were not redone
    assert resumed["best"]["x"] == whole["best"]["x"] and resumed["best"]["loss"] == whole["best"]["loss"]
    with pytest.raises(ValueError, match="another identification"):
        Problem(fit=["eso3"], free=FREE, T=6.0, targets=targets, log=log)


def test_bad_problems_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown parameter"):
        Problem(free=["stiffness"])
    with pytest.raises(ValueError, match="--fit observer"):
        Problem(fit=["eso7"])
    with pytest.raises(ValueError, match="folder"):
        Problem(fit=FIT, log=tmp_path)


@pytest.mark.parametrize("name", ["identified.json", "identified-luenberger.json"])
def test_the_committed_fits_reproduce_their_own_residuals(name):
    try:
        path = model_path(name)
    except FileNotFoundError:
        pytest.skip(f"models/{name} is not committed yet")
    data = json.loads(path.read_text())
    pb = Problem(fit=data["fit"], free=data["free"], T=data["fit_T"])
    x = MountUnknowns(**data["unknowns"]).vector()[[list(UNKNOWNS).index(n) for n in data["free"]]]
    row = pb.evaluate([x])[0]
    # bit for bit on the machine that made the file; on another CPU (its libm and fused multiply-adds) the
    # friction-driven costs move by up to 0.5 %, a twentieth of the data's scatter (SIGMA): measured on an AMD
    # EPYC against the machine that made the fit, the loss by 0.06 % and the worst residual by 0.05
    assert row["loss"] == pytest.approx(data["loss"], rel=5e-3)
    assert np.allclose(row["residuals"], list(data["residuals"].values()), rtol=0, atol=0.1)
    scn = load_identified(path)
    assert scn.mount.axis.mode == data["unknowns"]["mode"] and scn.controller.kp == data["unknowns"]["kp"]


@pytest.mark.slow
def test_the_dask_backend_gives_the_local_numbers():
    pytest.importorskip("dask.distributed")
    from adrc_mj.core.backends import parallel_backend
    x = Problem(fit=FIT, free=FREE, T=5.5).x0
    local = Problem(fit=FIT, free=FREE, T=5.5).evaluate([x, x + 0.05])
    with parallel_backend("dask", None, 2):
        remote = Problem(fit=FIT, free=FREE, T=5.5, backend="dask").evaluate([x, x + 0.05])
    assert [r["residuals"] for r in remote] == [r["residuals"] for r in local]
