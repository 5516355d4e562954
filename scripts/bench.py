"""Benchmark of the simulation study. Every timing stands beside a baseline measured in the same run, so that the
ratios hold when the machine's load moves both:

* Table 1 (six 20 s runs) and Table 2 (six observers x 20 seeds), costs alone, with the time histories, and
  Table 2 in closed form, against the exact propagation alone (the chunk-state recursion every run needs);
* the same tables with BLAS on its default thread count instead of the one thread the linear path pins it to;
* a per-step Python loop (pyadrc-style: sampled observer and plant, numpy per step) against the exact path;
* start-up, ``import adrc_mj`` and ``adrc-mj --help``, against a bare interpreter;
* and the accuracy the timings buy: ESO n=3's Table 2 costs on the default cost grid against dt=1e-5.

    python scripts/bench.py [--repeat 5]
"""
import argparse
import contextlib
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy.linalg import expm
from threadpoolctl import threadpool_info

from adrc_mj import OBSERVERS, make_observer, simulate
from adrc_mj.study import linear
from adrc_mj.study.expectation import expected_costs
from adrc_mj.core.metrics import COSTS
from adrc_mj.core.paper import paper_omega, paper_row
from adrc_mj.scenarios import get_scenario


def timings(fn, repeat):
    """Wall times of ``repeat`` calls after a warm-up call, in seconds."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return np.array(times)


def per_step_loop(observer, omega_o, dt=1e-4):
    """A plain per-step loop over the same scenario: ZOH observer, ZOH plant, eq. (3) every step."""
    scn = get_scenario("sim-clean")
    ref, dist, ctl = scn.reference, scn.disturbance, scn.controller
    obs = make_observer(observer, omega_o, **scn.observer.options(observer)).discretise(dt)
    Ap = np.array([[0.0, 1.0], [-1.0, -2.0]])
    Mp = np.zeros((3, 3))
    Mp[:2, :2], Mp[1, 2] = Ap, 1.0
    Ep = expm(Mp * dt)
    Ad, Bd = Ep[:2, :2], Ep[:2, 2]
    Af = np.diag(np.full(5, -1 / ref.tau)) + np.diag(np.full(4, 1 / ref.tau), -1)
    Mf = np.zeros((6, 6))
    Mf[:5, :5], Mf[0, 5] = Af, 1 / ref.tau
    Ef = expm(Mf * dt)
    x, xr, xo = np.zeros(2), np.zeros(6), np.zeros(obs.Ad.shape[0])
    J_u = 0.0
    for k in range(round(scn.T / dt)):
        t = k * dt
        xr[5] = ref.amplitude if t >= ref.step_time else 0.0
        e = xr[4] - x[0]
        _, e_dot_hat, f_hat = obs.C @ xo
        tau = ctl.torque(t, e, e_dot_hat, f_hat)
        tau_star = dist.amplitude * math.sin(dist.omega * t) if t >= dist.start else 0.0
        J_u += tau * tau * dt
        xo = obs.step(xo, e, tau)
        x = Ad @ x + Bd * (tau - tau_star)
        xr = Ef @ xr
    return J_u


def start_up(argv, repeat):
    """Least wall time of a fresh process running ``argv``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rep = args.repeat
    clean, noisy = get_scenario("sim-clean"), get_scenario("sim-noisy")
    observers = {name: {s.name: make_observer(name, paper_omega(name, s.name), omega_r=15.0) for s in (clean, noisy)}
                 for name in OBSERVERS}

    cases = {
        "Table 1, costs": (lambda: [simulate("sim-clean", o, trace=False) for o in OBSERVERS],
                           lambda: [linear.propagate(clean, observers[o]["sim-clean"]) for o in OBSERVERS], rep),
        "Table 1, with time histories": (lambda: [simulate("sim-clean", o) for o in OBSERVERS], None, rep),
        "Table 2 (20 seeds), costs": (
            lambda: [simulate("sim-noisy", o, seeds=range(20), trace=False) for o in OBSERVERS],
            lambda: [linear.propagate(noisy, observers[o]["sim-noisy"], range(20)) for o in OBSERVERS],
            max(1, rep // 2)),
        "Table 2 (20 seeds), with time histories": (
            lambda: [simulate("sim-noisy", o, seeds=range(20)) for o in OBSERVERS], None, max(1, rep // 2)),
        "Table 2 in closed form": (lambda: [expected_costs("sim-noisy", o) for o in OBSERVERS], None,
                                   max(1, rep // 2)),
    }
    print("each: least (and largest) of the timed calls after a warm-up; baseline: the exact propagation alone of "
          "the same runs")
    pinned = {}
    for name, (fn, base, n) in cases.items():
        t = timings(fn, n)
        pinned[name] = t
        line = f"  {name:40s} {t.min() * 1e3:8.1f} ms ({t.max() * 1e3:.1f})"
        if base is not None:
            with linear.one_blas_thread():  # as simulate runs it
                b = timings(base, n).min()
            line += f"   propagation alone {b * 1e3:.1f} ms: {t.min() / b:.1f}x"
        print(line, flush=True)

    threads = max([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"], default=1)
    print(f"BLAS on its default {threads} thread(s) instead of one (same calls):")
    with contextlib.ExitStack() as stack:
        stack.callback(setattr, linear, "one_blas_thread", linear.one_blas_thread)
        linear.one_blas_thread = contextlib.nullcontext
        for name in ("Table 1, costs", "Table 2 (20 seeds), costs"):
            fn, _, n = cases[name]
            t = timings(fn, 2 * n)
            print(f"  {name:40s} {t.min() * 1e3:8.1f} ms ({t.max() * 1e3:.1f})   against one thread: "
                  f"{t.min() / pinned[name].min():.2f}x least, {t.max() / pinned[name].max():.2f}x largest")

    exact = simulate("sim-clean", "eso3", trace=False).costs["J_u"]
    t0 = time.perf_counter()
    loop_J_u = per_step_loop("eso3", paper_row(1, "eso3")["omega_o"])
    t_loop = time.perf_counter() - t0
    per_run = pinned["Table 1, costs"].min() / 6
    print(f"per-step Python loop, one 20 s run at dt=1e-4: {t_loop * 1e3:.0f} ms, J_u {loop_J_u:.3f} "
          f"({100 * (loop_J_u / exact - 1):+.3f} % from exact): {t_loop / per_run:.0f}x the exact path per run")

    exe = os.path.join(os.path.dirname(sys.executable), "adrc-mj")
    bare = start_up([sys.executable, "-c", "pass"], rep)
    imp = start_up([sys.executable, "-c", "import adrc_mj"], rep)
    helped = start_up([exe, "--help"], rep)
    print(f"start-up: bare interpreter {bare * 1e3:.0f} ms; import adrc_mj {imp * 1e3:.0f} ms ({imp / bare:.1f}x); "
          f"adrc-mj --help {helped * 1e3:.0f} ms ({helped / bare:.1f}x)")

    grid = simulate("sim-noisy", "eso3", seeds=range(20), trace=False)
    fine = simulate("sim-noisy", "eso3", seeds=range(20), trace=False, overrides={"dt": 1e-5})
    print(f"ESO n=3, Table 2 (20 seeds) on its cost grid ({grid.cost_dt * 1e3:.3g} ms) against dt=1e-5: "
          + ", ".join(f"{k} {np.mean(grid.costs[k]) / np.mean(fine.costs[k]) - 1:+.1e}" for k in COSTS))


if __name__ == "__main__":
    main()
