"""``InverseFeedforward``: what Anh, Ahn and Nam identify inverse models for, an identified inverse model as feedforward.

Anh, Ahn and Nam identify inverse NARX models of their PAM arm (joint angle in, valve voltage
out) "for advanced control application"; here such a model, driven by the reference,
gives each joint's voltage, and a PID acts on what remains of the error.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pamarm.control.base import QD, Controller, PidLaw, Q, RateLimiter, rows

#: the training preset (a seed's identification experiment) of each profile
TRAINING_PRESETS = {"festo": "festo-train", "anh": "anh-prbs"}
#: MLP-NARX settings of the inverse models identified when none is given
DEFAULT_SETTINGS = {"na": 2, "nb": 2, "nk": 0, "neurons": 10, "focus": "simulation", "max_iter": 20, "seed": 0}


def profile_period(profile: str) -> float:
    """The control period [s] of ``profile``."""
    import pamarm
    from pamarm.model import model_params

    return float(model_params(pamarm.load_model(profile))["values"]["sample_period"])


def _fitted_on(model) -> tuple[list | None, str | None, float | None]:
    """Inputs, output and sample period [s] of the data ``model`` was fitted on: its ``data_``, else its file's metadata."""
    spec = getattr(model, "data_", None)
    if spec is not None:
        return list(spec.inputs), spec.output, spec.sample_period
    meta = getattr(model, "metadata", {}) or {}
    return meta.get("inputs"), meta.get("output"), meta.get("sample_period")


def check_inverse_model(model, joint: int, period: float, source: str) -> None:
    """Refuse a model that is not joint ``joint``'s inverse (``q<j>`` in, ``u<j>`` out) at ``period`` [s]."""
    inputs, output, sample_period = _fitted_on(model)
    want_in, want_out = [f"q{joint}"], f"u{joint}"
    if inputs != want_in or output != want_out:
        shown = ",".join(map(str, inputs)) if isinstance(inputs, list) else repr(inputs)
        raise ValueError(
            f"{source}: joint {joint}'s inverse model must map {want_in[0]} to {want_out} (identified "
            f"with pamarm identify TRACE --inputs {want_in[0]} --output {want_out}); this one maps "
            f"{shown} to {output!r}"
        )
    if getattr(model, "n_inputs_", 1) != 1:
        raise ValueError(f"{source}: an inverse model takes one input (the angle), this one takes {model.n_inputs_}")
    if sample_period is None:
        raise ValueError(
            f"{source}: the model file does not say its sample period (no 'data' section); "
            "identify it again with this pamarm's `pamarm identify`, which records it"
        )
    if not isinstance(sample_period, (int, float)) or not math.isclose(sample_period, period, rel_tol=1e-9):
        raise ValueError(
            f"{source}: identified at a sample period of {sample_period!r} s, but the env's profile steps every {period:g} s"
        )


def load_inverse_models(paths: Sequence[str | os.PathLike], profile: str) -> list:
    """Joint 1's and joint 2's inverse models from two model files, checked against ``profile``."""
    from pamarm.identification import load_model_file

    if len(paths) != 2:
        raise ValueError(f"give one inverse model per joint (--model Q1_TO_U1.json,Q2_TO_U2.json), got {len(paths)}")
    period = profile_period(profile)
    models = []
    for joint, path in enumerate(paths, start=1):
        model = load_model_file(path)
        check_inverse_model(model, joint, period, str(path))
        models.append(model)
    return models


def identify_inverse_models(profile: str, quiet: bool = True, samples: int | None = None, **settings: Any) -> list:
    """Identify both joints' inverse MLP-NARX models on a trace of the profile's training preset (simulated here)."""
    from pamarm import identify
    from pamarm.simulate import simulate

    if profile not in TRAINING_PRESETS:
        raise ValueError(f"no training preset for profile {profile!r}; give the inverse models with --model")
    settings = {**DEFAULT_SETTINGS, **settings}
    with tempfile.TemporaryDirectory() as folder:
        trace = Path(folder) / "train.mcap"
        simulate(trace, profile=profile, signal=TRAINING_PRESETS[profile], samples=samples, seed=0, quiet=quiet)
        models = []
        for joint in (1, 2):
            model = identify.identify(trace, [f"q{joint}"], f"u{joint}", model="mlp-narx", **settings)
            if getattr(model, "data_", None) is None:  # a pamarm whose models do not record their data
                model.metadata = {
                    "inputs": [f"q{joint}"],
                    "output": f"u{joint}",
                    "sample_period": profile_period(profile),
                    "profile": profile,
                }
            models.append(model)
    return models


