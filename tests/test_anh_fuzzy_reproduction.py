"""Anh, Ahn and Nam's forward NARX11 fuzzy model on the simulated anh arm: the reproduction's validation target.

The setting of ``scripts/reproduce_seed000.py`` (the ``anh-prbs`` preset drawn from signal
seed 1, training on 40-80 s, validation on 0-40 s, population 40, 150 generations): a
real simulation and real GA runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pamarm import trace
from pamarm.identification import FuzzyNarx, fit_percent
from pamarm.simulate import simulate


@pytest.fixture(scope="module")
def anh_prbs(tmp_path_factory) -> trace.Trace:
    return trace.read(simulate(tmp_path_factory.mktemp("anh") / "anh.mcap", "anh", "anh-prbs", seed=1, quiet=True))


def _validation(data: trace.Trace, prior_samples: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Forward NARX11 of joint 1 fitted on 40-80 s: its free-run fit [%] on 0-40 s, the free run and the arm [deg]."""
    half = len(data) // 2
    u, y = data.to_array(["u1", "u2"]), data["q1"]
    model = FuzzyNarx(
        structure="narx11", population=40, generations=150, seed=1, output_unit_scale=180 / math.pi, prior_samples=prior_samples
    ).fit(u[half:], y[half:])
    run = model.simulate(u[:half], y[: model.max_lag_])
    lag = model.max_lag_
    return fit_percent(y[lag:half], run[lag:]), np.degrees(run[lag:]), np.degrees(y[lag:half])


def test_forward_narx11_of_joint_1_reaches_80_percent_in_validation(anh_prbs):
    fit, run, arm = _validation(anh_prbs, prior_samples=10.0)
    assert fit >= 80.0
    assert np.abs(run - arm).max() < 15.0  # deg: it follows the arm through every switch


def test_without_the_pull_to_the_global_model_the_free_run_sticks_at_zero(anh_prbs):
    """A rule that the training half never fires predicted 0, and a free run that entered it stayed there."""
    fit, run, arm = _validation(anh_prbs, prior_samples=0.0)
    assert fit < 80.0
    stuck = np.abs(run) < 1.0  # deg
    assert stuck.mean() > 0.1 and np.abs(arm[stuck]).mean() > 20.0  # the arm was far from 0 meanwhile
