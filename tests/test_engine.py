"""The batched mount engine: a batch gives each simulation what it gets alone, MuJoCo's resets are failures, the
native vector env autoresets and seeds like gymnasium's own, and bad runs are clear errors."""
import os
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from adrc_mj import ADRCPolicy, replay_many
from adrc_mj.mount.engine import SimulationFailed
from adrc_mj.envs import TelescopeMountEnv
from adrc_mj.mount.plant import Mount
from adrc_mj.mount.params import MountParams, DisturbanceParams

ENV_ID = "adrc_mj/TelescopeMount-v0"
SHORT = {"T": 5.4, "mount.encoder.noise_std": 5e-8}  # noise on: the seeds matter
RUNS = [{"observer": "eso3", "omega_o": 140.0, "seed": 1, "overrides": SHORT},
        {"observer": "am-reso", "omega_o": 600.0, "seed": 2, "overrides": SHORT},  # 8 states beside 3: padding
        {"observer": "reso", "omega_o": 80.0, "seed": 1,
         "overrides": {**SHORT, "controller.friction_model.level": 1.1}},
        {"observer": "am-eso5", "omega_o": 450.0, "seed": 3,
         "overrides": {**SHORT, "mount.disturbance.amplitude": 0.5, "mount.tau_i": 3e-4}},
        {"observer": "am-reso", "omega_o": 200.0, "seed": 0, "overrides": SHORT}]  # an unstable observer


def test_the_engines_own_model_without_visuals_steps_bit_for_bit_as_the_full_one():
    # the engine's own models leave out geoms, cameras and lights (only a renderer reads them): the same physics
    from adrc_mj.mount.engine import MountEngine
    from adrc_mj.mount.mjcf import model_for
    from adrc_mj.mount.scenario import mount_scenario
    from adrc_mj.core.overrides import with_overrides

    scn = with_overrides(mount_scenario("mount"), {"T": 1.0, "t_from": 0.5, "mount.encoder.noise_std": 5e-8})
    full, bare = model_for(scn.mount), model_for(scn.mount, visual=False)
    assert full.ngeom > 0 and full.ncam > 0 and bare.ngeom == bare.ncam == bare.nlight == 0
    S = []
    for model in (full, None):
        eng = MountEngine([scn], model=model, record=1000)
        assert (eng.models[0].ngeom > 0) == (model is not None)
        eng.reset(seeds=[4])
        eng.run(ADRCPolicy.for_scenario(scn, "reso", 80.0).rows, 1000)
        S.append((eng.S.copy(), eng.trace(0)))
    assert np.array_equal(S[0][0], S[1][0]) and all(np.array_equal(S[0][1][k], S[1][1][k]) for k in S[0][1])


def test_a_batch_gives_each_simulation_bit_for_bit_what_it_gets_alone():
    batch = replay_many(RUNS, record=True)
    for run, b in zip(RUNS, batch):
        (alone,) = replay_many([run], record=True, nthread=1)
        assert b.status == alone.status
        assert b.costs == alone.costs
        if b.signals is not None:
            for name in b.signals:
                assert np.array_equal(b.signals[name], alone.signals[name]), name
    assert [r.status for r in batch] == ["ok", "ok", "ok", "ok", "unstable"]
    assert "not Hurwitz" in batch[4].error and batch[4].costs is None
    costs = [r.costs["J_e"] for r in batch[:4]]
    assert len(set(costs)) == 4  # the runs really differ


def test_seed_and_overrides_reach_their_own_simulation():
    a, b, c = replay_many([dict(RUNS[0]), dict(RUNS[0], seed=7), dict(RUNS[0], overrides={"T": 5.4})])
    assert a.costs != b.costs  # another noise realisation
    assert c.costs != a.costs  # noise off


def test_the_env_driven_by_adrcpolicy_is_the_replay():
    (replay,) = replay_many([RUNS[2]])
    controller = {k: v for k, v in RUNS[2]["overrides"].items() if k.startswith("controller.")}
    env = gym.make(ENV_ID, overrides={k: v for k, v in RUNS[2]["overrides"].items() if k not in controller})
    policy = ADRCPolicy.for_env(env, "reso", 80.0, overrides=controller)
    obs, _ = env.reset(seed=RUNS[2]["seed"])
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    assert info["J_e"] == replay.costs["J_e"] and info["J_u"] == replay.costs["J_u"]