def default_inverse_models(profile: str, quiet: bool = True) -> tuple[list, str]:
    """The inverse models ``pamarm evaluate`` identifies when given none, and the sentence that says so."""
    models = identify_inverse_models(profile, quiet=quiet)
    note = (
        f"no --model given: identified both inverse models (MLP-NARX q -> u, {DEFAULT_SETTINGS}) on the "
        f"{TRAINING_PRESETS[profile]} preset's trace of the {profile} arm"
    )
    return models, note


class InverseFeedforward(Controller):
    """``u = u_ff + kp e + ki integral(e) - kd qd`` per joint, with ``u_ff`` an inverse model's free run on the reference.

    At reset the controller takes the episode's reference (``info["reference"]``), rate-limits
    it as :class:`~pamarm.control.Pid` does, and free-runs each joint's inverse model (joint
    angle in, voltage out; MLP-NARX or fuzzy-NARX from ``pamarm identify TRACE --inputs q1
    --output u1``) on it, ``lead`` [s] ahead, since the arm answers a voltage after the valves'
    lag and delay; its output's distance from the range's centre is multiplied by ``scale``
    (an inverse fitted by least squares on an arm with hysteresis and stiction
    underestimates the voltage a motion needs: the angle is the noisy regressor). The model
    thus supplies the voltage the reference needs, and the PID only corrects what the model
    gets wrong. Gains: ``pamarm.control.gains``; ``models``: the two
    inverse models (``load_inverse_models``), checked against the env's profile.
    """

    name = "inverse-feedforward"

    def __init__(self, plant, gains: Mapping[str, Any]):
        gains = dict(gains)
        models = gains.pop("models", None)
        super().__init__(plant, gains)
        if models is None or len(models) != 2:
            raise ValueError("inverse-feedforward needs models=[joint 1's, joint 2's inverse model]")
        for joint, model in enumerate(models, start=1):
            check_inverse_model(model, joint, plant.period, f"the inverse model of joint {joint}")
        self.models = list(models)
        self.lead_steps = round(float(self.gains["lead"]) / plant.period)
        self.scale = float(self.gains["scale"])
        self.limiter = RateLimiter(self.gains["rate"], plant.period)
        self.law = PidLaw(self.gains["kp"], self.gains["ki"], self.gains["kd"], plant.period, plant.low, plant.high)
        self.reference = self.feedforward = np.zeros((1, 1, 2))
        self.step = 0

    @classmethod
    def for_env(cls, env, models=None, **gains: Any) -> InverseFeedforward:
        from pamarm.control.base import gains_for
        from pamarm.control.plant import Plant

        plant = Plant.of(env)
        return cls(plant, {**gains_for(cls.name, plant.profile, gains), "models": models})

    def feedforward_of(self, reference: np.ndarray) -> np.ndarray:
        """Each joint's inverse-model voltage [V] along ``reference`` (arms, steps, 2) [rad], ``lead`` ahead."""
        ahead = np.concatenate([reference[:, self.lead_steps :], np.repeat(reference[:, -1:], self.lead_steps, axis=1)], axis=1)
        out = np.empty_like(reference)
        for j, model in enumerate(self.models):
            y_init = np.full(model.max_lag_, self.plant.mid[j])
            for arm in range(len(reference)):
                out[arm, :, j] = model.simulate(ahead[arm, :, j : j + 1], y_init)
        out = self.plant.mid + self.scale * (out - self.plant.mid)
        if not np.isfinite(out).all():
            raise ValueError(
                "an inverse model's free run on the reference diverged (NaN); the model does not fit this arm or this reference"
            )
        return np.clip(out, self.plant.low, self.plant.high)

    def reset(self, observation: np.ndarray, info: Mapping[str, Any] | None = None) -> None:
        obs, _ = rows(observation)
        if not info or "reference" not in info:
            raise ValueError("inverse-feedforward needs the episode's reference: pass reset's info (info['reference'])")
        reference = np.asarray(info["reference"], dtype=np.float64)
        if reference.ndim == 2:
            reference = reference[None]
        if reference.shape[0] != len(obs) or reference.shape[2] != 2:
            raise ValueError(f"info['reference'] must be (arms, steps + 1, 2) for {len(obs)} arms, got {reference.shape}")
        self.reference = self.limiter.run(reference, obs[:, Q])
        self.feedforward = self.feedforward_of(self.reference)
        self.law.reset(len(obs))
        self.step = 0

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        obs, single = rows(observation)
        k = min(self.step, self.reference.shape[1] - 1)
        self.step += 1
        u = self.law(self.reference[:, k] - obs[:, Q], obs[:, QD], self.feedforward[:, k])
        action = self.plant.to_action(u)
        return action[0] if single else action
