"""Benchmark: MLP-NARX against scikit-learn's MLPRegressor and SysIdentPy's NARXNN, same data, one run.

    python scripts/bench_identification.py [--quick]

Data: the festo arm's ``seed001-train`` trace (APRBS, 28,000 samples) for training and
``seed001-test`` (trapezoids, 10,000 samples) held out; output q1 (upper axis angle) from
input u1, na = nb = 2, delay nk = 40 (seed 001's settings), 10 hidden units everywhere.
Scores: free-run fit % on the test trace (seed 001 Eq. 4) and fit time (the fastest of
``--repeats`` fits, the models interleaved in one run; every repeat gives the same fit).

Needs ``pip install scikit-learn sysidentpy`` and, for NARXNN, ``pip install torch==2.13.0``
(CPU); a missing package is reported and its row skipped.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from pamarm import trace
from pamarm.benchmarks import machine
from pamarm.identification import MlpNarx, Normaliser, Orders, fit_percent
from pamarm.simulate import simulate

NA, NB, NK, UNITS = 2, 2, 40, 10


def _free_run_by_hand(predict_one, u: np.ndarray, y: np.ndarray, orders: Orders) -> np.ndarray:
    """Free run of a one-step regressor model (normalised signals), in a Python loop."""
    out = y.copy()
    lag = orders.max_lag
    for t in range(lag, len(y)):
        x = [out[t - i] for i in range(1, orders.na + 1)] + [u[t - orders.nk[0] - j, 0] for j in range(orders.nb[0])]
        value = predict_one(np.array(x)[None, :])
        out[t] = value if np.isfinite(value) and abs(value) < 1e3 else np.nan
        if not np.isfinite(out[t]):
            out[t:] = np.nan
            break
    return out


def bench_pamarm(u_tr, y_tr, u_te, y_te, focus: str) -> tuple[float, float]:
    start = time.perf_counter()
    model = MlpNarx(na=NA, nb=NB, nk=NK, neurons=UNITS, nonlinearity="sigmoid", focus=focus, max_iter=20)
    model.fit(u_tr, y_tr)
    seconds = time.perf_counter() - start
    return seconds, model.score(u_te, y_te)


def bench_sklearn(u_tr, y_tr, u_te, y_te) -> tuple[float, float]:
    from sklearn.neural_network import MLPRegressor

    orders = Orders.make(NA, NB, NK, 1)
    u_scale, y_scale = Normaliser.fit(u_tr[:, None]), Normaliser.fit(y_tr)
    un, yn = u_scale.forward(u_tr[:, None]), y_scale.forward(y_tr)
    start = time.perf_counter()
    net = MLPRegressor(hidden_layer_sizes=(UNITS,), random_state=0, max_iter=300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net.fit(orders.regressors(un, yn), yn[orders.max_lag:])
    seconds = time.perf_counter() - start
    sim = _free_run_by_hand(lambda x: net.predict(x)[0], u_scale.forward(u_te[:, None]), y_scale.forward(y_te), orders)
    return seconds, fit_percent(y_te[orders.max_lag:], y_scale.inverse(sim)[orders.max_lag:])


def bench_sysidentpy(u_tr, y_tr, u_te, y_te) -> tuple[float, float]:
    import torch
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.neural_network import NARXNN

    torch.manual_seed(0)
    u_scale, y_scale = Normaliser.fit(u_tr[:, None]), Normaliser.fit(y_tr)
    xlag = [NK + j for j in range(NB)]
    regressors = NA + NB

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.hidden = torch.nn.Linear(regressors, UNITS)
            self.out = torch.nn.Linear(UNITS, 1)
            self.direct = torch.nn.Linear(regressors, 1, bias=False)

        def forward(self, x):
            return self.out(torch.sigmoid(self.hidden(x))) + self.direct(x)

    model = NARXNN(net=Net(), ylag=NA, xlag=xlag, basis_function=Polynomial(degree=1), model_type="NARMAX",
                   loss_func="mse_loss", optimizer="Adam", epochs=20, learning_rate=1e-3, verbose=False,
                   random_state=0)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X=u_scale.forward(u_tr[:, None]), y=y_scale.forward(y_tr)[:, None])
    seconds = time.perf_counter() - start
    lag = max(NA, NK + NB - 1)
    y_te_n = y_scale.forward(y_te)[:, None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = model.predict(X=u_scale.forward(u_te[:, None]), y=y_te_n[:lag + 1], steps_ahead=None).reshape(-1)
    sim = y_scale.inverse(sim)
    n = min(len(sim), len(y_te))
    return seconds, fit_percent(y_te[lag:n], sim[lag:n])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short traces (a smoke run)")
    parser.add_argument("--repeats", type=int, default=3, help="fits per model; the fastest is quoted")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        n_train, n_test = (3000, 1500) if args.quick else (None, None)
        train = trace.read(simulate(Path(tmp) / "train.mcap", "festo", "seed001-train", seed=1, samples=n_train))
        test = trace.read(simulate(Path(tmp) / "test.mcap", "festo", "seed001-test", seed=2, samples=n_test))
    data = (train["u1"], train["q1"], test["u1"], test["q1"])
    rows = [("pamarm MlpNarx, simulation focus (LM, analytic Jacobian)", lambda: bench_pamarm(*data, "simulation")),
            ("pamarm MlpNarx, prediction focus", lambda: bench_pamarm(*data, "prediction")),
            ("scikit-learn MLPRegressor((10,)), series-parallel, free run by hand", lambda: bench_sklearn(*data)),
            ("SysIdentPy NARXNN (10 sigmoid units + linear, Adam, 20 epochs)", lambda: bench_sysidentpy(*data))]
    print(f"machine: {machine()}")
    print(f"data: festo seed001-train ({len(train):,} samples) / seed001-test ({len(test):,}), q1 from u1, "
          f"na=nb={NA}, nk={NK}")
    print("| model | fit time [s] | free-run fit on test [%] |")
    print("|---|---:|---:|")
    results: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in rows}
    skipped: dict[str, str] = {}
    for _ in range(1 if args.quick else args.repeats):
        for name, run in rows:
            if name in skipped:
                continue
            try:
                results[name].append(run())
            except ImportError as error:
                skipped[name] = error.name
    for name, _ in rows:
        if name in skipped:
            print(f"| {name} | skipped: {skipped[name]} is not installed | |")
            continue
        seconds, fit = min(r[0] for r in results[name]), results[name][0][1]  # every repeat gives the same fit
        print(f"| {name} | {seconds:.2f} | {fit:.2f} |")


if __name__ == "__main__":
    main()