def test_mujoco_reset_is_a_failure_never_a_finite_result(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    huge = {"T": 5.4, "mount.disturbance.amplitude": 1e300}
    with pytest.warns(RuntimeWarning, match="MuJoCo warned"):
        (res,) = replay_many([{"observer": "eso3", "omega_o": 140.0, "overrides": huge}])
    assert res.status == "failed" and res.costs is None and "unstable" in res.error
    mt = Mount(MountParams(disturbance=DisturbanceParams(amplitude=1e300)))
    mt.reset()
    with pytest.raises(SimulationFailed, match="MuJoCo warned"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mt.step(0.0)
    env = TelescopeMountEnv(overrides=huge)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, _, terminated, _, info = env.step(np.zeros(1))
    assert terminated and "MuJoCo warned" in info["failure"]
    assert not os.path.exists(tmp_path / "MUJOCO_LOG.TXT")  # warnings reach Python, not a stray file


def test_diverged_runs_have_a_status_and_no_costs():
    (res,) = replay_many([{"observer": "am-reso", "omega_o": 450.0, "scenario": "mount-estimated",
                           "overrides": {"mount.torque_limit": 1e9, "T": 10.0}}])
    assert res.status == "diverged" and res.costs is None and "diverged at t=" in res.error


def test_native_vector_env_autoresets_next_step_and_seeds_like_sync():
    n = 3
    kw = dict(T=0.004, t_from=0.0, mount__encoder__noise_std=5e-8)
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(vec.unwrapped, gym.vector.VectorEnv)
    singles = [TelescopeMountEnv(**kw) for _ in range(n)]
    obs, _ = vec.reset(seed=10)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=10 + i)
        assert np.array_equal(obs[i], o)
    actions = np.linspace(-0.02, 0.02, n)[:, None]
    for k in range(4):
        obs, reward, term, trunc, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, _, tr, inf = env.step(actions[i])
            assert np.array_equal(obs[i], o) and reward[i] == r and trunc[i] == tr
            assert info["J_u"][i] == inf["J_u"] and info["_J_u"][i]
    assert trunc.all() and not term.any()
    obs, reward, term, trunc, info = vec.step(actions)  # the autoreset step: actions ignored, episodes restart
    assert np.array_equal(reward, np.zeros(n)) and not (term | trunc).any()
    assert np.array_equal(info["t"], np.zeros(n)) and np.array_equal(obs[:, 4], np.zeros(n))
    obs, *_ = vec.step(actions)
    for i, env in enumerate(singles):
        env.reset()  # the single env's np_random goes on as the copy's does
        o, *_ = env.step(actions[i])
        assert np.array_equal(obs[i], o)
    vec.close()


def test_a_diverged_copy_of_the_vector_env_terminates_and_says_so():
    vec = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    actions = np.zeros((3, 1))
    actions[1] = 1.0  # full torque one way: copy 1 leaves the reference (|e| > 10x its amplitude) within 20 ms
    for _ in range(200):
        _, _, terminated, truncated, info = vec.step(actions)
        if terminated.any():
            break
    assert terminated.tolist() == [False, True, False] and not truncated.any()
    assert info["diverged"].tolist() == [False, True, False]
    assert abs(info["e"][1]) > 10 * 2.89e-4 and abs(info["e"][0]) < 2.89e-4


@pytest.mark.parametrize("scenario", ["mount", "sky"])
def test_the_vector_env_with_both_axes_is_the_single_env_with_both_axes(scenario):
    n = 3
    sky = {"reference__source": "closed-form", "T": 1.0} if scenario == "sky" else {}
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", both_axes=True,
                       scenario=scenario, **sky)
    singles = [TelescopeMountEnv(both_axes=True, scenario=scenario, **sky) for _ in range(n)]
    obs, _ = vec.reset(seed=4)
    for i, env in enumerate(singles):
        env.reset(seed=4 + i)
    actions = np.column_stack([np.linspace(-0.02, 0.02, n), np.linspace(0.03, -0.01, n)])  # azimuth, elevation
    for k in range(50):
        obs, *_ = vec.step(actions * np.cos(0.1 * k))
        for i, env in enumerate(singles):
            o, *_ = env.step(actions[i] * np.cos(0.1 * k))
            assert np.array_equal(obs[i], o), (k, i)
    assert obs.shape == (n, 10) and len(set(obs[:, 9])) == n  # each copy's own elevation torque


