"""Fuzzy-NARX and the modified GA: membership functions, rule base, GA invariants, determinism, files."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pamarm.identification import FuzzyNarx, ModelFileError, fit_percent, load_model_file, mga
from pamarm.identification import fuzzy_kernels as fk
from pamarm.identification.fuzzy_narx import centres, numpy_population_mse, regressor_matrix
from pamarm.identification.model_file import DIGEST, document_digest


def _plant(n=3000, seed=0):
    """A two-input, nonlinear, first-order plant with saturation."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1, 1, size=(n // 50 + 1, 2)), 50, axis=0)[:n]
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.95 * y[k - 1] + 0.08 * np.tanh(2 * u[k - 1, 0]) - 0.03 * u[k - 1, 1] ** 2
    return u, y


def test_spacing_parameter_moves_centres_as_the_paper_says():
    assert centres(5, 1.0).tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert centres(5, 2.0)[3] == pytest.approx(0.25) and centres(5, 0.5)[3] == pytest.approx(0.7071, abs=1e-4)


def test_linear_fitness_scaling_keeps_the_mean_and_scales_the_best():
    f = np.array([1.0, 2.0, 3.0, 10.0])
    scaled = mga.linear_scaling(f, 2.0)
    assert scaled.mean() == pytest.approx(f.mean()) and scaled.max() == pytest.approx(2 * f.mean())
    assert np.all(scaled >= 0) and np.all(np.diff(scaled) > 0)


def test_ga_is_deterministic_elitist_and_finds_a_known_optimum():
    target = np.random.default_rng(3).integers(0, 2, 40, dtype=np.uint8)
    fields = [8] * 5

    def evaluate(chromosomes):
        return 1.0 + np.sum(chromosomes == target, axis=1).astype(float)

    settings = mga.GaSettings(population=30, generations=80)
    found = mga.run(fields, evaluate, settings, seed=1)
    best, fitness, history = found.chromosome, found.fitness, found.history
    again = mga.run(fields, evaluate, settings, seed=1)
    assert np.array_equal(best, again.chromosome) and history == again.history and found.stop_reason() == again.stop_reason()
    assert np.all(np.diff(history) >= 0) and fitness == history[-1]
    assert fitness == 41.0 and np.array_equal(best, target)


def test_ga_says_why_it_stopped_and_when_it_renewed_the_population():
    def flat(chromosomes):
        return np.ones(len(chromosomes))

    settings = mga.GaSettings(population=10, generations=200, extinction_after=15, stop_after=50)
    found = mga.run([8, 8, 8], flat, settings, seed=0)
    assert found.stop == "termination rule" and len(found.history) == 51 and found.extinctions == [16, 31, 46]
    reason = found.stop_reason()
    assert "stopped at generation 51 of 200" in reason and "no improvement in 50 generations" in reason
    assert "3 extinctions (after generation 16, 31, 46)" in reason
    short = mga.run([8, 8, 8], flat, dataclasses.replace(settings, generations=20), seed=0)
    assert short.stop == "generation limit" and len(short.history) == 20 and short.extinctions == [16]
    assert short.stop_reason() == "ran to the generation limit (20); 1 extinction (after generation 16)"


def test_ga_settings_are_validated():
    with pytest.raises(ValueError, match="survivors"):
        mga.GaSettings(survivors=0).validate()
    with pytest.raises(ValueError, match="extinction_after"):
        mga.GaSettings(extinction_after=60, stop_after=50).validate()


@pytest.mark.parametrize("structure", ["uudot", "narx11", "narx22"])
def test_structures_fit_and_narx_beats_uudot(structure):
    u, y = _plant()
    model = FuzzyNarx(structure=structure, population=20, generations=25, seed=2).fit(u[:2000], y[:2000])
    assert len(model.history_) <= 25 and np.all(np.diff(model.history_) >= 0)
    assert model.fitness_ == model.history_[-1]
    score = model.score(u[2000:], y[2000:])
    if structure == "uudot":
        assert score < 50  # a static map of u and du cannot follow the plant's memory
    else:
        assert score > 75
    sim = model.simulate(u, y[: model.max_lag_])
    assert sim.shape == y.shape and np.array_equal(sim[: model.max_lag_], y[: model.max_lag_])
    one = model.predict(u[:300], y[:300])
    assert fit_percent(y[10:300], one[10:300]) > 95 or structure == "uudot"


