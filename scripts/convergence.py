"""Table 3's replay against its physics step: every cell at ``mount.substeps`` = 1, 2, 4 and 8 (a step of
Ts / n), for two noise seeds (AM RESO, a chaotic loop: at each of the disturbance's phases the identification
averages over), and whether it is converged at the default.

A cell is converged at n where it is within 1 % of its value at 4 n, for every seed (phase). A cell whose values over
steps and seeds scatter (a limit cycle at the torque limit, a marginal loop) has no converged value: it is shown as
its range over the finer steps and the seeds, and said to be so.

    python scripts/convergence.py [--scenario mount,mount-estimated] [--substeps 1,2,4,8] [--seeds 0,1]
                                  [--json FILE]
"""
import argparse
import json
import time

import numpy as np

from adrc_mj import OBSERVERS, replay_many
from adrc_mj.core.paper import paper_omega
from adrc_mj.mount.identify import PHASES, cell_overrides
from adrc_mj.mount.params import MountParams

TOLERANCE = 0.01


def cells(scenario: str, steps: list[int], seeds: list[int]) -> tuple[dict, dict]:
    """``{(observer, cost): {n: [value per seed]}}`` (None where a run did not finish) and the wall time per n."""
    out, wall = {}, {}
    for n in steps:
        start = time.perf_counter()
        runs = [{"observer": o, "omega_o": paper_omega(o, "mount"), "seed": s, "overrides": {"mount.substeps": n}}
                for o in OBSERVERS if o != "am-reso" for s in seeds]
        runs += [{"observer": "am-reso", "omega_o": paper_omega("am-reso", "mount"), "overrides": ov}
                 for ov in cell_overrides("am-reso", {"mount.substeps": n})]
        for res in replay_many(runs, scenario=scenario):
            for cost in ("J_e", "J_u"):
                value = res.costs[cost] if res.costs else None
                out.setdefault((res.run["observer"], cost), {}).setdefault(n, []).append(value)
        wall[n] = time.perf_counter() - start
    return out, wall


def verdict(values: dict, n: int) -> str:
    """Converged at n (within TOLERANCE of 4 n for every seed), or the spread where it is not."""
    if n not in values or 4 * n not in values or None in values[n] + values[4 * n]:
        return "no run finished" if all(v is None for vs in values.values() for v in vs) else "-"
    worst = max(abs(a / b - 1) for a, b in zip(values[n], values[4 * n]))
    if worst <= TOLERANCE:
        return f"converged ({100 * worst:.2f} % from {4 * n})"
    fine = [v for m, vs in values.items() if m >= n for v in vs]
    return f"not converged: {min(fine):.4g} to {max(fine):.4g} over steps >= Ts/{n} and seeds (phases)"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="mount,mount-estimated")
    parser.add_argument("--substeps", default="1,2,4,8")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--json", default=None, help="also write the values as JSON")
    args = parser.parse_args()
    steps = [int(v) for v in args.substeps.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    default = MountParams().substeps
    report = {}
    for scenario in args.scenario.split(","):
        values, wall = cells(scenario, steps, seeds)
        print(f"{scenario}: Table 3's cells (mean over seeds {seeds}, AM RESO's over the disturbance's {len(PHASES)} "
              f"phases; J_e in 1e-6 rad, J_u in N^2 m^2) against the substeps n of a 1 ms period; the default is "
              f"n = {default}\n")
        print("| observer | cost | " + " | ".join(f"n={n}" for n in steps) + f" | at n={default} |")
        print("|---|---|" + "---|" * len(steps) + "---|")
        for (obs, cost), by_n in values.items():
            scale = 1e6 if cost == "J_e" else 1.0
            shown = [f"{scale * np.mean(v):.4f}" if None not in v else "-" for v in (by_n[n] for n in steps)]
            print(f"| {obs} | {cost} | " + " | ".join(shown) + f" | {verdict(by_n, default)} |")
        print(f"\nwall time per step count ({(len(OBSERVERS) - 1) * len(seeds) + len(PHASES)} replays of 20 s): "
              + ", ".join(f"n={n} {wall[n]:.1f} s" for n in steps) + "\n")
        report[scenario] = {f"{o} {c}": {str(n): v for n, v in by_n.items()} for (o, c), by_n in values.items()}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
