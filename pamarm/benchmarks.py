"""Physics speed: the PAM callbacks against the same model with actuation disabled.

Both variants run side by side in one process, interleaved, best of several repeats, so
the ratio is robust to a noisy machine. ``scripts/bench_physics.py`` prints the table.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import mujoco
import numpy as np
from mujoco import rollout

import pamarm


def _python_loop(model: mujoco.MjModel, data: mujoco.MjData, controls: np.ndarray) -> None:
    for u in controls:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)


def _best_rates(runs: dict[str, Callable[[], None]], steps: int, repeats: int) -> dict[str, float]:
    best = dict.fromkeys(runs, 0.0)
    for _ in range(repeats):
        for name, run in runs.items():  # interleaved: both variants see the same machine load
            start = time.perf_counter()
            run()
            best[name] = max(best[name], steps / (time.perf_counter() - start))
    return best


def physics_benchmark(steps: int = 100_000, repeats: int = 15, nbatch: int = 8, profile: str = "festo") -> list[dict]:
    """Steps per second with PAM callbacks and with ``mjDSBL_ACTUATION``, for each runner.

    A third variant keeps MuJoCo's actuator pipeline (transmission, ctrl history, force
    mapping) but has the callbacks return at once (the magic number cleared), which splits
    the cost between MuJoCo's actuation and pamarm's muscle physics.

    Returns one row per runner: ``runner``, ``pam_steps_per_s``, ``disabled_steps_per_s``,
    ``empty_steps_per_s``, ``ratio`` (PAM over disabled; 1.0 means actuation costs nothing)
    and ``ratio_empty`` (PAM over empty callbacks: the muscle physics alone).
    """
    pam = pamarm.load_model(profile)
    off = pamarm.load_model(profile)
    off.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    empty = pamarm.load_model(profile)
    empty.actuator_user[:, 0] = 0.0
    variants = (("pam", pam), ("disabled", off), ("empty", empty))
    rng = np.random.default_rng(0)
    per_trajectory = steps // nbatch
    controls = np.repeat(rng.uniform(-8, 8, size=(per_trajectory // 300 + 1, pam.nu)), 300, axis=0)[:per_trajectory]
    rows = []

    loop = {}
    for name, model in variants:
        data = mujoco.MjData(model)
        pamarm.reset_data(model, data)
        loop[name] = (lambda m=model, d=data: _python_loop(m, d, controls))
    rates = _best_rates(loop, len(controls), repeats)
    rows.append(_row("python loop (mj_step per step)", rates))

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for nthread in (1, 2):
        runs = {}
        for name, model in variants:
            data = mujoco.MjData(model)
            pamarm.reset_data(model, data)
            state0 = np.empty(mujoco.mj_stateSize(model, spec))
            mujoco.mj_getState(model, data, state0, spec)
            initial = np.tile(state0, (nbatch, 1))
            batch_controls = np.tile(controls, (nbatch, 1, 1))
            datas = [mujoco.MjData(model) for _ in range(nthread)]
            pool = rollout.Rollout(nthread=nthread)
            runs[name] = (lambda p=pool, m=model, ds=datas, s=initial, c=batch_controls:
                          p.rollout(m, ds, s, c))
        rates = _best_rates(runs, nbatch * per_trajectory, repeats)
        rows.append(_row(f"mujoco.rollout, {nthread} thread{'s' if nthread > 1 else ''}", rates))
    return rows


def _row(runner: str, rates: dict[str, float]) -> dict:
    return {"runner": runner, "pam_steps_per_s": rates["pam"], "disabled_steps_per_s": rates["disabled"],
            "empty_steps_per_s": rates["empty"], "ratio": rates["pam"] / rates["disabled"],
            "ratio_empty": rates["pam"] / rates["empty"]}


def machine() -> str:
    """A one-line description of the machine and versions a benchmark ran on."""
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"MuJoCo {mujoco.__version__}, pamarm {pamarm.__version__}")
