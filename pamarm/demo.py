"""``pamarm demo``: each paper's experiment on its own arm, with linear baselines and a structure search.

Everything is recomputed on every run (nothing is reused; existing files in the output
folder are overwritten, and the run says so). Two parts, each method where it was made
to work:

- **'NARX-NN model of 2-DOF robot arm dynamics driven by fluidic muscles' (MLP-NARX)** on the festo arm, 3 ms:
  per joint, u_j -> q_j, trained on ``festo-train`` and scored by the free-run fit [%]
  on ``festo-test``, the paper's Eq. 4 and split. Rows: the paper's best MLP-NARX
  configuration for the axis (nk = 40), the winner of a structure search (ranked on a
  third trace, ``festo-test`` with another seed, never on the test trace), and the
  linear ARX (least squares) and output-error baselines, whose orders a search of their own chose.
- **Anh, Ahn and Nam (MISO fuzzy-NARX tuned by a modified GA)** on the anh arm, 10 ms: per
  joint, (u1, u2) -> q_j on the ``anh-prbs`` trace, trained on 40-80 s and validated on
  0-40 s (the paper's split). Rows: fuzzy NARX11 and UUdot (forward models), and the
  same linear baselines. Scores: the training fitness 1e4 / MSE [deg^-2] of the free run
  on 40-80 s and the error band max |e| [deg] on 0-40 s, the paper's two numbers, and the
  validation fit [%].

The measured channels carry sensor noise (angles and pressures, :data:`NOISE`), added
to the simulated traces with a printed seed. Every row is printed beside its paper's
number in the same metric on the same split ("-" where the paper gives none), with the
seeds that reproduce it. Outputs: traces, model files (which know their data),
validation and residual plots, GA convergence plots, and one Rerun recording per arm.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from pamarm import identify, trace
from pamarm.identification import Arx, FuzzyNarx, MlpNarx, OutputError, Preparation, parse_grid, search
from pamarm.identification.residuals import residual_analysis
from pamarm.playback import play
from pamarm.simulate import simulate

DEG = 180.0 / math.pi
#: Sensor noise [choice]: joint angles 0.1 deg (an encoder-class sensor), each muscle pressure
#: 2 kPa (the gymnasium env's default ``pressure_noise``); dp is recomputed from the noisy pressures.
NOISE = {"angle_deg": 0.1, "pressure_kpa": 2.0}
#: Signal seeds of the traces (``pamarm simulate --preset NAME --seed SEED``) and the noise seed.
SEEDS = {"festo-train": 1, "festo-test": 2, "seed001-validation": 3, "anh-prbs": 0, "noise": 7}
# 'NARX-NN model of 2-DOF robot arm dynamics driven by fluidic muscles', Tables 2 and 3:
# the best configuration per axis and its fit [%] on their validation data
MLP_PAPER = {
    1: {"na": 2, "neurons": 1, "nonlinearity": "sigmoid", "fit": 64.78},
    2: {"na": 3, "neurons": 10, "nonlinearity": "sigmoid", "fit": 82.83},
}
# Anh, Ahn and Nam, forward models per joint: training fitness 1e4/MSE [deg^-2] and validation error band [deg]
FUZZY_PAPER = {"narx11": {1: (2350, "< 5"), 2: (12600, "< 1")}, "uudot": {1: (1050, "> 10"), 2: (1250, "> 10")}}
MLP_GRID = "na=nb=2:4,nk=20,40,neurons=1,10,nonlinearity=sigmoid,wavelet"
LINEAR_GRID = "na=nb=1:5,nk=0:60:5"
ANH_LINEAR_GRID = "na=nb=1:4,nk=0:20:2"


def add_sensor_noise(
    source: Path, target: Path, seed: int, angle_deg: float = NOISE["angle_deg"], pressure_kpa: float = NOISE["pressure_kpa"]
) -> Path:
    """Write ``target``: the trace ``source`` with Gaussian noise on its angles and pressures.

    Angles ``q*`` get ``angle_deg`` degrees (standard deviation), pressures ``p*`` get
    ``pressure_kpa`` kPa each, and ``dp*`` are recomputed from the noisy pressures; the
    other columns and the MJCF are kept, and the metadata records the noise and its seed.
    """
    data = trace.read(source)
    rng = np.random.default_rng([seed, 7])
    values = {name: data[name].copy() for name in data.columns}
    for name in data.columns:
        if name.startswith("q") and not name.startswith("qd"):
            values[name] += rng.normal(0.0, angle_deg / DEG, len(data))
        elif name.startswith("p"):
            values[name] += rng.normal(0.0, pressure_kpa * 1e3, len(data))
    for joint in (1, 2):
        if f"dp{joint}" in values and f"p{joint}a" in values:
            values[f"dp{joint}"] = values[f"p{joint}a"] - values[f"p{joint}b"]
    meta = {k: v for k, v in data.meta.items() if k not in ("sample_period", "columns", "units", "meta_sha256", "model_sha256")}
    meta["sensor_noise"] = {"angle_deg": angle_deg, "pressure_kpa": pressure_kpa, "seed": seed, "clean_trace": source.name}
    return trace.write(target, values, data.sample_period, meta, data.model_xml)


def run_demo(
    out: str | Path = "pamarm-demo", quiet: bool = False, generations: int = 150, workers: int | None = None
) -> list[dict]:
    """Run the demo into ``out``; returns the table rows (also printed)."""
    out = Path(out)
    start = time.perf_counter()

    def say(text: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:6.1f} s] {text}", file=sys.stderr, flush=True)

    if out.exists() and any(out.iterdir()):
        say(f"{out}/ exists: every file in it is recomputed and overwritten (nothing is reused)")
    out.mkdir(parents=True, exist_ok=True)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # as the search's workers: BLAS threads on 2 busy cores cost several times the time
        rows = _festo(out, say, workers) + _anh(out, say, generations, workers)
    print(_seeds_text())
    print(format_table(rows))
    print(
        f"\nwrote traces, model files, plots and two recordings to {out}/ in {time.perf_counter() - start:.0f} s "
        f"(open them with: rerun {out / 'festo.rrd'} {out / 'anh.rrd'})"
    )
    return rows


def _traces(out: Path, say, profile: str, presets: list[tuple[str, str, str]]) -> dict[str, trace.Trace]:
    """Simulate each (name, preset, seed key) and add the sensor noise; the noisy traces by name."""
    traces = {}
    for name, preset, key in presets:
        say(f"simulating {preset} (seed {SEEDS[key]}) on the {profile} arm, with sensor noise (seed {SEEDS['noise']})")
        clean = simulate(out / f"{name}-clean.mcap", profile, preset, seed=SEEDS[key], overwrite=True)
        traces[name] = trace.read(add_sensor_noise(clean, out / f"{name}.mcap", SEEDS["noise"] + SEEDS[key]))
    return traces


def _festo(out: Path, say, workers: int | None) -> list[dict]:
    data = _traces(
        out,
        say,
        "festo",
        [
            ("festo-train", "festo-train", "festo-train"),
            ("festo-test", "festo-test", "festo-test"),
            ("festo-validation", "festo-test", "seed001-validation"),
        ],
    )
    rows, files = [], []
    for joint in (1, 2):
        inputs, output = [f"u{joint}"], f"q{joint}"
        train, test, val = (identify.load(data[k], inputs, output) for k in ("festo-train", "festo-test", "festo-validation"))
        paper = MLP_PAPER[joint]
        models = []
        say(
            f"joint {joint}: MLP-NARX, the paper's best configuration (na=nb={paper['na']}, nk=40, "
            f"{paper['neurons']} {paper['nonlinearity']}, simulation focus)"
        )
        mlp = MlpNarx(
            na=paper["na"],
            nb=paper["na"],
            nk=40,
            neurons=paper["neurons"],
            nonlinearity=paper["nonlinearity"],
            focus="simulation",
            seed=0,
        ).fit(train.u, train.y)
        models.append(("MLP-NARX, paper's configuration", "mlp_narx", mlp, "no search"))
        for label, slug, estimator, grid in (
            ("MLP-NARX, structure search winner", "mlp_narx_search", MlpNarx(focus="simulation", seed=0), MLP_GRID),
            ("ARX (least squares)", "arx", Arx(), LINEAR_GRID),
        ):
            say(f"joint {joint}: {label}: searching {grid} (ranked on festo-validation)")
            found = search(estimator, parse_grid(grid), (train.u, train.y), (val.u, val.y), workers=workers)
            models.append((label, slug, found.best_estimator_, f"{len(found.table_)} candidates"))
        arx = models[-1][2]
        say(f"joint {joint}: output error at the ARX winner's orders")
        oe = OutputError(na=arx.na, nb=arx.nb, nk=arx.nk).fit(train.u, train.y)
        models.append(("OE (output error)", "oe", oe, "ARX's orders"))
        for label, slug, model, how in models:
            model.data_ = train.spec([(val, "validate")])
            path = out / f"festo_{slug}_q{joint}.json"
            evaluation = _quietly(identify.evaluate, model, test.trace, inputs, output)
            model.save(path, metadata={"inputs": inputs, "output": output, "test_fit_percent": evaluation.fit_percent})
            files.append(path)
            _plots(out / f"festo_{slug}_q{joint}", model, evaluation, f"{label}, joint {joint}, test trace")
            paper_fit = paper["fit"] if slug.startswith("mlp") else None
            rows.append(
                {
                    "arm": "festo (NARX-NN, fluidic muscles)",
                    "joint": joint,
                    "model": label,
                    "structure": _structure(model),
                    "seed": getattr(model, "seed", None) if slug.startswith("mlp") else None,
                    "how": how,
                    "fit_percent": evaluation.fit_percent,
                    "paper_fit": paper_fit,
                    "band_deg": evaluation.error_band,
                    "paper_band": None,
                    "fitness": None,
                    "paper_fitness": None,
                    "split": "train on festo-train, test on festo-test",
                }
            )
    say("writing festo.rrd: the test trace with every festo model overlaid")
    play(data["festo-test"].path, models=files, save=out / "festo.rrd")
    return rows


def _anh(out: Path, say, generations: int, workers: int | None) -> list[dict]:
    data = _traces(out, say, "anh", [("anh", "anh-prbs", "anh-prbs")])["anh"]
    inputs = ["u1", "u2"]
    rows, files = [], []
    training, validation = Preparation(time_range=(40.0, 80.0)), (0.0, 40.0)
    for joint in (1, 2):
        output = f"q{joint}"
        train = identify.load(data, inputs, output, training)
        models = []
        for structure in ("narx11", "uudot"):
            say(
                f"joint {joint}: fuzzy-NARX {structure.upper()} u1,u2 -> q{joint} (modified GA, population 40, "
                f"{generations} generations, seed {joint})"
            )
            fuzzy = FuzzyNarx(structure=structure, population=40, generations=generations, seed=joint, output_unit_scale=DEG).fit(
                train.u, train.y
            )
            models.append((f"fuzzy-NARX {structure.upper()}", f"fuzzy_{structure}", fuzzy, "no search"))
            label = f"q{joint} {structure}"
            say(f"joint {joint}: fuzzy-NARX {structure.upper()}: {fuzzy.stop_reason()}")
            identify.plot_fitness(
                {label: fuzzy.history_},
                out / f"anh_fuzzy_{structure}_q{joint}_fitness.png",
                f"fuzzy-NARX {structure.upper()}, joint {joint}: fitness convergence",
                {label: fuzzy},
            )
        say(f"joint {joint}: ARX (least squares): searching {ANH_LINEAR_GRID} by AIC on the training half")
        found = search(Arx(), parse_grid(ANH_LINEAR_GRID), (train.u, train.y), workers=workers)
        arx = found.best_estimator_
        models.append(("ARX (least squares)", "arx", arx, f"{len(found.table_)} candidates, AIC"))
        oe = OutputError(na=arx.na, nb=arx.nb, nk=arx.nk).fit(train.u, train.y)
        models.append(("OE (output error)", "oe", oe, "ARX's orders"))
        for label, slug, model, how in models:
            model.data_ = train.spec()
            trained = _quietly(identify.evaluate, model, data, inputs, output, time_range=training.time_range)
            evaluation = _quietly(identify.evaluate, model, data, inputs, output, time_range=validation)
            path = out / f"anh_{slug}_q{joint}.json"
            model.save(
                path,
                metadata={
                    "inputs": inputs,
                    "output": output,
                    "train_fitness": trained.fitness,
                    "validation_fit_percent": evaluation.fit_percent,
                    "validation": "0-40 s",
                },
            )
            files.append(path)
            _plots(out / f"anh_{slug}_q{joint}", model, evaluation, f"{label}, joint {joint}, validation 0-40 s")
            paper = FUZZY_PAPER.get(slug.removeprefix("fuzzy_"), {}).get(joint)
            rows.append(
                {
                    "arm": "anh (Anh, Ahn and Nam)",
                    "joint": joint,
                    "model": label,
                    "structure": _structure(model),
                    "seed": getattr(model, "seed", None) if slug.startswith("fuzzy") else None,
                    "how": how,
                    "fit_percent": evaluation.fit_percent,
                    "paper_fit": None,
                    "band_deg": evaluation.error_band,
                    "paper_band": paper[1] if paper else None,
                    "fitness": trained.fitness,
                    "paper_fitness": paper[0] if paper else None,
                    "split": "train on anh-prbs 40-80 s, validate on 0-40 s",
                }
            )
    say("writing anh.rrd: the anh-prbs trace with every anh model overlaid")
    play(data.path, models=files, save=out / "anh.rrd")
    return rows


def _quietly(function, *args, **kwargs):
    """``function``'s result without its divergence warnings: a diverged free run shows in the table."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return function(*args, **kwargs)


