"""Model files: JSON with a format version, settings, normalisation and parameters.

Numbers are written with ``repr`` precision, so a loaded model gives bit-identical outputs.
No pickle: a file from elsewhere can only ever become one of pamarm's model classes.
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "pamarm.model"
VERSION = 2
# Format 1 wrote wavelet networks of wavelet units only; format 2 adds wavenet's scaling
# functions. Files of format 1 still load, as the network they were fitted with.
READABLE_VERSIONS = (1, 2)


class ModelFileError(ValueError):
    """A model file is damaged, foreign, or from an unknown format version."""


def _settings(model) -> dict[str, Any]:
    """The constructor's arguments (scikit-learn style: each stored under its own name)."""
    names = inspect.signature(type(model).__init__).parameters
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(model).items() if k in names}


def save_model(model, path: str | os.PathLike, metadata: dict | None = None) -> None:
    if not hasattr(model, "theta_") and not hasattr(model, "chromosome_"):
        raise RuntimeError("cannot save an unfitted model")
    if hasattr(model, "_fitted_to_json"):
        fitted = model._fitted_to_json()
    else:
        fitted = {
            "theta": model.theta_.tolist(),
            "input_low": model.input_scaler_.low.tolist(), "input_high": model.input_scaler_.high.tolist(),
            "output_low": model.output_scaler_.low.tolist(), "output_high": model.output_scaler_.high.tolist(),
            "n_inputs": model.n_inputs_, "history": list(getattr(model, "history_", [])),
        }
        if model.nonlinearity == "wavelet":
            from pamarm.identification import networks
            fitted["wavelet_units"] = int(networks.wavelet_units(model._kind, model._n))
    document = {"format": FORMAT, "version": VERSION, "class": type(model).__name__, "settings": _settings(model),
                "fitted": fitted, "metadata": metadata or {}}
    Path(path).write_text(json.dumps(document, indent=1))


def load_model_file(path: str | os.PathLike):
    """Load a model saved by ``model.save``; raises :class:`ModelFileError` for anything else."""
    from pamarm.identification.fuzzy_narx import FuzzyNarx
    from pamarm.identification.mlp_narx import NONLINEARITIES, MlpNarx
    from pamarm.identification.narx import Normaliser, Orders

    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ModelFileError(f"{path}: not a readable JSON model file ({error})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a pamarm model file (no format {FORMAT!r})")
    version = document.get("version")
    if version not in READABLE_VERSIONS:
        raise ModelFileError(f"{path}: model format version {version!r}; this pamarm reads "
                             f"{', '.join(map(str, READABLE_VERSIONS))}")
    classes = {"MlpNarx": MlpNarx, "FuzzyNarx": FuzzyNarx}
    if document.get("class") == "FuzzyNarx":
        try:
            model = FuzzyNarx(**{k: v for k, v in document["settings"].items() if k != "ga"}, **document["settings"]["ga"])
            model._fitted_from_json(document["fitted"])
        except (KeyError, TypeError, ValueError) as error:
            raise ModelFileError(f"{path}: damaged model file ({type(error).__name__}: {error})") from None
        model.metadata = document.get("metadata", {})
        return model
    try:
        cls = classes[document["class"]]
        model = cls(**document["settings"])
        fitted = document["fitted"]
        model.theta_ = np.array(fitted["theta"], dtype=float)
        model.input_scaler_ = Normaliser(np.array(fitted["input_low"]), np.array(fitted["input_high"]))
        model.output_scaler_ = Normaliser(np.array(fitted["output_low"]), np.array(fitted["output_high"]))
        model.n_inputs_ = int(fitted["n_inputs"])
        model.history_ = [float(x) for x in fitted["history"]]
        model.orders_ = Orders.make(model.na, model.nb, model.nk, model.n_inputs_)
        model.max_lag_ = model.orders_.max_lag
        from pamarm.identification import networks
        model._kind, model._n = NONLINEARITIES[model.nonlinearity], int(model.neurons)
        if model._kind == networks.WAVELET:
            wavelets = fitted.get("wavelet_units", model._n if version == 1 else None)
            kinds = {networks.wavelet_units(kind, model._n): kind for kind in (networks.WAVELETS_ONLY, networks.WAVELET)}
            if wavelets not in kinds:
                raise ValueError(f"wavelet_units {wavelets!r} does not fit {model._n} units")
            model._kind = kinds[wavelets]
        expected = networks.n_params(model._kind, model.orders_.n_regressors, model._n)
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(f"{path}: damaged model file ({type(error).__name__}: {error})") from None
    if model.theta_.shape != (expected,) or not np.all(np.isfinite(model.theta_)):
        raise ModelFileError(f"{path}: damaged model file (parameters do not fit the settings)")
    model.metadata = document.get("metadata", {})
    return model
