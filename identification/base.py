"""What every pamarm NARX estimator shares: fitted checks, argument checks, scoring, saving."""

from __future__ import annotations

import warnings

import numpy as np

from pamarm.identification.metrics import fit_percent
from pamarm.identification.narx import as_inputs, as_output


class NarxEstimator:
    """Base of ``MlpNarx`` and ``FuzzyNarx`` (scikit-learn habits: settings in the constructor,
    ``fit`` returns self, fitted attributes end in ``_``)."""

    _fitted_attribute = "theta_"

    def _check_fitted(self, u) -> np.ndarray:
        if not hasattr(self, self._fitted_attribute):
            raise RuntimeError(f"this {type(self).__name__} is not fitted yet: call fit(u, y) first")
        u = as_inputs(u)
        if u.shape[1] != self.n_inputs_:
            raise ValueError(f"u has {u.shape[1]} input(s); the model was fitted with {self.n_inputs_}")
        return u

    def _check_prediction(self, u, y, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        u = self._check_fitted(u)
        y = as_output(y)
        if len(y) != len(u):
            raise ValueError(f"u and y must have the same length, got {len(u)} and {len(y)}")
        if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a whole number >= 1, got {horizon!r}")
        return u, y

    def _check_y_init(self, y_init, u: np.ndarray) -> np.ndarray:
        y_init = np.asarray(y_init, dtype=float).reshape(-1)
        if y_init.size < self.max_lag_:
            raise ValueError(f"y_init needs at least max_lag_ = {self.max_lag_} samples, got {y_init.size}")
        if len(u) < self.max_lag_:
            raise ValueError(f"u needs at least max_lag_ = {self.max_lag_} samples, got {len(u)}")
        return y_init

    def _finish_free_run(self, out: np.ndarray, diverged: int, y_init: np.ndarray) -> np.ndarray:
        """Normalised free-run output to the output's unit, the first ``max_lag_`` set to ``y_init``;
        a divergence is reported with a ``RuntimeWarning`` (its outputs are NaN)."""
        if diverged >= 0:
            warnings.warn(f"the free run diverged at sample {diverged}; outputs from there on are NaN",
                          RuntimeWarning, stacklevel=3)
        result = self.output_scaler_.inverse(out)
        result[:self.max_lag_] = y_init[:self.max_lag_]
        return result

    def score(self, u, y) -> float:
        """Free-run fit [%] on (u, y), started from y's first ``max_lag_`` samples (-inf if it diverges)."""
        y = as_output(y)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return fit_percent(y[self.max_lag_:], self.simulate(u, y[:self.max_lag_])[self.max_lag_:])

    def save(self, path, metadata: dict | None = None) -> None:
        """Write the model as JSON (settings, normalisation, parameters, metadata); never pickle."""
        from pamarm.identification.model_file import save_model

        save_model(self, path, metadata)