def _plots(stem: Path, model, evaluation: identify.Evaluation, title: str) -> None:
    identify.plot(evaluation, stem.with_name(stem.name + "_validation.png"), title)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            residuals = residual_analysis(model, evaluation.data.u, evaluation.data.y)
        except ValueError:
            return  # a diverged prediction has no residuals to analyse; its fit says so
    identify.plot_residuals(
        residuals, stem.with_name(stem.name + "_resid.png"), f"residuals: {title}", list(evaluation.data.inputs)
    )


def _structure(model) -> str:
    if isinstance(model, FuzzyNarx):
        return f"MFs {model.counts_.tolist()}"
    text = f"na={model.na} nb={model.nb} nk={model.nk}"
    if type(model) is MlpNarx:
        text += f", {model.neurons} {model.nonlinearity}"
    return text


def _seeds_text() -> str:
    return (
        "\ndata: festo traces from `pamarm simulate --profile festo --preset festo-train --seed 1`, "
        "`--preset festo-test --seed 2` (test) and `--seed 3` (the search's validation); anh from "
        "`pamarm simulate --profile anh --preset anh-prbs --seed 0`; sensor noise (angles "
        f"{NOISE['angle_deg']} deg, pressures {NOISE['pressure_kpa']} kPa) with seed {SEEDS['noise']} + the "
        "trace's seed (pamarm.demo.add_sensor_noise). MLP-NARX weights: seed column; GA: seed column.\n"
    )


def _number(value, digits: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    return f"{value:{digits}}" if math.isfinite(value) else ("diverged" if value < 0 else "inf")


def format_table(rows: list[dict]) -> str:
    """The demo's table: each of our numbers beside its paper's, in the same metric ("-": the paper has none)."""
    lines = [
        "| arm (paper) | joint | model | structure | seed | fit [%] | paper's fit [%] | training fitness "
        "[deg^-2] | paper's fitness | error band [deg] | paper's band [deg] | split |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        band = f"+-{r['band_deg']:.2f}" if math.isfinite(r["band_deg"]) else "inf"
        lines.append(
            f"| {r['arm']} | {r['joint']} | {r['model']} | {r['structure']} ({r['how']}) | "
            f"{_number(r['seed'], 'd')} | {_number(r['fit_percent'])} | {_number(r['paper_fit'])} | "
            f"{_number(r['fitness'], ',.0f')} | {_number(r['paper_fitness'], ',d')} | {band} | "
            f"{_number(r['paper_band'])} | {r['split']} |"
        )
    return "\n".join(lines)
