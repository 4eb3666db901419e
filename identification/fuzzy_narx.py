"""MISO NARX fuzzy models tuned by the modified genetic algorithm (Anh, Ahn and Nam).

Structures (every joint's model sees every input, MISO):

- ``uudot``: premise and (zero-order) consequents on u_c(k - nk) and du_c(k - nk) for every
  input c, du the backward difference: a static map, as the paper's UUdot model;
- ``narx11``: premise y(k-1), u_c(k-nk); first-order local ARX consequents in the same
  regressors (Eq. 3/5 of the seed);
- ``narx22``: the same premise (the scheduling vector, a subset of the regressors as Eq. 4
  allows); consequents in y(k-1), y(k-2), u_c(k-nk), u_c(k-nk-1).

Consequents: ``"wls"`` (first-order; given the GA's antecedents, each rule's local ARX
parameters are the weighted least-squares fit, the Takagi-Sugeno local learning the paper
leaves open, pulled towards the global least-squares fit with the weight of
``prior_samples`` samples so that a rule the data fire little or never still follows the
data) or ``"ga"`` (zero-order: each rule's constant is its seed point's output
value, all tuned by the GA). ``uudot`` is always zero-order.

Encoding (binary, after the seed's Table 1, where it is garbled with these choices): per
premise variable the number of MFs (1 bit: 3 or 5; uudot: 2 bits: 3, 5, 7, 9), the spacing
magnitude (7 bits in [0.1, 1]) and its sign bit (p or 1/p, so p spans [0.1, 10]), and the
input scaling (10 bits, log-spaced in [0.25, 4]: the data are normalised to [-1, 1] first,
so the paper's [0, 100] volts-scale gain becomes a gain around 1); for zero-order models
also the output MF count (2 bits: 3-9), output spacing (7 + 1 bits), output scaling
(10 bits in [0, 2]), rule-base angle (10 bits over [0, 2 pi), steps of pi/512) and
rule-base spacing (7 + 1 bits). Fitness: 1e4 / MSE of the free run (Eq. 8), in
``output_unit_scale`` units (degrees for angles through the trace adapter).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pamarm.identification import fuzzy_kernels as fk
from pamarm.identification import mga
from pamarm.identification.base import NarxEstimator
from pamarm.identification.narx import Normaliser, as_inputs, as_output
from pamarm.identification.progress import ProgressBar

STRUCTURES = ("uudot", "narx11", "narx22")
CONSEQUENTS = ("wls", "ga")
STOPS = ("termination rule", "generation limit")  # why the GA stopped (mga.GaRun.stop)
LIMIT = 1e3
_MAG_BITS, _GAIN_BITS, _SCALE_BITS, _ANGLE_BITS = 7, 10, 10, 10


def _bits_to_int(bits: np.ndarray) -> int:
    return int(np.dot(bits, 1 << np.arange(len(bits))[::-1]))


def _spacing(bits: np.ndarray) -> float:
    magnitude = 0.1 + 0.9 * _bits_to_int(bits[:_MAG_BITS]) / (2**_MAG_BITS - 1)
    return magnitude if bits[_MAG_BITS] == 0 else 1.0 / magnitude


def centres(count: int, power: float) -> np.ndarray:
    """MF apexes: even positions raised to ``power``, sign kept (5 sets, p = 2: 0.5 -> 0.25)."""
    even = np.linspace(-1.0, 1.0, count)
    return np.sign(even) * np.abs(even) ** power


#: The largest ``prior_samples``: far beyond it every rule is the global model already.
MAX_PRIOR_SAMPLES = 1e9


class FuzzyNarx(NarxEstimator):
    """MISO NARX fuzzy model identified by the modified GA.

    Args:
        structure: "uudot", "narx11" or "narx22".
        consequents: "wls" (first-order, least squares) or "ga" (zero-order, pure GA).
        nk: input delay in samples.
        population, generations, seed: the GA's N, generation limit and seed.
        parents, survivors, extinction_after, stop_after, keep_share, crossover_rate,
            mutation_rate, g_bits, scaling: the GA's D, rho, L_e, L_t, q, p_c, p_m, G and
            fitness scaling (see :class:`pamarm.identification.mga.GaSettings`; None: its default).
        output_unit_scale: factor from y's unit to the unit of the fitness (e.g. 180/pi).
        ridge: relative ridge (> 0) of the per-rule and the global least squares.
        prior_samples: weight, in samples, of the global model (the least squares over all
            the data) in each rule's least squares (first-order consequents): a rule the
            training data fire little leans on it, and a rule they never fire takes it. 0:
            each rule on its own data alone, and a rule with no data predicts 0, a state
            that a free run can fall into and stay in. At most ``MAX_PRIOR_SAMPLES``.
        quiet: no progress bar, and no line saying why the GA stopped.

    Fitted attributes: ``chromosome_``, ``history_`` (best fitness per generation, never
    falling), ``fitness_``, ``stop_`` (``"termination rule"`` or ``"generation limit"``),
    ``extinctions_`` (the generations after which the population was renewed;
    :meth:`stop_reason` says it in a sentence), ``max_lag_``, ``n_inputs_``, ``theta_`` (per-rule consequents),
    ``input_scaler_``, ``output_scaler_``, ``derivative_scaler_``, ``counts_``,
    ``centres_`` and ``gains_`` (the MFs).
    """

    _fitted_attribute = "chromosome_"

    def __init__(
        self,
        structure: str = "narx11",
        consequents: str = "wls",
        nk: int = 1,
        population: int = 40,
        generations: int = 150,
        seed: int = 0,
        parents: int | None = None,
        survivors: int | None = None,
        extinction_after: int = 15,
        stop_after: int = 50,
        keep_share: float = 0.2,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.02,
        g_bits: int = 8,
        scaling: float = 2.0,
        output_unit_scale: float = 1.0,
        ridge: float = 1e-6,
        prior_samples: float = 10.0,
        quiet: bool = True,
    ):
        self.structure, self.consequents, self.nk = structure, consequents, nk
        self.population, self.generations, self.seed = population, generations, seed
        self.parents, self.survivors, self.extinction_after, self.stop_after = parents, survivors, extinction_after, stop_after
        self.keep_share, self.crossover_rate, self.mutation_rate = keep_share, crossover_rate, mutation_rate
        self.g_bits, self.scaling = g_bits, scaling
        self.output_unit_scale, self.ridge, self.prior_samples, self.quiet = output_unit_scale, ridge, prior_samples, quiet

    def ga_settings(self) -> mga.GaSettings:
        """The modified GA's settings of this model, checked."""
        settings = mga.GaSettings(**{f.name: getattr(self, f.name) for f in dataclasses.fields(mga.GaSettings)})
        settings.validate()
        return settings

    # --- structure ----------------------------------------------------------------------------
    def _layout(self, n_inputs: int) -> None:
        if self.structure not in STRUCTURES:
            raise ValueError(f"structure must be one of {', '.join(STRUCTURES)}, got {self.structure!r}")
        if self.consequents not in CONSEQUENTS:
            raise ValueError(f"consequents must be one of {', '.join(CONSEQUENTS)}, got {self.consequents!r}")
        if isinstance(self.nk, bool) or int(self.nk) != self.nk or self.nk < 0:
            raise ValueError(f"nk must be a whole number >= 0, got {self.nk!r}")
        nk, m = int(self.nk), n_inputs
        if self.structure == "uudot":
            premise = [(fk.EXTERNAL, c, nk) for c in range(m)] + [(fk.EXTERNAL, m + c, nk) for c in range(m)]
            regress = premise
            self._mode = fk.GA
        else:
            premise = [(fk.OUTPUT, 0, 1)] + [(fk.EXTERNAL, c, nk) for c in range(m)]
            regress = (
                premise
                if self.structure == "narx11"
                else ([(fk.OUTPUT, 0, 1), (fk.OUTPUT, 0, 2)] + [(fk.EXTERNAL, c, nk + j) for c in range(m) for j in (0, 1)])
            )
            self._mode = fk.WLS if self.consequents == "wls" else fk.GA
        self._premise = np.array(premise, dtype=np.int64)
        self._regress = np.array(regress, dtype=np.int64)
        self.max_lag_ = max(int(self._premise[:, 2].max()), int(self._regress[:, 2].max()), 1)
        nv = len(premise)
        mf_bits = 2 if self.structure == "uudot" else 1
        self._fields = [mf_bits, _MAG_BITS + 1, _GAIN_BITS] * nv
        if self._mode == fk.GA:
            self._fields += [2, _MAG_BITS + 1, _SCALE_BITS, _ANGLE_BITS, _MAG_BITS + 1]

    def check_settings(self, n_inputs: int) -> None:
        """Raise a ValueError naming the first invalid setting for ``n_inputs`` inputs (fit calls it too)."""
        self._layout(n_inputs)
        self.ga_settings()
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed!r}")
        real = (int, float, np.integer, np.floating)
        ridge, prior = self.ridge, self.prior_samples
        if isinstance(ridge, bool) or not isinstance(ridge, real) or not 0.0 < ridge < math.inf:
            raise ValueError(f"ridge must be a finite number > 0 (0 leaves a rule without data singular), got {ridge!r}")
        if isinstance(prior, bool) or not isinstance(prior, real) or not 0.0 <= prior <= MAX_PRIOR_SAMPLES:
            raise ValueError(f"prior_samples must be a number in [0, {MAX_PRIOR_SAMPLES:g}], got {prior!r}")

    @property
    def n_parameters(self) -> int:
        """Number of fitted parameters: the consequents and the GA-tuned MF fields."""
        return int(self.theta_.size) + len(self._fields)

    def _decode(self, chromosome: np.ndarray) -> dict:
        nv = len(self._premise)
        bounds = np.cumsum([0, *self._fields])
        field = [chromosome[bounds[i] : bounds[i + 1]] for i in range(len(self._fields))]
        counts = np.array([3 + 2 * _bits_to_int(field[3 * i]) for i in range(nv)], dtype=np.int64)
        grid = np.zeros((nv, 9))
        for i in range(nv):
            grid[i, : counts[i]] = centres(counts[i], _spacing(field[3 * i + 1]))
        gains = np.array([0.25 * 16.0 ** (_bits_to_int(field[3 * i + 2]) / (2**_GAIN_BITS - 1)) for i in range(nv)])
        decoded = {
            "counts": counts,
            "centres": grid,
            "gains": gains,
            "out_centres": np.zeros(9),
            "out_count": 1,
            "out_scale": 0.0,
            "rb_power": 1.0,
            "direction": np.zeros(nv),
        }
        if self._mode == fk.GA:
            o = 3 * nv
            out_count = 3 + 2 * _bits_to_int(field[o])
            decoded["out_centres"][:out_count] = centres(out_count, _spacing(field[o + 1]))
            decoded["out_count"] = out_count
            decoded["out_scale"] = 2.0 * _bits_to_int(field[o + 2]) / (2**_SCALE_BITS - 1)
            angle = 2 * math.pi * _bits_to_int(field[o + 3]) / 2**_ANGLE_BITS
            decoded["rb_power"] = _spacing(field[o + 4])
            direction = np.full(nv, math.sin(angle) / math.sqrt(max(nv - 1, 1)))
            direction[0] = math.cos(angle)
            decoded["direction"] = direction
        return decoded

    def _external(self, u: np.ndarray) -> np.ndarray:
        un = self.input_scaler_.forward(u)
        du = np.vstack([np.zeros((1, u.shape[1])), np.diff(u, axis=0)])
        return np.column_stack([un, self.derivative_scaler_.forward(du)])

    # --- fitting ------------------------------------------------------------------------------
    def _population_mse(self, yn: np.ndarray, ext: np.ndarray, chromosomes: np.ndarray) -> np.ndarray:
        decoded = [self._decode(c) for c in chromosomes]
        stack = {k: np.array([d[k] for d in decoded]) for k in decoded[0]}
        scale = self.output_unit_scale * (self.output_scaler_.high - self.output_scaler_.low)[0] / 2
        sources = self._sources(ext)
        return fk.population_mse(
            yn,
            *sources,
            self.max_lag_,
            self.max_lag_,
            stack["centres"],
            stack["counts"],
            stack["gains"],
            self._mode,
            stack["rb_power"],
            stack["direction"],
            stack["out_centres"],
            stack["out_count"],
            stack["out_scale"],
            self.ridge,
            float(self.prior_samples),
            LIMIT,
            scale,
        )

    def _sources(self, ext: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the kernels read: delayed external premise and regressor columns, and output lags."""
        cached = getattr(self, "_sources_cache", None)
        if cached is not None and cached[0] is ext:
            return cached[1]
        premise, premise_lag = fk.shifted(ext, self._premise)
        regress, regress_lag = fk.shifted(ext, self._regress)
        result = (premise, premise_lag, regress, regress_lag)
        self._sources_cache = (ext, result)
        return result

    def fit(self, u, y) -> FuzzyNarx:
        """Identify from inputs ``u`` (N,) or (N, n_inputs) and output ``y`` (N,); returns self."""
        u, y = as_inputs(u), as_output(y)
        if len(u) != len(y):
            raise ValueError(f"u and y must have the same length, got {len(u)} and {len(y)}")
        self.check_settings(u.shape[1])
        settings = self.ga_settings()
        self._reset_data()
        if len(y) < self.max_lag_ + 20:
            raise ValueError(
                f"{len(y)} samples are too few for the {self.structure} structure (need at least {self.max_lag_ + 20})"
            )
        self.n_inputs_ = u.shape[1]
        self.input_scaler_, self.output_scaler_ = Normaliser.fit(u), Normaliser.fit(y)
        du = np.vstack([np.zeros((1, u.shape[1])), np.diff(u, axis=0)])
        self.derivative_scaler_ = Normaliser.fit(du)
        yn, ext = self.output_scaler_.forward(y), self._external(u)
        bar = ProgressBar(self.generations, f"fuzzy-narx {self.structure}", quiet=self.quiet)

        def progress(generation: int, best: float) -> None:
            bar.update(generation + 1, f"generation {generation + 1}/{self.generations}, best fitness {best:.5g}")

        def evaluate(chromosomes: np.ndarray) -> np.ndarray:
            mse = self._population_mse(yn, ext, chromosomes)
            with np.errstate(divide="ignore"):
                return np.where(np.isfinite(mse) & (mse > 0), 1e4 / mse, 0.0)

        found = mga.run(self._fields, evaluate, settings, self.seed, progress)
        self.chromosome_, self.fitness_, self.history_ = found.chromosome, found.fitness, found.history
        self.stop_, self.extinctions_ = found.stop, found.extinctions
        bar.close(f"fuzzy-narx {self.structure}: {found.stop_reason()}, best fitness {found.fitness:.5g}")
        self._set_model(yn, ext)
        self.__dict__.pop("_sources_cache", None)
        return self

    def stop_reason(self) -> str:
        """Why the GA stopped, and its extinctions, in a sentence (unknown for model files older than the record)."""
        if not hasattr(self, "history_"):
            raise RuntimeError("this FuzzyNarx is not fitted yet: call fit(u, y) first")
        if self.stop_ is None:
            return f"ran {len(self.history_)} generations (why it stopped was not recorded)"
        return mga.stop_reason(self.stop_, len(self.history_), self.generations, self.stop_after, self.extinctions_)

    def _set_model(self, yn: np.ndarray | None, ext: np.ndarray | None) -> None:
        decoded = self._decode(self.chromosome_)
        self.counts_, self.centres_, self.gains_ = decoded["counts"], decoded["centres"], decoded["gains"]
        self._decoded = decoded
        if yn is not None:
            if self._mode == fk.WLS:
                self.theta_ = fk.fit_consequents(
                    yn,
                    *self._sources(ext),
                    self.max_lag_,
                    self.centres_,
                    self.counts_,
                    self.gains_,
                    self.ridge,
                    float(self.prior_samples),
                )
            else:
                self.theta_ = np.zeros((1, len(self._regress) + 1))

    # --- using the model ----------------------------------------------------------------------
    def _run(self, ext: np.ndarray, y_init_n: np.ndarray, n: int) -> tuple[np.ndarray, int]:
        d = self._decoded
        out = np.empty(n)
        premise, premise_lag = fk.shifted(ext, self._premise)
        regress, regress_lag = fk.shifted(ext, self._regress)
        diverged = fk.free_run(
            y_init_n,
            premise,
            premise_lag,
            regress,
            regress_lag,
            self.max_lag_,
            n,
            self.centres_,
            self.counts_,
            self.gains_,
            self._mode,
            self.theta_,
            d["rb_power"],
            d["direction"],
            d["out_centres"],
            d["out_count"],
            d["out_scale"],
            LIMIT,
            out,
        )
        return out, diverged

    def simulate(self, u, y_init) -> np.ndarray:
        """Free-run output: ``len(u)`` samples, the first ``max_lag_`` equal to ``y_init``."""
        u = self._check_fitted(u)
        y_init = self._check_y_init(y_init, u)
        out, diverged = self._run(self._external(u), self.output_scaler_.forward(y_init[: self.max_lag_]), len(u))
        return self._finish_free_run(out, diverged, y_init)

    def predict(self, u, y, horizon: int = 1) -> np.ndarray:
        """``horizon``-step-ahead prediction from measured ``y`` (the first max_lag_ + horizon - 1 are y)."""
        u, y = self._check_prediction(u, y, horizon)
        ext, yn = self._external(u), self.output_scaler_.forward(y)
        result = y.copy()
        lag = self.max_lag_
        for t in range(lag + horizon - 1, len(y)):
            start = t - horizon + 1 - lag
            window, _ = self._run(ext[start : t + 1], yn[start : start + lag], lag + horizon)
            result[t] = self.output_scaler_.inverse(window[-1:])[0]
        return result

    # --- model files --------------------------------------------------------------------------
    def _fitted_to_json(self) -> dict:
        return {
            "chromosome": self.chromosome_.tolist(),
            "theta": self.theta_.tolist(),
            "fitness": self.fitness_,
            "history": list(self.history_),
            "stop": self.stop_,
            "extinctions": list(self.extinctions_),
            "n_inputs": self.n_inputs_,
            "scalers": {
                name: [getattr(self, name).low.tolist(), getattr(self, name).high.tolist()]
                for name in ("input_scaler_", "output_scaler_", "derivative_scaler_")
            },
        }

    @classmethod
    def _from_json(cls, settings: dict, fitted: dict, version: int) -> FuzzyNarx:
        """The model of a model file's settings and fitted parts, every field checked before it is used
        (see :func:`pamarm.identification.load_model_file`); :class:`ModelFileError` names the field."""
        from pamarm.identification import model_file as mf

        ga_names = tuple(f.name for f in dataclasses.fields(mga.GaSettings) if f.name not in ("population", "generations"))
        settings = dict(mf.check_keys(settings, "settings", (), (*cls._get_param_names(), "ga")))
        settings.setdefault("prior_samples", 0.0)  # a file from before it existed: fitted without the pull
        if "ga" in settings:  # format 2 kept the GA's other settings in their own object
            if version >= 3:
                raise mf.ModelFileError("settings: unknown key(s) ga")
            settings.update(mf.check_keys(settings.pop("ga"), "settings.ga", (), ga_names))
        optional_int = lambda v, f: None if v is None else mf.check_int(v, f, 1, 10**6)  # noqa: E731
        checks = {
            "structure": lambda v, f: mf.check_choice(v, f, STRUCTURES),
            "consequents": lambda v, f: mf.check_choice(v, f, CONSEQUENTS),
            "nk": lambda v, f: mf.check_int(v, f, 0, mf.MAX_LAG),
            "population": lambda v, f: mf.check_int(v, f, 1, 10**6),
            "generations": lambda v, f: mf.check_int(v, f, 1, 10**9),
            "seed": lambda v, f: mf.check_int(v, f, 0, 2**63 - 1),
            "parents": optional_int,
            "survivors": optional_int,
            "extinction_after": lambda v, f: mf.check_int(v, f, 0, 10**9),
            "stop_after": lambda v, f: mf.check_int(v, f, 1, 10**9),
            "g_bits": lambda v, f: mf.check_int(v, f, 1, 10**6),
            "keep_share": lambda v, f: mf.check_real(v, f, 0.0, 1.0),
            "crossover_rate": lambda v, f: mf.check_real(v, f, 0.0, 1.0),
            "mutation_rate": lambda v, f: mf.check_real(v, f, 0.0, 1.0),
            "scaling": lambda v, f: mf.check_real(v, f, 0.0),
            "output_unit_scale": lambda v, f: mf.check_real(v, f, 1e-300),
            "ridge": lambda v, f: mf.check_real(v, f, 0.0),
            "prior_samples": lambda v, f: mf.check_real(v, f, 0.0),
            "quiet": mf.check_bool,
        }
        model = cls(**{k: checks[k](v, f"settings.{k}") for k, v in settings.items()})
        try:
            model.ga_settings()
        except (TypeError, ValueError) as error:
            raise mf.ModelFileError(f"settings: {error}") from None
        fitted = mf.check_keys(
            fitted, "fitted", ("chromosome", "theta", "fitness", "history", "n_inputs", "scalers"), ("stop", "extinctions")
        )
        model.n_inputs_ = mf.check_int(fitted["n_inputs"], "fitted.n_inputs", 1, mf.MAX_INPUTS)
        model._layout(model.n_inputs_)
        chromosome = mf.check_vector(fitted["chromosome"], "fitted.chromosome", sum(model._fields), integer=True)
        if np.any((chromosome < 0) | (chromosome > 1)):
            k = int(np.argmax((chromosome < 0) | (chromosome > 1)))
            raise mf.ModelFileError(f"fitted.chromosome[{k}]: must be a bit (0 or 1), got {int(chromosome[k])}")
        model.chromosome_ = chromosome.astype(np.uint8)
        counts = model._decode(model.chromosome_)["counts"]
        n_rules = math.prod(int(c) for c in counts)
        if n_rules > mf.MAX_RULES:
            raise mf.ModelFileError(f"fitted.chromosome: {n_rules} rules, more than the limit of {mf.MAX_RULES}")
        rows = n_rules if model._mode == fk.WLS else 1
        model.theta_ = mf.check_matrix(fitted["theta"], "fitted.theta", rows, len(model._regress) + 1)
        model.fitness_ = mf.check_real(fitted["fitness"], "fitted.fitness", 0.0)
        model.history_ = mf.check_history(fitted["history"], "fitted.history")
        model.stop_ = None if fitted.get("stop") is None else mf.check_choice(fitted["stop"], "fitted.stop", STOPS)
        extinctions = fitted.get("extinctions", [])
        if not isinstance(extinctions, list) or len(extinctions) > len(model.history_):
            raise mf.ModelFileError(f"fitted.extinctions: must be a list of at most {len(model.history_)} generations")
        model.extinctions_ = [
            mf.check_int(g, f"fitted.extinctions[{k}]", 1, len(model.history_)) for k, g in enumerate(extinctions)
        ]
        names = ("input_scaler_", "output_scaler_", "derivative_scaler_")
        scalers = mf.check_keys(fitted["scalers"], "fitted.scalers", names)
        for name, length in zip(names, (model.n_inputs_, 1, model.n_inputs_), strict=True):
            bounds = scalers[name]
            if not isinstance(bounds, list) or len(bounds) != 2:
                raise mf.ModelFileError(f"fitted.scalers.{name}: must be [low, high], got {mf.abbreviated(bounds)}")
            setattr(model, name, mf.check_scaler(bounds[0], bounds[1], f"fitted.scalers.{name}", length))
        model._set_model(None, None)
        return model


def regressor_matrix(model: FuzzyNarx, yn: np.ndarray, ext: np.ndarray) -> np.ndarray:
    """The consequents' regressors [x, 1] of every sample from ``model.max_lag_`` on (one-step, measured outputs).

    ``yn`` is the normalised output and ``ext`` the external signals (``model._external``).
    """
    ks = np.arange(model.max_lag_, len(yn))
    columns = (yn[ks - lg] if kind == fk.OUTPUT else ext[ks - lg, ch] for kind, ch, lg in model._regress)
    return np.column_stack([*columns, np.ones(len(ks))])


def numpy_population_mse(model: FuzzyNarx, yn: np.ndarray, ext: np.ndarray, chromosomes: np.ndarray) -> np.ndarray:
    """A straightforward numpy evaluation of the same fitness (the benchmark's reference).

    First-order (``wls``) models only. Per chromosome: every rule's weight for every sample
    as dense arrays (no use of the triangles' sparsity), least squares per rule, then a
    free run in a Python loop.
    """
    if model._mode != fk.WLS:
        raise ValueError("the numpy reference evaluates first-order (wls) models")
    lag, n = model.max_lag_, len(yn)
    ks = np.arange(lag, n)
    scale = model.output_unit_scale * (model.output_scaler_.high - model.output_scaler_.low)[0] / 2
    # the regressors and the global model do not depend on the chromosome
    X = regressor_matrix(model, yn, ext)
    d_x = X.shape[1]

    def ridged(A):
        return A + model.ridge * (np.trace(A) / len(A) + 1e-12) * np.eye(len(A))

    gram = X.T @ X
    pull = model.prior_samples * np.trace(gram) / (d_x * len(ks))
    theta_all = np.linalg.solve(ridged(gram), X.T @ yn[ks]) if pull > 0 else np.zeros(d_x)
    results = []
    for chromosome in chromosomes:
        d = model._decode(chromosome)
        counts, grid, gains = d["counts"], d["centres"], d["gains"]

        def memberships(values, i, counts=counts, grid=grid, gains=gains):
            c = grid[i, : counts[i]]
            x = np.clip(np.asarray(values) * gains[i], -1.0, 1.0)[..., None]
            mu = np.zeros((*x.shape[:-1], counts[i]))
            for j in range(counts[i]):
                if j > 0:
                    rising = (x[..., 0] >= c[j - 1]) & (x[..., 0] <= c[j])
                    mu[..., j] = np.where(rising, (x[..., 0] - c[j - 1]) / (c[j] - c[j - 1]), mu[..., j])
                if j < counts[i] - 1:
                    falling = (x[..., 0] >= c[j]) & (x[..., 0] <= c[j + 1])
                    mu[..., j] = np.where(falling, (c[j + 1] - x[..., 0]) / (c[j + 1] - c[j]), mu[..., j])
            return mu

        def rule_weights(columns, counts=counts):
            weights = np.ones((columns[0].shape[0], 1))
            for i in reversed(range(len(counts))):  # the first variable varies fastest, as in the kernel
                mu = memberships(columns[i], i)
                weights = (weights[:, :, None] * mu[:, None, :]).reshape(weights.shape[0], -1)
            return weights

        def sources(rows, series, k):
            return [series[k - lg] if kind == fk.OUTPUT else ext[k - lg, ch] for kind, ch, lg in rows]

        weights = rule_weights([yn[ks - lg] if kind == fk.OUTPUT else ext[ks - lg, ch] for kind, ch, lg in model._premise])
        theta = np.zeros((weights.shape[1], d_x))
        for r in range(weights.shape[1]):
            wx = X * weights[:, r : r + 1]
            theta[r] = np.linalg.solve(ridged(wx.T @ X) + pull * np.eye(d_x), wx.T @ yn[ks] + pull * theta_all)
        out = yn.copy()
        for k in ks:
            w = rule_weights([np.array([v]) for v in sources(model._premise, out, k)])[0]
            out[k] = w @ (theta @ np.array([*sources(model._regress, out, k), 1.0]))
        results.append(np.mean(((out - yn) * scale)[lag:] ** 2))
    return np.array(results)
