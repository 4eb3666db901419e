"""Benchmark: env steps per second against gymnasium's Reacher-v5, side by side, random actions.

    python scripts/bench_env.py [--steps N] [--repeats R]

Also splits the env's step into physics (mj_step for the substeps) and the env's own work
(sensors, reward, info), the "overhead" the issue bounds at 25 % of the physics time.
"""

from __future__ import annotations

import argparse

import pamarm  # noqa: F401  (registers pamarm/PamArm-v0)
from pamarm.benchmarks import env_benchmark, machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    r = env_benchmark(args.steps, args.repeats)
    print(f"machine: {machine()}")
    print("| env | steps/s |")
    print("|---|---:|")
    print(f"| pamarm/PamArm-v0 (festo, track) | {r['pamarm_steps_per_s']:,.0f} |")
    print(f"| Reacher-v5 | {r['reacher_steps_per_s']:,.0f} |")
    print(f"| pamarm physics alone (3 mj_step per env step) | {r['physics_steps_per_s']:,.0f} |")
    print(f"\nratio pamarm / Reacher-v5: {r['ratio']:.2f} (target >= 1.0); "
          f"env overhead: {100 * r['overhead']:.0f} % of its physics time (target <= 25 %)")


if __name__ == "__main__":
    main()
