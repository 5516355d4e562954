"""Env throughput, measured in one run: the native vector env with a batched ADRC policy beside its floor (bare
``mujoco.batch`` stepping of the same simulations, same substeps, no control) and beside gymnasium's
``SyncVectorEnv`` over copies of the single env; and the single env's ``rgb_array`` frame.

    python scripts/bench_env.py [--num-envs 64] [--steps 2000] [--rounds 5] [--frames 20]
"""
import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import batch as mjbatch

import adrc_mj  # noqa: F401  (registers the env)
from adrc_mj import ADRCPolicy
from adrc_mj.mount.mjcf import model_for
from adrc_mj.mount.params import MountParams

ENV_ID = "adrc_mj/TelescopeMount-v0"


def env_steps_per_second(envs, policy, n: int, steps: int) -> float:
    obs, _ = envs.reset(seed=0)
    policy.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = envs.step(policy(obs))
    return steps * n / (time.perf_counter() - t0)


def floor_steps_per_second(b, steps: int) -> float:
    nsub = int(round(1e-3 / b.get_model(0).opt.timestep))
    t0 = time.perf_counter()
    for _ in range(steps):
        b.step(nstep=nsub)
    return steps * b.nsim / (time.perf_counter() - t0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=2000, help="vector steps per timing (default 2000)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating timings of each (default 5)")
    parser.add_argument("--frames", type=int, default=20, help="rendered frames (default 20)")
    args = parser.parse_args()
    n = args.num_envs
    native = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    policy = ADRCPolicy("reso", 80.0, n=n)
    b = mjbatch.Batch(model_for(MountParams(), visual=False), nsim=n)  # the model the vector env steps
    env_steps_per_second(native, policy, n, 10)  # compile or load the cache outside the timing
    # rounds that alternate the two, so that a burst of load on this shared machine hits both; the best of each
    ratios, ours, floor = [], 0.0, 0.0
    for _ in range(args.rounds):
        o, f = env_steps_per_second(native, policy, n, args.steps), floor_steps_per_second(b, args.steps)
        ratios.append(f / o)
        ours, floor = max(ours, o), max(floor, f)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync")
    theirs = env_steps_per_second(sync, policy, n, max(args.steps // 10, 20))
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    t0 = time.perf_counter()
    for _ in range(args.frames):
        env.step(np.zeros(1))
        frame = env.render()
    ms = (time.perf_counter() - t0) / args.frames * 1e3
    print(f"{n} envs, env steps per second (one env step = one 1 ms control period; MuJoCo {mujoco.__version__}):")
    print(f"  floor: mujoco.batch, no control         {floor:10.0f}")
    print(f"  native vector env + batched ADRCPolicy  {ours:10.0f}   {floor / ours:.2f}x the floor's time "
          f"(best of {args.rounds} rounds each; per round {min(ratios):.2f}-{max(ratios):.2f}x, median "
          f"{np.median(ratios):.2f}x)")
    print(f"  SyncVectorEnv + batched ADRCPolicy      {theirs:10.0f}   native is {ours / theirs:.1f}x faster")
    print(f"single env rgb_array frame {frame.shape[1]}x{frame.shape[0]}: {ms:.1f} ms")


if __name__ == "__main__":
    main()
