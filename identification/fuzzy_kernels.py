"""Compiled evaluation of MISO NARX fuzzy models (Anh, Ahn and Nam), for the genetic algorithm.

A model has ``nv`` premise variables on normalised universes [-1, 1], each with an odd
number of symmetric triangular membership functions (centres ``centres[i, :counts[i]]``,
-1 and 1 at the ends, base vertices on the neighbours' apexes), so a sample fires at most
2^nv rules and the weights of the fired rules sum to one. Rule r's consequent is either
first-order, theta[r] . [x, 1] with the regressors x (``wls``), or the constant its seed
point gives (``ga``, zero-order). Sources of variables and regressors are rows
``(kind, channel, lag)``: kind 0 is the output y(k - lag) (the model's own in a free run),
kind 1 the external signal ``ext[k - lag, channel]`` (inputs and their derivatives);
:func:`shifted` turns them into what the kernels read: delayed external columns, and the
output lags to read from the running output.
"""

from __future__ import annotations

import math

import numba
import numpy as np

OUTPUT, EXTERNAL = 0, 1
WLS, GA = 0, 1


@numba.njit(cache=True, inline="always")
def _locate(x, centres, i, count):
    """Interval index j (centres[i, j] <= x <= centres[i, j+1]) and the membership of centre j."""
    if x <= -1.0:
        return 0, 1.0
    if x >= 1.0:
        return count - 2, 0.0
    j = 0
    while j < count - 2 and x > centres[i, j + 1]:
        j += 1
    return j, (centres[i, j + 1] - x) / (centres[i, j + 1] - centres[i, j])


@numba.njit(cache=True)
def _rule_constant(digits, counts, nv, rb_power, direction, out_centres, out_count, out_scale):
    """Zero-order consequent of a rule: the output value of the seed point nearest its grid point."""
    projection = 0.0
    extent = 0.0
    for i in range(nv):
        even = -1.0 + 2.0 * digits[i] / (counts[i] - 1)
        g = math.copysign(abs(even) ** rb_power, even)
        projection += direction[i] * g
        extent += abs(direction[i])
    s = projection / extent if extent > 0 else 0.0
    best, value = 1e300, 0.0
    for m in range(out_count):
        d = abs(s - out_centres[m])
        if d < best:
            best, value = d, out_centres[m]
    return out_scale * value


@numba.njit(cache=True, inline="always")
def _fire(z, centres, counts, nv, index, weight, digits_all, base, mu, want_digits):
    """The fired rules of premise values ``z``: rule indices, weights (summing to 1), digits.

    ``base`` (int64) and ``mu`` are scratch buffers of length ``nv``.
    """
    for i in range(nv):
        base[i], mu[i] = _locate(z[i], centres, i, counts[i])
    n_fired = 1 << nv
    for f in range(n_fired):
        r = 0
        w = 1.0
        stride = 1
        for i in range(nv):
            upper = (f >> i) & 1
            digit = base[i] + upper
            if want_digits:
                digits_all[f, i] = digit
            w *= (1.0 - mu[i]) if upper else mu[i]
            r += digit * stride
            stride *= counts[i]
        index[f] = r
        weight[f] = w
    return n_fired


@numba.njit(cache=True)
def _scratch(nv, d):
    """Per-sample work buffers: premise values, regressors, fired rules' indices, weights and digits."""
    return (
        np.empty(nv),
        np.empty(d),
        np.empty(1 << nv, dtype=np.int64),
        np.empty(1 << nv),
        np.empty((1 << nv, nv), dtype=np.int64),
        np.empty(nv, dtype=np.int64),
        np.empty(nv),
    )


@numba.njit(cache=True, inline="always")
def _premise(k, y, premise, premise_lag, gains, nv, z):
    for i in range(nv):
        lag = premise_lag[i]
        v = gains[i] * (y[k - lag] if lag > 0 else premise[k, i])
        z[i] = min(max(v, -1.0), 1.0)


@numba.njit(cache=True, inline="always")
def _regressors(k, y, regress, regress_lag, x):
    nx = regress_lag.size
    for j in range(nx):
        lag = regress_lag[j]
        x[j] = y[k - lag] if lag > 0 else regress[k, j]
    x[nx] = 1.0


