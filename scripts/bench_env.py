"""Benchmark: env steps per second against gymnasium's Reacher-v5, side by side, random actions.

    python scripts/bench_env.py [--steps N] [--repeats R]

Also splits the env's step into physics (mj_step for the substeps) and the env's own work
(sensors, reward, info), the "overhead" the issue bounds at 25 % of the physics time.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco

import pamarm  # noqa: F401  (registers pamarm/PamArm-v0)
from pamarm.benchmarks import machine


def _steps_per_second(env: gym.Env, steps: int) -> float:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def _physics_only(env: gym.Env, steps: int) -> float:
    base = env.unwrapped
    base.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(base.model, base.data, nstep=base.substeps)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    envs = {"pamarm/PamArm-v0 (festo, track)": gym.make("pamarm/PamArm-v0"),
            "Reacher-v5": gym.make("Reacher-v5")}
    best = dict.fromkeys(envs, 0.0)
    physics = 0.0
    for _ in range(args.repeats):  # interleaved, best of the repeats
        for name, env in envs.items():
            best[name] = max(best[name], _steps_per_second(env, args.steps))
        physics = max(physics, _physics_only(envs["pamarm/PamArm-v0 (festo, track)"], args.steps))
    pam, reacher = best.values()
    overhead = (1 / pam - 1 / physics) / (1 / physics)
    print(f"machine: {machine()}")
    print("| env | steps/s |")
    print("|---|---:|")
    for name, rate in best.items():
        print(f"| {name} | {rate:,.0f} |")
    print(f"| pamarm physics alone (3 mj_step per env step) | {physics:,.0f} |")
    print(f"\nratio pamarm / Reacher-v5: {pam / reacher:.2f} (target >= 1.0); "
          f"env overhead: {100 * overhead:.0f} % of its physics time (target <= 25 %)")


if __name__ == "__main__":
    main()
