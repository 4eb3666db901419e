"""Identification on traces: the adapter between ``pamarm.trace`` and ``pamarm.identification``.

Errors, RMSE, error bands and fitness are reported in display units: degrees for angles
(columns in rad), kPa for pressures (columns in Pa), the trace's unit otherwise. Seed 000's
fitness 1e4 / MSE is quoted in those units, as its paper's degrees and volts suggest.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pamarm import trace as trace_io
from pamarm.identification import FuzzyNarx, MlpNarx, error_band, fit_percent, fitness, rmse

_DISPLAY = {"rad": (180.0 / math.pi, "deg"), "rad/s": (180.0 / math.pi, "deg/s"), "Pa": (1e-3, "kPa")}


def display_scale(unit: str) -> tuple[float, str]:
    """Factor and unit that turn a trace unit into its display unit."""
    return _DISPLAY.get(unit, (1.0, unit))


@dataclasses.dataclass
class Evaluation:
    """A model's free run on one trace, and its scores (display units)."""

    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    unit: str
    fit_percent: float
    fitness: float
    rmse: float
    error_band: float

    def table_row(self) -> str:
        return (f"fit {self.fit_percent:7.2f} %   fitness {self.fitness:10.4g}   RMSE {self.rmse:.4g} {self.unit}   "
                f"error band +-{self.error_band:.4g} {self.unit}")


def columns(trace: trace_io.Trace, names: Sequence[str], what: str) -> np.ndarray:
    """The named columns of a trace as (N, len(names)); a missing name is an error that lists the columns."""
    missing = [n for n in names if n not in trace]
    if missing:
        raise ValueError(f"{trace.path.name} has no {what} column(s) {', '.join(missing)}; "
                         f"its columns: {', '.join(trace.columns)}")
    return trace.to_array(names)


def evaluate(model, trace: trace_io.Trace, inputs: Sequence[str], output: str) -> Evaluation:
    """Free-run ``model`` on ``trace`` (started from its first ``max_lag_`` outputs) and score it."""
    u = columns(trace, inputs, "input")
    y = columns(trace, [output], "output")[:, 0]
    scale, unit = display_scale(trace.units.get(output, ""))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        simulated = model.simulate(u, y[:model.max_lag_])
    for warning in caught:
        warnings.warn(f"{trace.path.name}: {warning.message}", RuntimeWarning, stacklevel=2)
    lag = model.max_lag_
    measured, predicted = y[lag:] * scale, simulated[lag:] * scale
    return Evaluation(trace.t, y * scale, simulated * scale, unit, fit_percent(measured, predicted),
                      fitness(measured, predicted), rmse(measured, predicted), error_band(measured, predicted))


MODELS = ("mlp-narx", "fuzzy-narx")


def identify(train: str | os.PathLike, inputs: Sequence[str], output: str, model: str = "mlp-narx",
             **settings):
    """Fit a model of ``output`` from ``inputs`` on the trace ``train`` (``MlpNarx`` or ``FuzzyNarx`` settings).

    A fuzzy model's fitness (1e4 / MSE) is computed in the output's display unit.
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")
    data = trace_io.read(train)
    u = columns(data, inputs, "input")
    y = columns(data, [output], "output")[:, 0]
    if model == "fuzzy-narx":
        scale, _ = display_scale(data.units.get(output, ""))
        return FuzzyNarx(output_unit_scale=scale, **settings).fit(u, y)
    return MlpNarx(**settings).fit(u, y)


def plot(evaluation: Evaluation, path: str | os.PathLike, title: str) -> Path:
    """Measured and simulated output against time, and the error, as the seeds' figures show them."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, height_ratios=(3, 1))
    top.plot(evaluation.t, evaluation.measured, color="black", lw=1.0, label="measured (simulated arm)")
    top.plot(evaluation.t, evaluation.simulated, color="tab:blue", lw=1.0,
             label=f"model free run, fit {evaluation.fit_percent:.1f} %")
    top.set_ylabel(evaluation.unit)
    top.set_title(title)
    top.legend(loc="upper right")
    bottom.plot(evaluation.t, evaluation.measured - evaluation.simulated, color="tab:red", lw=0.8)
    bottom.set_ylabel(f"error [{evaluation.unit}]")
    bottom.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_fitness(histories: dict[str, Sequence[float]], path: str | os.PathLike, title: str) -> Path:
    """Best fitness per generation of GA runs, as the seed's Figs. 11 and 13."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, history in histories.items():
        ax.plot(np.arange(1, len(history) + 1), history, lw=1.5, label=label)
    ax.set_xlabel("generation")
    ax.set_ylabel("best fitness 1e4 / MSE")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