def test_same_seed_same_model_and_file_round_trip(tmp_path):
    u, y = _plant(1500)
    a = FuzzyNarx(structure="narx11", population=12, generations=10, seed=5).fit(u, y)
    b = FuzzyNarx(structure="narx11", population=12, generations=10, seed=5).fit(u, y)
    assert np.array_equal(a.chromosome_, b.chromosome_) and a.history_ == b.history_
    a.save(tmp_path / "f.json", metadata={"inputs": ["u1", "u2"], "output": "q1"})
    loaded = load_model_file(tmp_path / "f.json")
    assert (loaded.stop_, loaded.extinctions_, loaded.stop_reason()) == (a.stop_, a.extinctions_, a.stop_reason())
    assert np.array_equal(loaded.simulate(u, y[:1]), a.simulate(u, y[:1]))
    assert loaded.prior_samples == a.prior_samples == 10.0
    older = json.loads((tmp_path / "f.json").read_text())
    del older["settings"]["prior_samples"]  # written before the setting existed: fitted without the pull
    older[DIGEST] = document_digest(older)
    (tmp_path / "older.json").write_text(json.dumps(older))
    assert load_model_file(tmp_path / "older.json").prior_samples == 0.0
    older["settings"]["prior_samples"] = -2
    older[DIGEST] = document_digest(older)
    (tmp_path / "negative.json").write_text(json.dumps(older))
    with pytest.raises(ModelFileError, match=r"settings\.prior_samples"):
        load_model_file(tmp_path / "negative.json")
    text = (tmp_path / "f.json").read_text().replace('"chromosome": [', '"chromosome": [7, ', 1)
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(ModelFileError, match=r"bad\.json"):
        load_model_file(tmp_path / "bad.json")


def test_a_rule_the_data_never_fire_takes_the_global_model_instead_of_zero():
    u, y = _plant(1500)
    model = FuzzyNarx(structure="narx11", population=8, generations=3, seed=0).fit(u, y)
    yn, ext = model.output_scaler_.forward(y), model._external(u)
    lag, sources = model.max_lag_, model._sources(ext)
    mfs = (model.centres_, model.counts_, model.gains_)

    def consequents(prior_samples):
        return fk.fit_consequents(yn, *sources, lag, *mfs, model.ridge, prior_samples)

    alone, pulled = consequents(0.0), consequents(10.0)
    empty = np.all(alone == 0.0, axis=1)  # no data: nothing but the ridge, so exactly zero
    assert empty.any() and not empty.all()
    X = regressor_matrix(model, yn, ext)
    A = X.T @ X
    everything = np.linalg.solve(A + model.ridge * (np.trace(A) / len(A) + 1e-12) * np.eye(len(A)), X.T @ yn[lag:])
    assert np.allclose(pulled[empty], everything, rtol=1e-9, atol=1e-12)
    assert np.abs(pulled[~empty] - alone[~empty]).max() > 0  # the pull reaches the rules with data too


def test_compiled_fitness_equals_the_numpy_reference():
    u, y = _plant(600)
    model = FuzzyNarx(structure="narx22", population=6, generations=2, seed=1).fit(u, y)
    yn, ext = model.output_scaler_.forward(y), model._external(u)
    chromosomes = np.random.default_rng(0).integers(0, 2, size=(4, sum(model._fields)), dtype=np.uint8)
    compiled = model._population_mse(yn, ext, chromosomes)
    reference = numpy_population_mse(model, yn, ext, chromosomes)
    assert np.allclose(compiled, reference, rtol=1e-8)


def test_bad_input_is_named():
    u, y = _plant(400)
    with pytest.raises(ValueError, match="structure must be one of uudot, narx11, narx22"):
        FuzzyNarx(structure="narx33").fit(u, y)
    with pytest.raises(ValueError, match="consequents must be"):
        FuzzyNarx(consequents="lstsq").fit(u, y)
    bad = y.copy()
    bad[9] = np.inf
    with pytest.raises(ValueError, match="y holds inf at index 9"):
        FuzzyNarx().fit(u, bad)
    with pytest.raises(ValueError, match="too few"):
        FuzzyNarx().fit(u[:10], y[:10])
    for value in (-1.0, np.nan, 1e10, np.complex128(1.0), "many"):
        with pytest.raises(ValueError, match=r"prior_samples must be a number in \[0, 1e\+09\], got"):
            FuzzyNarx(prior_samples=value).fit(u, y)
    for value in (0.0, -1e-3, np.inf, "small"):
        with pytest.raises(ValueError, match=r"ridge must be a finite number > 0 \(0 leaves a rule without data singular\), got"):
            FuzzyNarx(ridge=value).fit(u, y)
    with pytest.raises(RuntimeError, match="not fitted"):
        FuzzyNarx().simulate(u, y[:1])