def shifted(ext: np.ndarray, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample values of the external sources, already delayed, and each source's output lag.

    Column j of the first array is ``ext[k - lag_j, channel_j]`` for external sources (0
    before the data start); the second holds the output lag of output sources (0 for
    external ones), which the kernels read from the running output instead.
    """
    n = ext.shape[0]
    values = np.zeros((n, len(sources)))
    lags = np.zeros(len(sources), dtype=np.int64)
    for j, (kind, channel, lag) in enumerate(sources):
        if kind == OUTPUT:
            lags[j] = lag
        else:
            values[lag:, j] = ext[: n - lag, channel] if lag else ext[:, channel]
    return values, lags


@numba.njit(cache=True)
def fit_consequents(y, premise, premise_lag, regress, regress_lag, start, centres, counts, gains, ridge, prior_samples):
    """First-order consequents by weighted least squares per rule (one-step, measured outputs).

    Each rule's least squares is pulled towards the global model (the least squares over
    all samples at once) with the weight of ``prior_samples`` average samples: a rule that
    the data fire little leans on the global model, and one they never fire is that model,
    instead of a consequent of zero that a free run falls into and cannot leave. ``ridge``
    is the relative ridge of every least squares.
    """
    nv = premise_lag.size
    d = regress_lag.size + 1
    n_rules = 1
    for i in range(nv):
        n_rules *= counts[i]
    A = np.zeros((n_rules, d, d))
    b = np.zeros((n_rules, d))
    z, x, index, weight, digits, base, mu = _scratch(nv, d)
    for k in range(start, y.size):
        _premise(k, y, premise, premise_lag, gains, nv, z)
        _regressors(k, y, regress, regress_lag, x)
        n_fired = _fire(z, centres, counts, nv, index, weight, digits, base, mu, False)
        for f in range(n_fired):
            w = weight[f]
            if w == 0.0:
                continue
            r = index[f]
            for p in range(d):
                wx = w * x[p]
                b[r, p] += wx * y[k]
                for q in range(p, d):
                    A[r, p, q] += wx * x[q]
    # the fired weights of a sample sum to one, so the rules' sums add up to the global ones
    A_all = np.zeros((d, d))
    b_all = np.zeros(d)
    for r in range(n_rules):
        b_all += b[r]
        A_all += A[r]
    pull = prior_samples * np.trace(A_all) / (d * max(y.size - start, 1))  # the diagonal of that many mean samples
    theta_all = _ridge_solve(A_all, b_all, ridge, 0.0) if pull > 0.0 else np.zeros(d)
    theta = np.zeros((n_rules, d))
    for r in range(n_rules):
        theta[r] = _ridge_solve(A[r], b[r] + pull * theta_all, ridge, pull)
    return theta


@numba.njit(cache=True, inline="always")
def _ridge_solve(upper, rhs, ridge, extra):
    """Solve (A + (ridge (trace(A) / d + 1e-12) + extra) I) theta = rhs, with A given by its upper triangle ``upper``."""
    d = rhs.size
    scale = 0.0
    for p in range(d):
        scale += upper[p, p]
    M = np.empty((d, d))
    for p in range(d):
        for q in range(d):
            M[p, q] = upper[p, q] if q >= p else upper[q, p]
        M[p, p] += ridge * (scale / d + 1e-12) + extra
    return np.linalg.solve(M, rhs)


@numba.njit(cache=True)
def free_run(
    y_init,
    premise,
    premise_lag,
    regress,
    regress_lag,
    start,
    n,
    centres,
    counts,
    gains,
    mode,
    theta,
    rb_power,
    direction,
    out_centres,
    out_count,
    out_scale,
    limit,
    out,
):
    """Simulate ``n`` samples (normalised) into ``out``, the model's own outputs fed back.

    The first ``start`` outputs are ``y_init``. Returns the first index where the output
    left [-limit, limit] (diverged; later outputs NaN), or -1.
    """
    nv = premise_lag.size
    d = regress_lag.size + 1
    z, x, index, weight, digits, base, mu = _scratch(nv, d)
    for k in range(start):
        out[k] = y_init[k]
    for k in range(start, n):
        _premise(k, out, premise, premise_lag, gains, nv, z)
        if mode == WLS:
            _regressors(k, out, regress, regress_lag, x)
        n_fired = _fire(z, centres, counts, nv, index, weight, digits, base, mu, mode == GA)
        value = 0.0
        for f in range(n_fired):
            w = weight[f]
            if w == 0.0:
                continue
            if mode == WLS:
                r = index[f]
                c = 0.0
                for p in range(d):
                    c += theta[r, p] * x[p]
            else:
                c = _rule_constant(digits[f], counts, nv, rb_power, direction, out_centres, out_count, out_scale)
            value += w * c
        if not (abs(value) <= limit):
            for s in range(k, n):
                out[s] = np.nan
            return k
        out[k] = value
    return -1


@numba.njit(cache=True, parallel=True)
def population_mse(
    y,
    premise,
    premise_lag,
    regress,
    regress_lag,
    start,
    fit_from,
    centres,
    counts,
    gains,
    mode,
    rb_power,
    direction,
    out_centres,
    out_count,
    out_scale,
    ridge,
    prior_samples,
    limit,
    scale,
):
    """Free-run MSE (in display units: ``scale`` per normalised unit) of every chromosome, in parallel.

    Per-chromosome arrays have a leading population axis. A diverged run scores inf.
    """
    pop = centres.shape[0]
    result = np.empty(pop)
    for c in numba.prange(pop):
        if mode == WLS:
            theta = fit_consequents(
                y, premise, premise_lag, regress, regress_lag, start, centres[c], counts[c], gains[c], ridge, prior_samples
            )
        else:
            theta = np.zeros((1, regress_lag.size + 1))
        out = np.empty(y.size)
        diverged = free_run(
            y,
            premise,
            premise_lag,
            regress,
            regress_lag,
            start,
            y.size,
            centres[c],
            counts[c],
            gains[c],
            mode,
            theta,
            rb_power[c],
            direction[c],
            out_centres[c],
            out_count[c],
            out_scale[c],
            limit,
            out,
        )
        if diverged >= 0:
            result[c] = np.inf
            continue
        total = 0.0
        for k in range(fit_from, y.size):
            e = (out[k] - y[k]) * scale
            total += e * e
        result[c] = total / (y.size - fit_from)
    return result
