"""Benchmark the sweep backends: parallel efficiency against a serial loop measured in the same run, start-up
cost and per-run overhead of each backend.

    python scripts/bench_sweep.py [--scenario sim-noisy] [--omegas 16] [--jobs 2] [--backends local,dask,ray]
                                  [--repeat 3]

Serial baseline: ``run_one`` called in one process over the grid. Each backend runs the whole grid and its first
quarter, each in a fresh process (a cold start, as a user sees it; loky would otherwise reuse warm workers).
Speed-up ``T_serial / T_sweep`` and efficiency ``speed-up / jobs`` are over the whole cold sweep; the difference
of the two sweeps gives the parallel cost per run (``slope``), hence the start-up ``T_sweep - runs * slope`` and
the per-run overhead ``jobs * slope - T_serial / runs`` (the least robust figure: a few runs' imbalance moves it).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from adrc_mj import OBSERVERS
from adrc_mj.front.sweep import grid, run_one


CHILD = """
import sys, time, json, tempfile, os
from adrc_mj.front.sweep import grid, sweep
runs = grid(*json.loads(sys.argv[1]))
with tempfile.TemporaryDirectory() as tmp:
    start = time.perf_counter()
    sweep(runs, os.path.join(tmp, "s.jsonl"), sys.argv[2], n_jobs=int(sys.argv[3]), progress=False)
print(time.perf_counter() - start)
"""


def timed_sweep(spec, backend, jobs):
    """Wall time of a cold sweep in a fresh interpreter (backend start-up included)."""
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec), backend, str(jobs)], capture_output=True,
                         text=True)
    if out.returncode:
        raise ValueError(out.stderr.strip().splitlines()[-1])
    return float(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="sim-noisy")
    parser.add_argument("--omegas", type=int, default=16, help="omega_o values per observer (log-spaced)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count())
    parser.add_argument("--backends", default="local,dask,ray")
    parser.add_argument("--repeat", type=int, default=3, help="take the least of this many timings of each")
    args = parser.parse_args()
    low, high = (80.0, 600.0) if args.scenario == "mount" else (150.0, 1500.0)  # stable for all six
    observers = [o for o in OBSERVERS if args.scenario != "mount" or o != "am-reso"]
    omegas = [low * (high / low) ** (i / max(args.omegas - 1, 1)) for i in range(args.omegas)]
    spec = [args.scenario, observers, omegas, [0]]
    runs = grid(*spec)
    quarter = [args.scenario, observers, omegas[: max(1, len(omegas) // 4)], [0]]
    n_small = len(grid(*quarter))
    run_one(runs[0])  # imports and caches warm, as in a worker after its first run
    serial = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        for r in runs:
            run_one(r)
        serial.append(time.perf_counter() - start)
    serial = min(serial)
    print(f"{args.scenario}: {len(runs)} runs, serial {serial:.2f} s ({1e3 * serial / len(runs):.1f} ms/run), "
          f"{args.jobs} jobs on {os.cpu_count()} cores\n")
    print("| backend | cold sweep [s] | speed-up | efficiency | start-up [s] | overhead per run [ms] |\n"
          "|---|---|---|---|---|---|")
    for backend in args.backends.split(","):
        try:
            t_small = min(timed_sweep(quarter, backend, args.jobs) for _ in range(args.repeat))
            t_all = min(timed_sweep(spec, backend, args.jobs) for _ in range(args.repeat))
        except ValueError as err:  # e.g. the backend is not installed
            print(f"| {backend} | {err} | | | | |")
            continue
        slope = (t_all - t_small) / (len(runs) - n_small)  # parallel seconds per run, start-up excluded
        overhead = args.jobs * slope - serial / len(runs)
        print(f"| {backend} | {t_all:.2f} | {serial / t_all:.2f} | {serial / (args.jobs * t_all):.2f} | "
              f"{t_all - slope * len(runs):.2f} | {1e3 * overhead:.1f} |", flush=True)

if __name__ == "__main__":
    main()