def test_batched_policy_on_the_vector_env_is_replay_many():
    runs = [{"observer": "reso", "omega_o": 80.0, "seed": 5 + i, "overrides": SHORT} for i in range(3)]
    expected = replay_many(runs)
    vec = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", T=5.4,
                       mount__encoder__noise_std=5e-8)
    policy = ADRCPolicy("reso", 80.0, n=3)
    obs, _ = vec.reset(seed=5)
    for _ in range(5400):
        obs, _, term, trunc, info = vec.step(policy(obs))
    assert trunc.all()
    for i, r in enumerate(expected):
        assert info["J_e"][i] == r.costs["J_e"] and info["J_u"][i] == r.costs["J_u"]


@pytest.mark.parametrize("runs, word", [
    ({"observer": "eso3", "omega_o": 1.0}, "list of dicts"),
    ([{"observer": "eso3"}], "required"),
    ([{"observer": "eso3", "omega_o": 1.0, "colour": 1}], "unknown"),
    ([{"observer": "eso-x", "omega_o": 1.0}], "unknown observer"),
    ([{"observer": "eso3", "omega_o": True}], "omega_o"),
    ([{"observer": "eso3", "omega_o": -5.0}], "omega_o"),
    ([{"observer": "eso3", "omega_o": 100.0, "seed": 1.5}], "seed"),
    ([{"observer": "eso3", "omega_o": 100.0, "overrides": ["T", 5]}], "overrides"),
    ([{"observer": "eso3", "omega_o": 100.0, "overrides": {"T": 1e9}}], "limit"),
])
def test_bad_runs_are_clear_errors(runs, word):
    with pytest.raises(ValueError, match=word):
        replay_many(runs)


def test_a_replays_thread_count_lasts_for_that_call_only():
    from adrc_mj.mount import engine as E

    before = (E.workers(), E.POOL.size())
    assert before[0] == before[1] >= 1  # this machine's cores beyond the caller's
    with E.threads(1):
        assert E.workers() == 0 and E.POOL.size() == before[1]
    (alone,) = replay_many([RUNS[0]], nthread=1)
    assert alone.status == "ok" and (E.workers(), E.POOL.size()) == before


def test_bad_thread_counts_and_vector_arguments():
    with pytest.raises(ValueError, match="nthread"):
        replay_many([RUNS[0]], nthread=0)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ENV_ID, num_envs=0, vectorization_mode="vector_entry_point")
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.full((2, 1), np.nan))


def test_a_run_that_stops_early_does_not_hold_up_the_others():
    # the diverging run stops after about 1 s; the others must still run to their end, and in finite time
    runs = [{"observer": "am-reso", "omega_o": 450.0, "scenario": "mount-estimated",
             "overrides": {"mount.torque_limit": 1e9, "T": 8.0}},
            {"observer": "eso3", "omega_o": 140.0, "overrides": {"T": 8.0}}]
    bad, good = replay_many(runs, record=True)
    assert bad.status == "diverged" and good.status == "ok"
    assert len(good.t) == 8000 and len(bad.t) < 8000


def _scenarios(n=5):
    """Mixed plants, encoder noise on (its refill comes after 1002 periods)."""
    from adrc_mj.mount.replay import replay_scenario

    overrides = [SHORT, {**SHORT, "mount.tau_i": 3e-4}, {**SHORT, "mount.disturbance.amplitude": 0.5},
                 {**SHORT, "mount.torque_limit": 20.0}, SHORT]
    return [replay_scenario("mount", overrides[i % 5]) for i in range(n)]


def _engines(scns, copies=2):
    from adrc_mj.mount.engine import MountEngine

    engines = [MountEngine(scns, stop_on_divergence=False) for _ in range(copies)]
    for eng in engines:
        eng.reset(seeds=range(100, 100 + len(scns)))
    return engines


def _stepping_engines(n=5):
    return _engines(_scenarios(n))


def _commands(k, n):
    return 30.0 * np.sin(0.01 * k + np.arange(n))  # beyond the 20 N m limit of one plant: saturation too


