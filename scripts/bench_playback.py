"""Benchmark: a long trace to a Rerun recording (.rrd), headless.

    python scripts/bench_playback.py [--samples 1000000]

Target (issue 7): 1,000,000 samples in at most 20 s. The trace is generated first (not
timed); the time covers reading it, rebuilding the arm, and logging geometry, 2 body
poses, 4 muscles and 12 signals per sample with ``send_columns``, to the finished file.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pamarm.benchmarks import machine
from pamarm.playback import play
from pamarm.simulate import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1_000_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = simulate(Path(tmp) / "long.mcap", "festo", "aprbs", samples=args.samples, seed=1)
        start = time.perf_counter()
        out = play(path, save=Path(tmp) / "long.rrd")
        seconds = time.perf_counter() - start
        size = os.path.getsize(out) / 1e6
    print(f"machine: {machine()}")
    print("| measure | value | target |")
    print("|---|---:|---:|")
    print(f"| {args.samples:,}-sample trace to .rrd | {seconds:.2f} s ({size:.0f} MB) | <= 20 s |")


if __name__ == "__main__":
    main()
