"""Benchmark: env steps per second against gymnasium's Reacher-v5, side by side, random actions.

    python scripts/bench_env.py [--steps N] [--repeats R] [--arms 1 8 32]
    python scripts/bench_env.py --timesteps 0.001,0.00075,0.0005   # what a finer physics step costs

Also splits the env's step into physics (mj_step for the substeps) and the env's own work
(action check, sensors, reward, state, info), the "overhead", whose target is at most 25 % of the
physics time: measured on the env's own step (unwrapped) and through gymnasium.make, whose
three wrappers (PassiveEnvChecker, OrderEnforcing, TimeLimit) add their own Python calls,
and on the step's Python path alone (what steps it where pamarm._step_core is not compiled).

``--timesteps`` instead times the env (festo, track, through ``gymnasium.make``) at each
physics time step given, against Reacher-v5, interleaved: the cost of a finer step.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pamarm  # noqa: F401  (registers pamarm/PamArm-v0)
from pamarm.benchmarks import env_benchmark, env_steps_per_second, machine, vector_env_benchmark


def timestep_cost(timesteps: list[float], steps: int, repeats: int) -> None:
    """Print env steps/s at each physics time step [s] and its ratio to Reacher-v5's, median of ``repeats``."""
    envs = {"Reacher-v5": gym.make("Reacher-v5")}
    for dt in dict.fromkeys(timesteps):  # each once, in the order given
        envs[f"pamarm/PamArm-v0, {dt * 1e3:g} ms"] = gym.make("pamarm/PamArm-v0", overrides={"timestep": dt})
    actions = {}
    for name, env in envs.items():
        env.action_space.seed(0)
        actions[name] = [env.action_space.sample() for _ in range(steps)]
    rates = {name: [] for name in envs}
    for _ in range(repeats):
        for name, env in envs.items():
            rates[name].append(env_steps_per_second(env, actions[name]))
    median = {name: float(np.median(r)) for name, r in rates.items()}
    print(f"machine: {machine()}")
    print("| env | physics steps per env step | steps/s | ratio to Reacher-v5 |")
    print("|---|---:|---:|---:|")
    for name, env in envs.items():
        substeps = getattr(env.unwrapped, "substeps", getattr(env.unwrapped, "frame_skip", 1))
        print(f"| {name} | {substeps} | {median[name]:,.0f} | {median[name] / median['Reacher-v5']:.2f} |")
    for env in envs.values():
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--arms", type=int, nargs="+", default=[8], help="arm counts for the vector env comparison")
    parser.add_argument(
        "--timesteps",
        help="physics time steps [s], comma-separated: time the env at each instead (steps / 2 per measurement)",
    )
    args = parser.parse_args()
    if args.timesteps:
        timestep_cost([float(t) for t in args.timesteps.split(",")], args.steps // 2, args.repeats)
        return
    r = env_benchmark(args.steps, args.repeats)
    print(f"machine: {machine()}")
    print("| env | steps/s |")
    print("|---|---:|")
    print(f"| pamarm/PamArm-v0 (festo, track) | {r['pamarm_steps_per_s']:,.0f} |")
    print(f"| Reacher-v5 | {r['reacher_steps_per_s']:,.0f} |")
    print(f"| pamarm/PamArm-v0 unwrapped (its own step) | {r['unwrapped_steps_per_s']:,.0f} |")
    print(f"| pamarm physics alone (3 mj_step per env step) | {r['physics_steps_per_s']:,.0f} |")
    print(
        f"\nratio pamarm / Reacher-v5: {r['ratio']:.2f} (target >= 3.0); env overhead: "
        f"{100 * r['overhead']:.0f} % of its {r['physics_us']:.2f} us of physics per step (target <= 25 %), "
        f"{100 * r['overhead_wrapped']:.0f} % through gymnasium.make; the env's step with its physics skipped "
        f"takes {r['own_work_us']:.2f} us ({100 * r['own_work_us'] / r['physics_us']:.0f} % of the physics); "
        f"its Python path (the step where pamarm._step_core is not compiled) has {100 * r['overhead_python']:.0f} % "
        f"overhead, {r['unwrapped_steps_per_s'] / r['python_path_steps_per_s']:.2f}x the time of the C core's step"
    )
    if r["overhead_in_step"] is not None:
        low, high = r["overhead_in_step_range"]
        print(
            f"split inside the env's own steps (CPU cycles in its physics calls vs the rest of the step): "
            f"overhead {100 * r['overhead_in_step']:.0f} % of the physics (median; {100 * low:.0f}-{100 * high:.0f} %"
            f" over {args.repeats} repeats)"
        )
    for arms in args.arms:
        v = vector_env_benchmark(arms, steps=max(1, args.steps // 10), repeats=args.repeats)
        label = f"{arms} arm{'s' if arms > 1 else ''}"
        print(
            f"native vector env ({label}, gymnasium.make_vec's default here): {v['native_steps_per_s']:,.0f} "
            f"steps/s per arm, {v['speedup']:.2f}x SyncVectorEnv's {v['sync_steps_per_s']:,.0f}; its overhead per "
            f"arm {100 * v['overhead']:.0f} % of the physics"
        )


if __name__ == "__main__":
    main()