def _within(seconds, fn):
    """Run ``fn`` on a helper thread with a deadline: a period that waits for a pool thread forever fails the
    test instead of hanging the suite (compiled code does not return to the interpreter to be interrupted)."""
    import threading

    t = threading.Thread(target=fn, daemon=True)
    t.start()
    t.join(timeout=seconds)
    assert not t.is_alive(), f"still running after {seconds} s: a period waits for a pool thread"


def test_a_period_shared_by_the_pool_is_bit_for_bit_each_simulation_alone():
    # masks, saturation and the encoder-noise refill included
    from adrc_mj.mount import engine as E

    if E.numba.get_num_threads() < 2:
        pytest.skip("one core: no pool")
    scns = _scenarios()
    (pooled,) = _engines(scns, 1)
    singles = [_engines([scn], 1)[0] for scn in scns]
    for i, eng in enumerate(singles):
        eng.reset(seeds=[100 + i])

    def run():
        mask = np.ones(5, dtype=bool)
        for k in range(1100):
            mask[k % 5] = k % 7 != 0  # some simulations sit out some periods
            cmd = _commands(k, 5)
            pooled.step(cmd, mask=mask)
            for i in np.flatnonzero(mask):
                singles[i].step(cmd[i:i + 1])

    _within(120, run)
    assert E.POOL.size() >= 1 and (pooled.S[:, E.S_K] > 900).all()
    for i, eng in enumerate(singles):
        assert np.array_equal(pooled.S[i], eng.S[0])
        for field in ("qpos", "qvel", "qacc_warmstart", "ctrl", "qfrc_applied", "time"):
            assert np.array_equal(getattr(pooled.datas[i], field), getattr(eng.datas[0], field)), field


def test_a_warning_in_a_shared_period_fails_its_own_simulation_only():
    from adrc_mj.mount import engine as E
    from adrc_mj.mount.replay import replay_scenario

    huge = replay_scenario("mount", {"T": 5.4, "mount.disturbance.amplitude": 1e300})
    fine = _scenarios(1)[0]
    (eng,), alone = _engines([fine, huge, fine], 1), [_engines([fine], 1)[0] for _ in range(2)]
    alone[1].reset(seeds=[102])  # simulation 2's seed in the batch
    with pytest.warns(RuntimeWarning, match="simulation 1: MuJoCo warned"):
        for k in range(20):
            cmd = _commands(k, 3)
            eng.step(cmd)
            alone[0].step(cmd[:1])
            alone[1].step(cmd[2:])
    assert list(eng.S[:, E.S_STATUS]) == [E.OK, E.FAILED, E.OK]
    assert "unstable" in eng.failure(1) and eng.datas[1].warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    assert not eng.datas[0].warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    assert np.array_equal(eng.S[0], alone[0].S[0]) and np.array_equal(eng.S[2], alone[1].S[0])


def test_the_caller_takes_the_whole_job_when_no_worker_comes():
    # a worker that the OS holds back (or one that is gone) must never hang a period or a policy step
    from adrc_mj.mount import engine as E

    orphan, alone = _stepping_engines()
    policy, single = ADRCPolicy("reso", 80.0, n=64), ADRCPolicy("reso", 80.0, n=64)
    E.POOL.resize(0)  # no worker left, yet each job opens for one
    try:
        out, act, ref = [], np.empty(64), np.empty(64)
        for k in range(20):
            obs = np.tile([1e-5 * k, 2e-5, 0.0, 0.0, 0.1], (64, 1))
            _within(60, lambda: out.append(E._plant(E.POOL.ctl, E.POOL.job, 1, orphan.P, orphan.S, orphan.A,
                                                    orphan.I, orphan.noise, orphan._active, _commands(k, 5),
                                                    orphan._no_el, orphan._all)))
            _within(60, lambda: out.append(E._policy(E.POOL.ctl, E.POOL.job, 1, policy.rows.C, policy.rows.X,
                                                     policy.rows.OM, policy.rows.W, obs, policy._pending,
                                                     policy._limits, act)))
            alone.step(_commands(k, 5))
            E.policy_step(single.rows, obs, single._pending, single._limits, ref)
            assert np.array_equal(act, ref)
    finally:
        E.set_threads(None)
    assert out == [0, -1] * 20 and np.array_equal(orphan.S, alone.S)


