"""Benchmark the mount engine against a bare ``mj_step`` loop on the same model, in the same run.

    python scripts/bench_mount.py [--seconds 20] [--batch 64] [--repeat 3] [--json] [--observers [NAME,...]] [--sky]

Timings, best of ``--repeat``, each per simulation-substep (one RK4 step of one simulation), all on the model the
engine steps (the MJCF without what only a renderer reads):
  bare      ``mujoco.mj_step`` (MuJoCo's RK4) in a Python loop on one ``MjData``, nothing else: the baseline;
  batch     ``mujoco.batch.Batch`` stepping ``--batch`` simulations, ``nstep`` = the substeps of a control period,
            no control, no friction: the floor of a Python-driven batch;
  replay    one experiment replay (``replay_many`` of one run, RESO, LuGre, h_m_hat, one thread);
  replays   ``--batch`` replays in one ``replay_many`` call (mixed observers, all threads).
Prints microseconds per simulation-substep and the ratios to the bare loop. ``--sky`` adds ``--batch`` replays
with both axes under ADRC on a star track, against the single-axis batch. ``--observers`` adds, for each observer
beyond the paper's six, ``--batch`` replays of it against ``--batch`` replays of an ESO of the same state dimension
(``eso<m>`` up to m = 6; above, where ESOs of high order peak until they lose the mount at this omega_o or cannot
be built, ESO n = 3 with m - 3 decoupled stable states added), in the same run: the engine's cost per step depends
only on that dimension.
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import numba
from mujoco import batch as mjbatch

import numpy as np

from adrc_mj import BEYOND, OBSERVERS, lti_observer, make_observer, register_observer, replay_many
from adrc_mj.core.observers import parse_name
from adrc_mj.core.paper import paper_omega
from adrc_mj.mount.mjcf import model_for
from adrc_mj.mount.params import MountParams

#: the omega_o of the observer timings: every new observer is stable there on the identified mount
OMEGA = 150.0


def same_size_eso(m: int) -> str:
    """The name of an ESO of state dimension ``m`` (registered here where ``eso<m>`` cannot be built)."""
    if m <= 6:
        return f"eso{m}"

    def build(omega_o, params):
        eso = make_observer("eso3", omega_o)
        F, G, C = np.zeros((m, m)), np.zeros((m, 2)), np.zeros((3, m))
        F[:3, :3], G[:3], C[:, :3] = eso.F, eso.G, eso.C
        F[3:, 3:] = -omega_o * np.eye(m - 3)  # decoupled, stable: the same dense products as a coupled m
        return lti_observer(f"eso3-pad{m}", omega_o, C, F, G)
    register_observer(f"eso3-pad{m}", build)
    return f"eso3-pad{m}"


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run (default 20)")
    ap.add_argument("--batch", type=int, default=64, help="simulations of the batched timings (default 64)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing, best kept (default 3)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    ap.add_argument("--observers", nargs="?", const=",".join(BEYOND), default="",
                    help="time each new observer (or those listed, comma-separated) against a same-size ESO")
    ap.add_argument("--sky", action="store_true",
                    help="time --batch two-axis replays on the sky against --batch single-axis ones")
    args = ap.parse_args(argv)

    model = model_for(MountParams(), visual=False)  # the model the engine steps: no geoms, cameras or lights
    data = mujoco.MjData(model)
    periods = int(round(args.seconds / 1e-3))
    nsub = int(round(1e-3 / model.opt.timestep))
    substeps = periods * nsub

    def bare():
        mujoco.mj_resetDataKeyframe(model, data, 0)
        for _ in range(substeps):
            mujoco.mj_step(model, data)

    b = mjbatch.Batch(model, nsim=args.batch)

    def floor():
        for _ in range(periods):
            b.step(nstep=nsub)

    ov = {"T": args.seconds, "t_from": 0.0}
    one = [{"observer": "reso", "omega_o": 80.0, "overrides": ov}]
    names = [o for o in OBSERVERS if o != "am-reso"]  # am-reso at Table 3's 450 saturates: a different load
    many = [{"observer": names[k % len(names)], "omega_o": paper_omega(names[k % len(names)], "mount"),
             "overrides": ov, "seed": k} for k in range(args.batch)]
    replay_many(one, nthread=1)  # compile (or load the cache) outside the timings
    t_bare = best(bare, args.repeat) / substeps
    t_floor = best(floor, args.repeat) / (substeps * args.batch)
    t_one = best(lambda: replay_many(one, nthread=1), args.repeat) / substeps
    t_many = best(lambda: replay_many(many), args.repeat) / (substeps * args.batch)
    out = {"simulated_s": args.seconds, "substeps_per_run": substeps, "batch": args.batch,
           "threads": numba.config.NUMBA_NUM_THREADS, "bare_us": t_bare * 1e6,
           "mujoco_batch_us": t_floor * 1e6, "replay_us": t_one * 1e6, "replays_us": t_many * 1e6,
           "ratio_mujoco_batch": t_floor / t_bare, "ratio_replay": t_one / t_bare, "ratio_replays": t_many / t_bare,
           "mujoco": mujoco.__version__, "python": platform.python_version(), "machine": platform.machine()}
    if args.observers:
        def batch(name):
            runs = [{"observer": name, "omega_o": OMEGA, "overrides": ov, "seed": k} for k in range(args.batch)]
            lost = [r.status for r in replay_many(runs[:1], nthread=1) if r.status != "ok"]
            if lost:  # a run that stops early would time fewer steps
                raise SystemExit(f"{name} at omega_o={OMEGA:g} does not run to the end ({lost[0]}): no timing")
            return best(lambda: replay_many(runs), args.repeat) / (substeps * args.batch)
        out["observers"] = []
        for name in args.observers.split(","):
            base = same_size_eso(parse_name(name).order)
            t_new, t_base = batch(name), batch(base)
            out["observers"].append({"observer": name, "baseline": base, "us": t_new * 1e6, "baseline_us": t_base * 1e6,
                                     "ratio": t_new / t_base})
    if args.sky:  # both axes under ADRC on a star track (the closed form: no astropy in the timing)
        sky = [{**run, "overrides": {**ov, "reference.case": "rising", "reference.source": "closed-form"}}
               for run in many]
        replay_many(sky[:1], scenario="sky", nthread=1)
        t_sky = best(lambda: replay_many(sky, scenario="sky"), args.repeat) / (substeps * args.batch)
        out.update(sky_us=t_sky * 1e6, ratio_sky=t_sky / t_many)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.seconds:g} s simulated, {substeps} substeps per run, batch of {args.batch} on "
          f"{out['threads']} threads (MuJoCo {mujoco.__version__}); microseconds per simulation-substep:")
    print(f"  bare mj_step loop (baseline)       {out['bare_us']:6.2f} us")
    print(f"  mujoco.batch, no control (floor)   {out['mujoco_batch_us']:6.2f} us   ratio "
          f"{out['ratio_mujoco_batch']:.2f}")
    print(f"  one replay (N = 1, one thread)     {out['replay_us']:6.2f} us   ratio {out['ratio_replay']:.2f}")
    print(f"  {args.batch} replays in one batch          {out['replays_us']:6.2f} us   ratio "
          f"{out['ratio_replays']:.2f}")
    if args.sky:
        print(f"  {args.batch} two-axis sky replays       {out['sky_us']:6.2f} us   ratio {out['ratio_sky']:.2f} "
              f"of the single-axis batch")
    if args.observers:
        print(f"observers beyond the paper's six, {args.batch} replays at omega_o = {OMEGA:g}, against the same "
              f"number of an ESO of the same state dimension:")
        for r in out["observers"]:
            print(f"  {r['observer']:8s} {r['us']:6.2f} us   {r['baseline']:11s} {r['baseline_us']:6.2f} us   "
                  f"ratio {r['ratio']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
