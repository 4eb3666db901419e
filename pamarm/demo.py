"""``pamarm demo``: the seed 001 data on the festo arm, both identification methods, plots, a recording.

Everything is recomputed on every run (nothing is reused; existing files in the output
folder are overwritten, and the run says so). Steps: generate ``seed001-train`` and
``seed001-test``; per joint, an MLP-NARX model (seed 001's best configuration for that
axis, simulation focus) and a MISO fuzzy-NARX NARX11 model (seed 000's method, population
40, 150 generations); score every model's free run on the test trace; write the traces,
model files, validation and convergence plots and a Rerun recording with the models
overlaid; print a table beside the papers' numbers.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path

from pamarm import identify, trace
from pamarm.identification import FuzzyNarx, MlpNarx
from pamarm.playback import play
from pamarm.simulate import simulate

# seed 001's best configuration per axis (Tables 2 and 3): (na = nb, neurons, nonlinearity, paper fit %)
MLP_SETTINGS = {1: (2, 1, "sigmoid", 64.78), 2: (3, 10, "sigmoid", 82.83)}
# seed 000's forward NARX11 results per joint: (fitness, validation band in deg)
FUZZY_PAPER = {1: (2350, "< 5"), 2: (12600, "< 1")}


def run_demo(out: str | Path = "pamarm-demo", quiet: bool = False, generations: int = 150) -> list[dict]:
    """Run the demo into ``out``; returns the table rows (also printed)."""
    out = Path(out)
    start = time.perf_counter()

    def say(text: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:6.1f} s] {text}", file=sys.stderr, flush=True)

    if out.exists() and any(out.iterdir()):
        say(f"{out}/ exists: every file in it is recomputed and overwritten (nothing is reused)")
    out.mkdir(parents=True, exist_ok=True)
    say("simulating seed001-train (APRBS -8..8 V, 28,000 samples at 3 ms) on the festo arm")
    train = trace.read(simulate(out / "train.mcap", "festo", "seed001-train", seed=1))
    say("simulating seed001-test (trapezoids -6..6 V, 10,000 samples)")
    test = trace.read(simulate(out / "test.mcap", "festo", "seed001-test", seed=2))
    rows, model_files = [], []
    for joint in (1, 2):
        order, neurons, nonlinearity, paper_fit = MLP_SETTINGS[joint]
        say(f"joint {joint}: MLP-NARX u{joint} -> q{joint} (na=nb={order}, nk=40, {neurons} {nonlinearity}, "
            "simulation focus)")
        mlp = MlpNarx(na=order, nb=order, nk=40, neurons=neurons, nonlinearity=nonlinearity,
                      focus="simulation").fit(train[f"u{joint}"], train[f"q{joint}"])
        path = out / f"mlp_narx_q{joint}.json"
        mlp.save(path, metadata={"inputs": [f"u{joint}"], "output": f"q{joint}", "train": "train.mcap"})
        model_files.append(path)
        rows.append(_score("MLP-NARX", joint, mlp, test, [f"u{joint}"], out, f"paper fit {paper_fit:.2f} %"))
        say(f"joint {joint}: fuzzy-NARX NARX11 u1,u2 -> q{joint} (modified GA, population 40, {generations} "
            "generations)")
        fuzzy = FuzzyNarx(structure="narx11", population=40, generations=generations, seed=joint,
                          output_unit_scale=180 / math.pi, quiet=True).fit(train.to_array(["u1", "u2"]),
                                                                          train[f"q{joint}"])
        path = out / f"fuzzy_narx_q{joint}.json"
        fuzzy.save(path, metadata={"inputs": ["u1", "u2"], "output": f"q{joint}", "train": "train.mcap"})
        model_files.append(path)
        paper_fitness, paper_band = FUZZY_PAPER[joint]
        rows.append(_score("fuzzy-NARX NARX11", joint, fuzzy, test, ["u1", "u2"], out,
                           f"paper (seed 000 arm) fitness {paper_fitness:,}, band {paper_band} deg"))
        identify.plot_fitness({f"q{joint} NARX11": fuzzy.history_}, out / f"fuzzy_narx_q{joint}_fitness.png",
                              f"fuzzy-NARX NARX11, joint {joint}: fitness convergence")
    say("writing the Rerun recording with every model overlaid")
    play(out / "test.mcap", models=model_files, save=out / "demo.rrd")
    table = format_table(rows)
    print(table)
    print(f"\nwrote traces, {len(model_files)} model files, plots and demo.rrd to {out}/ "
          f"in {time.perf_counter() - start:.0f} s (open the recording with: rerun {out / 'demo.rrd'})")
    return rows


def _score(name: str, joint: int, model, test: trace.Trace, inputs: list[str], out: Path, paper: str) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = identify.evaluate(model, test, inputs, f"q{joint}")
    slug = name.split()[0].lower().replace("-", "_")
    identify.plot(result, out / f"{slug}_q{joint}_validation.png", f"{name}, joint {joint}: test trace free run")
    return {"model": name, "joint": joint, "fit_percent": result.fit_percent, "fitness": result.fitness,
            "rmse_deg": result.rmse, "band_deg": result.error_band, "paper": paper}


def format_table(rows: list[dict]) -> str:
    lines = ["| model | joint | fit on test [%] | fitness 1e4/MSE [deg^-2] | RMSE [deg] | error band [deg] | papers |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['joint']} | {r['fit_percent']:.2f} | {r['fitness']:,.0f} | "
                     f"{r['rmse_deg']:.2f} | +-{r['band_deg']:.2f} | {r['paper']} |")
    return "\n".join(lines)
