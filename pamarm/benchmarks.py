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


def simulate_benchmark(samples: int = 280_000, episodes: int = 8, episode_samples: int = 140_000,
                       repeats: int = 3, workdir: str | None = None, read_samples: int = 1_000_000) -> dict:
    """Real-time factors of trace generation and the speed of reading traces back.

    Returns ``in_process_rtf`` (simulated s per wall s, best of ``repeats``),
    ``end_to_end_rtf`` (a ``python -m pamarm simulate`` process, start included),
    ``workers_1_s``/``workers_2_s`` and their ``workers_speedup`` on ``episodes`` episodes,
    and ``read_1m_s`` (reading a ``read_samples``-sample trace to numpy, scaled to 1,000,000).
    """
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from pamarm import trace
    from pamarm.simulate import simulate, simulate_many

    period = pamarm.profiles.PROFILES["festo"]["sample_period"].value
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        folder = Path(tmp)
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            simulate(folder / "in.mcap", "festo", "aprbs", samples=samples, seed=1)
            best = min(best, time.perf_counter() - start)
        in_process = samples * period / best
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pamarm", "simulate", "--samples", str(samples), "--seed", "1",
                        "-q", "-o", str(folder / "e2e.mcap")], check=True)
        end_to_end = samples * period / (time.perf_counter() - start)
        times = {}
        for workers in (1, 2):
            (folder / f"w{workers}").mkdir()
            start = time.perf_counter()
            simulate_many(folder / f"w{workers}" / "ep.mcap", episodes, workers, seed=2, signal="aprbs",
                          samples=episode_samples)
            times[workers] = time.perf_counter() - start
        simulate(folder / "big.mcap", "festo", "aprbs", samples=read_samples, seed=3)
        read_best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            got = trace.read(folder / "big.mcap")
            _ = got["q1"]
            read_best = min(read_best, time.perf_counter() - start)
    return {"samples": samples, "in_process_rtf": in_process, "end_to_end_rtf": end_to_end,
            "episodes": episodes, "episode_samples": episode_samples, "workers_1_s": times[1], "workers_2_s": times[2],
            "workers_speedup": times[1] / times[2], "read_1m_s": read_best * 1_000_000 / read_samples}