def _pool_threads():
    import threading

    return [t for t in threading.enumerate() if t.name.startswith("adrc_mj-pool")]


def test_every_engine_and_policy_shares_one_pool_of_workers():
    from adrc_mj.mount import engine as E

    envs = [gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point") for _ in range(3)]
    policy = ADRCPolicy("reso", 80.0, n=4)
    for vec in envs:
        obs, _ = vec.reset(seed=0)
        _within(60, lambda: vec.step(policy(obs)))
    assert len(_pool_threads()) == E.numba.get_num_threads() - 1  # one worker per further core, however many jobs
    try:
        E.set_threads(1)
        assert not _pool_threads()
        _within(60, lambda: envs[0].step(policy(obs)))  # the caller alone
    finally:
        E.set_threads(None)
    assert len(_pool_threads()) == E.numba.get_num_threads() - 1


def test_two_threads_stepping_at_once_get_what_each_gets_alone():
    # the one that finds the pool busy does its period alone; neither may see the other's job, nor lose one to
    # a pool that a third thread resizes meanwhile
    import threading

    from adrc_mj.mount import engine as E

    scns = _scenarios()
    (a, b), (a_alone, b_alone) = _engines(scns), _engines(scns)

    def drive(eng, sign):
        for k in range(2000):
            eng.step(sign * _commands(k, 5))

    drivers = [threading.Thread(target=drive, args=args, daemon=True) for args in ((a, 1.0), (b, -1.0))]
    resized = 0
    try:
        for t in drivers:
            t.start()
        while any(t.is_alive() for t in drivers) and resized < 10**4:
            E.set_threads(1 + resized % 2)
            resized += 1
        for t in drivers:
            t.join(timeout=120)
    finally:
        E.set_threads(None)
    assert not any(t.is_alive() for t in drivers) and resized > 2
    drive(a_alone, 1.0)
    drive(b_alone, -1.0)
    assert np.array_equal(a.S, a_alone.S) and np.array_equal(b.S, b_alone.S) and not np.array_equal(a.S, b.S)


def _fork(target, *args, timeout=120):
    """The exit code of ``target(*args)`` in a forked child, None if it hangs past ``timeout``."""
    import multiprocessing

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # fork with threads: the child uses none of them
        proc = multiprocessing.get_context("fork").Process(target=target, args=args)
        proc.start()
    proc.join(timeout=timeout)
    if proc.is_alive():
        proc.kill()
        return None
    return proc.exitcode


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_a_child_forked_while_another_thread_steps_steps_and_replays():
    """The child of a fork made while another thread steps on the pool, after a replay (which once ran on GNU
    OpenMP, which aborts a forked child), steps and replays on its own pool."""
    import threading

    eng, other = _stepping_engines()
    replay_many([RUNS[0], RUNS[1]])
    stop = threading.Event()

    def drive():
        k = 0
        while not stop.is_set():
            other.step(_commands(k, 5))
            k += 1
    driver = threading.Thread(target=drive, daemon=True)
    driver.start()
    try:
        codes = [_fork(_step_and_replay_in_child, eng) for _ in range(3)]
    finally:
        stop.set()
        driver.join()
    assert codes == [0, 0, 0]


def _step_and_replay_in_child(eng):
    from adrc_mj.mount import engine as E

    for k in range(50):
        eng.step(_commands(k, 5))
    (short,) = replay_many([dict(RUNS[0], overrides={"T": 0.3, "t_from": 0.0})])
    assert short.status == "ok" and E.POOL.size() == len(_pool_threads()) == E.numba.config.NUMBA_NUM_THREADS - 1


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_a_fork_during_another_threads_compile_gives_a_child_that_compiles():
    import threading

    from numba.core.compiler_lock import global_compiler_lock

    held = threading.Event()

    def compiling():  # what a thread compiling a function does: hold numba's lock a while
        with global_compiler_lock:
            held.set()
            threading.Event().wait(1.0)
    thread = threading.Thread(target=compiling)
    thread.start()
    held.wait()
    try:
        assert _fork(_compile_in_child, timeout=60) == 0
    finally:
        thread.join()


def _compile_in_child():
    import numba

    assert numba.njit(lambda x: x + 1)(1) == 2  # a function the parent never compiled
