"""Benchmark: the fuzzy-NARX GA's cost, compiled against a straightforward numpy evaluation.

    python scripts/bench_fuzzy.py [--quick]

Data: 28,000 samples of the anh arm under the seed000 PRBS (280 s at 10 ms), forward
NARX11 model of joint 1 (inputs u1, u2). Measures a whole 40 x 150 GA run (target: at
most 10 s) and the time per chromosome evaluation of the compiled, rule-sparse, parallel
fitness against the dense numpy reference (``numpy_population_mse``), side by side.
"""

from __future__ import annotations

import argparse

from pamarm.benchmarks import fuzzy_benchmark, machine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short data and GA (a smoke run)")
    args = parser.parse_args()
    r = fuzzy_benchmark(2000, 5, 1) if args.quick else fuzzy_benchmark()
    print(f"machine: {machine()}")
    print(f"data: {r['samples']:,} samples, forward NARX11 of q1 from u1, u2")
    print("| measure | value | target |")
    print("|---|---:|---:|")
    print(f"| GA run, population 40 x {r['generations_run']} generations | {r['ga_seconds']:.2f} s | <= 10 s |")
    print(f"| one chromosome, compiled (parallel over the population, 2 cores) | {r['compiled_ms']:.2f} ms | |")
    print(f"| one chromosome, numpy reference | {r['numpy_ms']:.0f} ms | |")
    print(f"| ratio numpy / compiled | {r['ratio']:.0f}x | |")
    print(f"| compiled and numpy fitness agree | {r['agree']} | |")


if __name__ == "__main__":
    main()
