"""Compare the six observers on the telescope mount through the gymnasium env (Table 3 of the paper).

Every observer runs as an ``ADRCPolicy`` agent on ``gymnasium.make("adrc_mj/TelescopeMount-v0")``; the numbers
equal those of ``adrc-mj table 3`` because that command runs the same env and policy. AM RESO, whose loop is
chaotic, is the mean of one episode per phase of the disturbance (``adrc_mj.mount.identify.PHASES``), as there.

    python scripts/compare_observers.py [--json] [--seed N] [--set KEY=VALUE ...]
"""
import argparse
import json

import gymnasium as gym
import numpy as np

import adrc_mj  # noqa: F401  (registers adrc_mj/TelescopeMount-v0)
from adrc_mj import OBSERVERS, ADRCPolicy
from adrc_mj.core.paper import paper_row
from adrc_mj.mount.identify import cell_overrides

KEYS = ("J_e", "J_u", "J_e_arcsec", "J_e_int", "J_u_int", "saturated")


def episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info, terminated


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", metavar="KEY=VALUE")
    args = parser.parse_args()
    overrides = dict(pair.split("=", 1) for pair in args.set or ())
    rows = []
    for obs_name in OBSERVERS:
        paper = paper_row(3, obs_name)
        row, infos = {"observer": obs_name, "omega_o": paper["omega_o"], "paper": paper}, []
        for cell in cell_overrides(obs_name, overrides):
            env = gym.make("adrc_mj/TelescopeMount-v0", overrides=cell)
            info, diverged = episode(env, ADRCPolicy.for_env(env, obs_name, paper["omega_o"]), args.seed)
            env.close()
            if diverged:
                row["status"] = f"diverged at t={info['t']:.2f} s"
                break
            infos.append(info)
        else:
            row.update({k: float(np.mean([i[k] for i in infos])) for k in KEYS})
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print("observer  omega_o   J_e [1e-6 rad]  (arcsec)   paper   J_u      paper")
    for r in rows:
        p = r["paper"]
        if "J_e" not in r:
            print(f"{r['observer']:8s} {r['omega_o']:7g}   {r['status']}")
            continue
        sat = f"   torque saturated {100 * r['saturated']:.0f} %" if r["saturated"] else ""
        print(f"{r['observer']:8s} {r['omega_o']:7g}   {r['J_e'] * 1e6:8.3f}  ({r['J_e_arcsec']:.3f}\")  "
              f"{p['J_e_1e-6']:6}  {r['J_u']:8.3f}  {p['J_u']:5}{sat}")


if __name__ == "__main__":
    main()
