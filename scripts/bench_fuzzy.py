"""Benchmark: the fuzzy-NARX GA's cost, compiled against a straightforward numpy evaluation.

    python scripts/bench_fuzzy.py [--quick]

Data: 28,000 samples of the anh arm under the seed000 PRBS (280 s at 10 ms), forward
NARX11 model of joint 1 (inputs u1, u2). Measures a whole 40 x 150 GA run (target: at
most 10 s) and the time per chromosome evaluation of the compiled, rule-sparse, parallel
fitness against the dense numpy reference (``numpy_population_mse``), side by side.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from pamarm import trace
from pamarm.benchmarks import machine
from pamarm.identification import FuzzyNarx
from pamarm.identification.fuzzy_narx import numpy_population_mse
from pamarm.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short data and GA (a smoke run)")
    args = parser.parse_args()
    samples, generations, reference_chromosomes = (2000, 5, 1) if args.quick else (28_000, 150, 2)
    with tempfile.TemporaryDirectory() as tmp:
        data = trace.read(simulate(Path(tmp) / "anh.mcap", "anh", "seed000", samples=samples, seed=1))
    u, y = data.to_array(["u1", "u2"]), data["q1"]
    FuzzyNarx(population=4, generations=1).fit(u[:500], y[:500])  # compile (or load the cache) before timing
    start = time.perf_counter()
    model = FuzzyNarx(structure="narx11", population=40, generations=generations,
                      output_unit_scale=180 / math.pi).fit(u, y)
    ga_seconds = time.perf_counter() - start
    yn, ext = model.output_scaler_.forward(y), model._external(u)
    chromosomes = np.random.default_rng(0).integers(0, 2, size=(40, sum(model._fields)), dtype=np.uint8)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        compiled = model._population_mse(yn, ext, chromosomes)
        best = min(best, time.perf_counter() - t0)
    per_compiled = best / len(chromosomes)
    t0 = time.perf_counter()
    reference = numpy_population_mse(model, yn, ext, chromosomes[:reference_chromosomes])
    per_numpy = (time.perf_counter() - t0) / reference_chromosomes
    agree = np.allclose(compiled[:reference_chromosomes], reference, rtol=1e-8)
    print(f"machine: {machine()}")
    print(f"data: {samples:,} samples, forward NARX11 of q1 from u1, u2")
    print("| measure | value | target |")
    print("|---|---:|---:|")
    print(f"| GA run, population 40 x {len(model.history_)} generations | {ga_seconds:.2f} s | <= 10 s |")
    print(f"| one chromosome, compiled (parallel over the population, 2 cores) | {1e3 * per_compiled:.2f} ms | |")
    print(f"| one chromosome, numpy reference | {1e3 * per_numpy:.0f} ms | |")
    print(f"| ratio numpy / compiled | {per_numpy / per_compiled:.0f}x | |")
    print(f"| compiled and numpy fitness agree | {agree} | |")


if __name__ == "__main__":
    main()
