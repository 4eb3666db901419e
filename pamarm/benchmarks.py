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
from pamarm.backends import BackendError
from pamarm.model import model_params


def step_rows(model: mujoco.MjModel, data: mujoco.MjData, inputs: np.ndarray, field: str = "ctrl") -> None:
    """One ``mj_step`` per row of ``inputs``, written into ``data.<field>`` first (ctrl [V], qfrc_applied [N m])."""
    target = getattr(data, field)
    for u in inputs:
        target[:] = u
        mujoco.mj_step(model, data)


def _best_rates(runs: dict[str, Callable[[], None]], steps: int, repeats: int) -> dict[str, float]:
    best = dict.fromkeys(runs, 0.0)
    for _ in range(repeats):
        for name, run in runs.items():  # interleaved: both variants see the same machine load
            start = time.perf_counter()
            run()
            best[name] = max(best[name], steps / (time.perf_counter() - start))
    return best


def benchmark_voltages(nu: int, steps: int) -> np.ndarray:
    """The physics benchmark's command [V]: random voltage steps, -8..8 V, held 300 steps each (seed 0).

    Returns ``steps`` rows of ``nu`` voltages.
    """
    rng = np.random.default_rng(0)
    return np.repeat(rng.uniform(-8, 8, size=(steps // 300 + 1, nu)), 300, axis=0)[:steps]


def actuator_torques(model: mujoco.MjModel, controls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The PAM arm's joint torques from its actuators [N m] at each step of ``controls``, and its angles [rad]."""
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    torques, angles = np.empty((len(controls), model.nv)), np.empty((len(controls), model.nq))
    for k, u in enumerate(controls):
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        torques[k], angles[k] = data.qfrc_actuator, data.qpos
    return torques, angles


#: The runners :func:`physics_benchmark` times: MuJoCo stepped from Python, and
#: ``mujoco.rollout`` with each thread count.
PYTHON_LOOP, ROLLOUT_THREADS = "python loop (mj_step per step)", (1, 2)
VARIANTS = ("pam", "disabled", "disabled_moving", "empty")
#: The arms, hysteresis kinds and valves :func:`physics_kinds_benchmark` times: each arm
#: with its own valve (festo: the pressure regulator; anh: the 5/3 flow valve) and every
#: hysteresis kind, then festo with the ideal lag.
PHYSICS_CASES = (
    ("festo", "bouc-wen", "regulator"),
    ("festo", "maxwell-slip", "regulator"),
    ("festo", "off", "regulator"),
    ("anh", "bouc-wen", "flow"),
    ("anh", "maxwell-slip", "flow"),
    ("anh", "off", "flow"),
    ("festo", "bouc-wen", "lag"),
)


def physics_benchmark(
    steps: int = 100_000,
    repeats: int = 15,
    nbatch: int = 8,
    profile: str = "festo",
    hysteresis: bool | str = True,
    valve: str | None = None,
    threads: tuple[int, ...] = ROLLOUT_THREADS,
    python_loop: bool = True,
    variants: tuple[str, ...] = VARIANTS,
) -> list[dict]:
    """Steps per second with PAM callbacks and with ``mjDSBL_ACTUATION``, for each runner.

    ``hysteresis`` is the muscles' hysteresis kind (``pamarm.load_model``; "off" or False
    switches it off) and ``valve`` the valve model (None: the profile's own), the same in
    every variant. Runners: a Python loop of ``mj_step`` (``python_loop``) and
    ``mujoco.rollout`` with each count in ``threads``. ``variants`` (a subset of
    :data:`VARIANTS` with ``pam`` and ``disabled_moving``), run interleaved:

    - ``pam``: the PAM arm under random voltage steps (held 300 steps, -8..8 V);
    - ``disabled``: the same model with actuation disabled, at rest (it hangs still, so
      MuJoCo's constraint solver finds its warm start already optimal and does no iteration);
    - ``disabled_moving``: actuation disabled, driven instead by the PAM run's own actuator
      torques applied as ``qfrc_applied``, so it makes (nearly: its friction rows keep their
      base level) the same motion and the solver does the same work: the difference from
      ``pam`` is what actuation costs, nothing else;
    - ``empty``: MuJoCo's actuator pipeline (transmission, ctrl history, force mapping) with
      callbacks that return at once (the magic number cleared), which splits the cost
      between MuJoCo's actuation and pamarm's muscle physics.

    Returns one row per runner: ``runner``, ``<variant>_steps_per_s`` for each variant,
    ``ratio`` (PAM over disabled-moving; 1.0 means actuation costs nothing), ``ratio_rest``
    (PAM over disabled at rest), ``ratio_empty`` (PAM over empty callbacks: the muscle
    physics alone), the last two None when their variant was not run,
    ``motion_rms_deg`` (the RMS angle difference [deg] between the PAM run and its
    disabled-moving replay, over both joints, a check that the replay moves), and what the
    model was built with: ``act_states`` (its ``na``) and ``valve_built``.
    """
    if not {"pam", "disabled_moving"} <= set(variants) <= set(VARIANTS):
        raise ValueError(f"variants: {variants!r} must include 'pam' and 'disabled_moving', from {VARIANTS}")
    options = {"hysteresis": hysteresis} | ({} if valve is None else {"valve": valve})
    models = {name: pamarm.load_model(profile, **options) for name in variants}
    for name in ("disabled", "disabled_moving"):
        if name in models:
            models[name].opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    if "empty" in models:
        models["empty"].actuator_user[:, 0] = 0.0
    per_trajectory = steps // nbatch
    controls = benchmark_voltages(models["pam"].nu, per_trajectory)
    torques, pam_angles = actuator_torques(models["pam"], controls)
    inputs = {"pam": controls, "disabled": controls, "disabled_moving": torques, "empty": controls}
    fields = {"disabled_moving": ("qfrc_applied", mujoco.mjtState.mjSTATE_QFRC_APPLIED)}
    replay_angles = _replayed_angles(models["disabled_moving"], torques)
    motion_rms = float(np.degrees(np.sqrt(np.mean((replay_angles - pam_angles) ** 2))))
    pam_model = models["pam"]
    built = {"act_states": pam_model.na, "valve_built": model_params(pam_model)["values"]["valve"]}
    rows = []

    if python_loop:
        loop = {}
        for name, model in models.items():
            data = mujoco.MjData(model)
            pamarm.reset_data(model, data)
            field = fields.get(name, ("ctrl",))[0]
            loop[name] = lambda m=model, d=data, c=inputs[name], f=field: step_rows(m, d, c, f)
        rates = _best_rates(loop, len(controls), repeats)
        rows.append(_row(PYTHON_LOOP, rates, motion_rms) | built)

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for nthread in threads:
        runs = {}
        for name, model in models.items():
            data = mujoco.MjData(model)
            pamarm.reset_data(model, data)
            state0 = np.empty(mujoco.mj_stateSize(model, spec))
            mujoco.mj_getState(model, data, state0, spec)
            initial = np.tile(state0, (nbatch, 1))
            batch_inputs = np.tile(inputs[name], (nbatch, 1, 1))
            control_spec = fields.get(name, (None, mujoco.mjtState.mjSTATE_CTRL))[1]
            datas = [mujoco.MjData(model) for _ in range(nthread)]
            pool = rollout.Rollout(nthread=nthread)
            runs[name] = lambda p=pool, m=model, ds=datas, s=initial, c=batch_inputs, cs=control_spec: p.rollout(
                m, ds, s, c, control_spec=cs
            )
        rates = _best_rates(runs, nbatch * per_trajectory, repeats)
        rows.append(_row(f"mujoco.rollout, {nthread} thread{'s' if nthread > 1 else ''}", rates, motion_rms) | built)
    return rows


def _replayed_angles(model: mujoco.MjModel, torques: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    angles = np.empty((len(torques), model.nq))
    for k, tau in enumerate(torques):
        data.qfrc_applied[:] = tau
        mujoco.mj_step(model, data)
        angles[k] = data.qpos
    return angles


def _row(runner: str, rates: dict[str, float], motion_rms_deg: float) -> dict:
    return {
        "runner": runner,
        **{f"{name}_steps_per_s": rate for name, rate in rates.items()},
        "ratio": rates["pam"] / rates["disabled_moving"],
        "ratio_rest": rates["pam"] / rates["disabled"] if "disabled" in rates else None,
        "ratio_empty": rates["pam"] / rates["empty"] if "empty" in rates else None,
        "motion_rms_deg": motion_rms_deg,
    }


def physics_kinds_benchmark(steps: int = 24_000, repeats: int = 31) -> list[dict]:
    """The PAM physics against actuation disabled (same motion) for each of :data:`PHYSICS_CASES`.

    ``mujoco.rollout`` with 1 thread, the runner where MuJoCo's own per-step cost is
    smallest and actuation's share largest. Returns one row per case: ``profile``,
    ``hysteresis``, ``valve``, and :func:`physics_benchmark`'s row for that runner.
    """
    rows = []
    for profile, hysteresis, valve in PHYSICS_CASES:
        (row,) = physics_benchmark(
            steps,
            repeats,
            profile=profile,
            hysteresis=hysteresis,
            valve=valve,
            threads=(1,),
            python_loop=False,
            variants=("pam", "disabled_moving"),
        )
        rows.append({"profile": profile, "hysteresis": hysteresis, "valve": valve, **row, "steps": steps, "repeats": repeats})
    return rows


def machine() -> str:
    """A one-line description of the machine and versions a benchmark ran on."""
    try:
        from pamarm import _step_core  # noqa: F401

        core = "env step in C"
    except ImportError:
        core = "env step in Python (pamarm._step_core not compiled)"
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"MuJoCo {mujoco.__version__}, pamarm {pamarm.__version__}, {core}"
    )


def _physics_seconds(recorded, repeats: int, chunk: int = 30_000) -> float:
    """Best time [s] of ``mujoco.rollout`` (1 thread) stepping the festo arm through a trace's voltages, held per sample.

    In chunks of ``chunk`` physics steps, each started from the last state of the one before
    (the whole run's states at once would take gigabytes).
    """
    model = pamarm.load_model("festo")
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    steps_per_sample = round(recorded.sample_period / model.opt.timestep)
    ctrl = np.repeat(np.column_stack([recorded[f"u{k + 1}"] for k in range(model.nu)]), steps_per_sample, axis=0)
    first = np.empty((1, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(model, data, first[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    best = float("inf")
    for _ in range(repeats):
        state = first
        start = time.perf_counter()
        for at in range(0, len(ctrl), chunk):
            states, _ = rollout.rollout(model, data, state, ctrl[None, at : at + chunk])
            state = states[:, -1]
        best = min(best, time.perf_counter() - start)
    return best


def simulate_benchmark(
    samples: int = 280_000,
    episodes: int = 8,
    episode_samples: int = 140_000,
    repeats: int = 3,
    workdir: str | None = None,
    read_samples: int = 1_000_000,
) -> dict:
    """Real-time factors of trace generation and the speed of reading traces back.

    Returns ``in_process_rtf`` (simulated s per wall s, best of ``repeats``), ``physics_rtf``
    (the same trace's voltages through ``mujoco.rollout`` alone: the ceiling the physics sets),
    ``end_to_end_rtf`` (a ``python -m pamarm simulate`` process, start included),
    ``workers_1_s``/``workers_2_s`` and their ``workers_speedup`` on ``episodes`` episodes (best
    of ``repeats`` each, the two interleaved),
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
        physics_alone = samples * period / _physics_seconds(trace.read(folder / "in.mcap"), repeats)
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pamarm",
                "simulate",
                "--samples",
                str(samples),
                "--seed",
                "1",
                "-q",
                "-o",
                str(folder / "e2e.mcap"),
            ],
            check=True,
        )
        end_to_end = samples * period / (time.perf_counter() - start)
        times = {1: float("inf"), 2: float("inf")}
        for repeat in range(repeats):  # interleaved, best of each: the machine's drift hits both alike
            for workers in (1, 2):
                (folder / f"w{workers}-{repeat}").mkdir()
                start = time.perf_counter()
                simulate_many(
                    folder / f"w{workers}-{repeat}" / "ep.mcap",
                    episodes,
                    workers,
                    seed=2,
                    signal="aprbs",
                    samples=episode_samples,
                )
                times[workers] = min(times[workers], time.perf_counter() - start)
        simulate(folder / "big.mcap", "festo", "aprbs", samples=read_samples, seed=3)
        read_best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            got = trace.read(folder / "big.mcap")
            _ = got["q1"]
            read_best = min(read_best, time.perf_counter() - start)
    return {
        "samples": samples,
        "in_process_rtf": in_process,
        "physics_rtf": physics_alone,
        "end_to_end_rtf": end_to_end,
        "episodes": episodes,
        "episode_samples": episode_samples,
        "workers_1_s": times[1],
        "workers_2_s": times[2],
        "workers_speedup": times[1] / times[2],
        "read_1m_s": read_best * 1_000_000 / read_samples,
    }


def env_steps_per_second(env, actions, step=None) -> float:
    """Steps per second of ``env`` over ``actions`` from a reset with seed 0 (through ``step``,
    its own ``step`` unless given), resetting where an episode ends."""
    step = env.step if step is None else step
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def env_benchmark(steps: int = 20_000, repeats: int = 10) -> dict:
    """Env steps per second of ``pamarm/PamArm-v0`` (festo, track) and gymnasium's ``Reacher-v5``, interleaved.

    Both run through ``gymnasium.make`` with random actions drawn beforehand. The pamarm env
    is also timed unwrapped (its own ``step``, without gymnasium's three wrappers) and
    against its physics alone (``mj_step`` for the substeps of each env step, from Python),
    which gives its overhead: ``overhead`` for the env itself and ``overhead_wrapped``
    through ``gymnasium.make``, each as a fraction of the physics time. ``own_work_us`` is
    the env's step with its physics skipped: the part of the overhead that is its own code
    (the rest is the physics running slower between Python calls, i.e. caches), and
    ``overhead_python`` the overhead of the env's Python path, which steps it where its C
    core (``pamarm._step_core``) was not compiled.

    ``overhead_in_step`` splits the env's own steps as a profiler would: the step counts
    the CPU cycles it spends inside the physics calls (``Workspace.time_physics``), and the
    rest of its time, as a fraction of that, is its overhead. Both parts are measured in
    the same steps, so the machine's drift cancels; the median of the repeats, with
    ``overhead_in_step_range`` their spread (None off x86-64).
    """
    import gymnasium as gym

    from pamarm.envs import kernels

    def physics(base, n):
        base.reset(seed=0)
        model, data, substeps = base.model, base.data, base.substeps
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data, nstep=substeps)
        return n / (time.perf_counter() - start)

    pam, reacher = gym.make("pamarm/PamArm-v0"), gym.make("Reacher-v5")
    base = pam.unwrapped
    episode = pam.spec.max_episode_steps
    n_unwrapped = min(steps, episode)  # the unwrapped env has no TimeLimit: stay within one episode

    def sampled(env, n):
        env.action_space.seed(0)
        return [env.action_space.sample() for _ in range(n)]

    def without_physics(n):
        """The env's own work alone: its step with the physics substeps skipped."""
        base.reset(seed=0)
        substeps = base._idx[kernels.IDX_SUBSTEPS]
        base._idx[kernels.IDX_SUBSTEPS] = 0
        try:
            return env_steps_per_second(base, pam_actions[:n])
        finally:
            base._idx[kernels.IDX_SUBSTEPS] = substeps

    def split_in_step(n):
        """(seconds outside the physics) / (seconds inside it) over ``n`` of the env's own steps."""
        base._workspace.time_physics(True)
        try:
            base.reset(seed=0)
            start, first = time.perf_counter(), kernels.cycles()
            for action in pam_actions[:n]:
                base.step(action)
            seconds, cycles = time.perf_counter() - start, kernels.cycles() - first
            inside = base._ws[kernels.WS_PHYSICS_CYCLES] / cycles * seconds
        finally:
            base._workspace.time_physics(False)
        return (seconds - inside) / inside

    pam_actions, reacher_actions = sampled(pam, steps), sampled(reacher, steps)
    runs = {
        "pamarm": lambda: env_steps_per_second(pam, pam_actions),
        "reacher": lambda: env_steps_per_second(reacher, reacher_actions),
        "unwrapped": lambda: env_steps_per_second(base, pam_actions[:n_unwrapped]),
        "physics": lambda: physics(base, n_unwrapped),
        "own_work": lambda: without_physics(n_unwrapped),
        "python": lambda: env_steps_per_second(base, pam_actions[:n_unwrapped], step=base._step_python),
    }  # as without the C core
    best = dict.fromkeys(runs, 0.0)
    splits = []
    for _ in range(repeats):
        for name, run in runs.items():
            best[name] = max(best[name], run())
        if kernels.HAS_CYCLE_COUNTER:
            splits.append(split_in_step(n_unwrapped))
    pam.close()
    reacher.close()
    physics_s = 1 / best["physics"]
    return {
        "pamarm_steps_per_s": best["pamarm"],
        "reacher_steps_per_s": best["reacher"],
        "unwrapped_steps_per_s": best["unwrapped"],
        "physics_steps_per_s": best["physics"],
        "ratio": best["pamarm"] / best["reacher"],
        "overhead": (1 / best["unwrapped"] - physics_s) / physics_s,
        "overhead_wrapped": (1 / best["pamarm"] - physics_s) / physics_s,
        "physics_us": 1e6 * physics_s,
        "own_work_us": 1e6 / best["own_work"],
        "overhead_python": (1 / best["python"] - physics_s) / physics_s,
        "python_path_steps_per_s": best["python"],
        "overhead_in_step": float(np.median(splits)) if splits else None,
        "overhead_in_step_range": (min(splits), max(splits)) if splits else None,
    }


def vector_env_benchmark(num_envs: int = 8, steps: int = 2_000, repeats: int = 5) -> dict:
    """Steps per second per arm of ``num_envs`` arms: pamarm's native vector env vs gymnasium's SyncVectorEnv.

    Both from ``gymnasium.make_vec`` (festo, ``track``), random actions drawn beforehand,
    interleaved, best of ``repeats``; with the physics alone (``mj_step`` for one arm's
    substeps, from Python) for each arm's overhead.
    """
    import gymnasium as gym

    def rate(envs, actions):
        envs.reset(seed=0)
        start = time.perf_counter()
        for action in actions:
            envs.step(action)
        return len(actions) * num_envs / (time.perf_counter() - start)

    native = gym.make_vec("pamarm/PamArm-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    sync = gym.make_vec("pamarm/PamArm-v0", num_envs=num_envs, vectorization_mode="sync")
    native.action_space.seed(0)
    actions = [native.action_space.sample() for _ in range(steps)]
    arm = native.unwrapped.envs[0]

    def physics():
        arm.reset(seed=0)
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(arm.model, arm.data, nstep=arm.substeps)
        return steps / (time.perf_counter() - start)

    runs = {"native": lambda: rate(native, actions), "sync": lambda: rate(sync, actions), "physics": physics}
    best = dict.fromkeys(runs, 0.0)
    for _ in range(repeats):
        for name, run in runs.items():
            best[name] = max(best[name], run())
    native.close()
    sync.close()
    return {
        "num_envs": num_envs,
        "native_steps_per_s": best["native"],
        "sync_steps_per_s": best["sync"],
        "speedup": best["native"] / best["sync"],
        "overhead": best["physics"] / best["native"] - 1.0,
    }


def playback_benchmark(samples: int = 1_000_000, workdir: str | None = None) -> dict:
    """Seconds to turn a ``samples``-long festo trace into a ``.rrd`` (the trace is made first, not timed)."""
    import tempfile
    from pathlib import Path

    from pamarm.playback import play
    from pamarm.simulate import simulate

    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        path = simulate(Path(tmp) / "long.mcap", "festo", "aprbs", samples=samples, seed=1)
        start = time.perf_counter()
        out = play(path, save=Path(tmp) / "long.rrd")
        seconds = time.perf_counter() - start
        size = os.path.getsize(out)
    return {"samples": samples, "seconds": seconds, "rrd_bytes": size}


def fuzzy_benchmark(samples: int = 28_000, generations: int = 150, reference_chromosomes: int = 2) -> dict:
    """A 40 x ``generations`` fuzzy-NARX GA run, and compiled vs numpy fitness per chromosome."""
    import math
    import tempfile
    from pathlib import Path

    from pamarm import trace
    from pamarm.identification import FuzzyNarx
    from pamarm.identification.fuzzy_narx import numpy_population_mse
    from pamarm.simulate import simulate

    with tempfile.TemporaryDirectory() as tmp:
        data = trace.read(simulate(Path(tmp) / "anh.mcap", "anh", "anh-prbs", samples=samples, seed=1))
    u, y = data.to_array(["u1", "u2"]), data["q1"]
    FuzzyNarx(population=4, generations=1).fit(u[:500], y[:500])  # compile (or load the cache) before timing
    start = time.perf_counter()
    model = FuzzyNarx(structure="narx11", population=40, generations=generations, output_unit_scale=180 / math.pi).fit(u, y)
    ga_seconds = time.perf_counter() - start
    yn, ext = model.output_scaler_.forward(y), model._external(u)
    chromosomes = np.random.default_rng(0).integers(0, 2, size=(40, sum(model._fields)), dtype=np.uint8)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        compiled = model._population_mse(yn, ext, chromosomes)
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    reference = numpy_population_mse(model, yn, ext, chromosomes[:reference_chromosomes])
    per_numpy = (time.perf_counter() - t0) / reference_chromosomes
    per_compiled = best / len(chromosomes)
    return {
        "samples": samples,
        "generations": generations,
        "generations_run": len(model.history_),
        "stop": model.stop_reason(),
        "ga_seconds": ga_seconds,
        "compiled_ms": 1e3 * per_compiled,
        "numpy_ms": 1e3 * per_numpy,
        "ratio": per_numpy / per_compiled,
        "agree": bool(np.allclose(compiled[:reference_chromosomes], reference, rtol=1e-8)),
    }


def identification_benchmark(quick: bool = False, repeats: int = 3) -> dict:
    """MLP-NARX against scikit-learn's MLPRegressor and SysIdentPy's NARXNN on the fluidic-muscle paper's experiment (simulated).

    A comparison whose package is missing is reported as ``skipped``.
    """
    import tempfile
    from pathlib import Path

    from pamarm import identification_compare as compare
    from pamarm import trace
    from pamarm.simulate import simulate

    with tempfile.TemporaryDirectory() as tmp:
        n_train, n_test = (3000, 1500) if quick else (None, None)
        train = trace.read(simulate(Path(tmp) / "train.mcap", "festo", "festo-train", seed=1, samples=n_train))
        test = trace.read(simulate(Path(tmp) / "test.mcap", "festo", "festo-test", seed=2, samples=n_test))
    data = (train["u1"], train["q1"], test["u1"], test["q1"])
    return compare.compare(data, repeats=1 if quick else repeats)


#: The calibration benchmark's true arm: six festo parameters changed by 20-40 %.
CALIBRATION_CHANGES = {
    "regulator_conductance": 0.75,
    "regulator_band": 1.3,
    "payload_mass": 1.3,
    "joint_damping": 0.7,
    "friction_cocontraction": 1.4,
    "hysteresis_force": 1.25,
}


def calibration_benchmark(samples: int = 28_000, threads: int = 2, repeats: int = 3, max_iter: int = 40) -> dict:
    """Calibrating six festo parameters on ``samples`` samples, and ``mujoco.rollout``'s raw speed on the same model.

    The trace is the APRBS of the fluidic-muscle paper's training data (the ``festo-train``
    preset's signal) through an arm with :data:`CALIBRATION_CHANGES`; the calibration starts
    from the unchanged profile (the APRBS drives the arm into its end stops: ``left_out`` is
    the share of samples the residual leaves out there). ``seconds``/``cpu_seconds`` are the fit's wall and process CPU
    time (model compiles, free runs, optimiser and intervals), ``runs_per_s`` its free runs
    per wall second. The anchor, ``raw_runs_per_s``, is ``mujoco.rollout`` alone on the
    same thread count, rolling out the same trace's voltages (held per sample) on the fitted
    model, best of ``repeats``.
    """
    import tempfile
    from pathlib import Path

    from pamarm.calibration import calibrate
    from pamarm.calibration.rollout import STATE, initial_state
    from pamarm.simulate import simulate

    table = pamarm.profiles.PROFILES["festo"]
    true = {name: table[name].value * factor for name, factor in CALIBRATION_CHANGES.items()}
    with tempfile.TemporaryDirectory() as tmp:
        path = simulate(Path(tmp) / "train.mcap", "festo", "festo-train", samples=samples, seed=1, overrides=true)
        cal = calibrate([path], "festo", fit=list(true), threads=threads, max_iter=max_iter)
        from pamarm import trace

        data = trace.read(path)
    model = pamarm.load_model("festo", **cal.params_)
    substeps = round(table["sample_period"].value / model.opt.timestep)
    controls = np.repeat(data.to_array(["u1", "u2"])[:-1], substeps, axis=0)[None]
    x0 = initial_state(model, [0.0, 0.0])
    nbatch = 2 * threads
    state = np.empty((nbatch, controls.shape[1], mujoco.mj_stateSize(model, STATE)))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    best = float("inf")
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        for _ in range(repeats):
            start = time.perf_counter()
            pool.rollout([model] * nbatch, datas, np.tile(x0, (nbatch, 1)), np.repeat(controls, nbatch, axis=0), state=state)
            best = min(best, time.perf_counter() - start)
    raw = nbatch / best
    errors = {name: cal.params_[name] / value - 1 for name, value in true.items()}
    return {
        "samples": samples,
        "parameters": len(true),
        "threads": threads,
        "seconds": cal.seconds_,
        "cpu_seconds": cal.cpu_seconds_,
        "iterations": cal.iterations_,
        "converged": bool(cal.converged_),
        "rollouts": cal.rollouts_,
        "runs_per_s": cal.rollouts_ / cal.seconds_,
        "raw_runs_per_s": raw,
        "ratio": cal.rollouts_ / cal.seconds_ / raw,
        "largest_error": max(abs(e) for e in errors.values()),
        "left_out": next(iter(cal.left_out_.values())),
    }


def _noop(job: int) -> int:
    """A job that does nothing: what a Ray task costs beyond its work."""
    return job


def _episode_bytes(size: int) -> bytes:
    """A job returning ``size`` bytes, as a node returns an episode's file to the driver."""
    return bytes(size)


def ray_benchmark(
    episodes: int = 64,
    samples: int = 28_000,
    overhead_tasks: int = 400,
    cluster: bool = True,
    cluster_episodes: int = 24,
    workdir: str | None = None,
    rounds: int = 4,
) -> dict:
    """The Ray backend beside the process backend, its per-task overhead and its scaling over nodes.

    Returns ``process_s`` / ``ray_s`` (``episodes`` episodes of ``samples`` samples, 2
    workers vs a local Ray of 2 CPUs, already started and warmed: its start is
    ``ray_start_s``, and ``ray_warm_s`` a first run of 2 episodes, in which each worker
    imports pamarm and the run-log actor starts, what a newly started Ray pays once; each
    run's node check is included), in ``rounds`` interleaved runs each, and ``ratio``
    (Ray's episodes/s over the processes'), whether the files were ``identical``;
    ``run_overhead_s`` (a later run of one job that does nothing: the node check and one
    task), ``task_overhead_ms`` (each further task of one such job) and
    ``batched_job_overhead_ms`` (each further job, 100 per task); ``load`` (the 1-minute load average
    before each part). With ``cluster``: a local cluster (:mod:`pamarm.ray_local`) of one
    node of 1 CPU, then two, ``cluster_episodes`` episodes each (``nodes_1_eps``,
    ``nodes_2_eps`` episodes/s), and the driver's cost per episode: receiving a file's
    bytes from another node (``transfer_ms``) and writing it (``write_ms``).
    """
    import tempfile
    from pathlib import Path

    from pamarm import ray_backend
    from pamarm.backends import run_jobs
    from pamarm.manifest import write_atomic
    from pamarm.simulate import simulate_many

    ray = ray_backend.import_ray()
    rounds = max(1, min(rounds, episodes))
    result: dict = {"episodes": episodes, "samples": samples, "rounds": rounds, "load": {"start": os.getloadavg()[0]}}
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        with ray_backend.connected(None, 2):
            result["ray_start_s"] = time.perf_counter() - start
            start = time.perf_counter()
            simulate_many(folder / "warm" / "ep.mcap", 2, backend="ray", seed=0, samples=samples, signal="aprbs")
            result["ray_warm_s"] = time.perf_counter() - start
            spent = {"proc": 0.0, "ray": 0.0}
            for r in range(rounds):  # interleaved, alternating which goes first: the machine's drift hits both alike
                settings = {"seed": 11 + r, "samples": samples, "signal": "aprbs"}
                count = episodes // rounds + (r < episodes % rounds)
                for name in ("proc", "ray") if r % 2 == 0 else ("ray", "proc"):
                    result["load"][f"round {r + 1} {name}"] = os.getloadavg()[0]
                    backend = {"workers": 2} if name == "proc" else {"backend": "ray"}
                    start = time.perf_counter()
                    simulate_many(folder / name / str(r) / "ep.mcap", count, **backend, **settings)
                    spent[name] += time.perf_counter() - start
            result["process_s"], result["ray_s"] = spent["proc"], spent["ray"]
            times = {}
            for jobs, batch in ((1, 1), (overhead_tasks, 1), (overhead_tasks, 100)):
                start = time.perf_counter()
                run_jobs(_noop, list(range(jobs)), "ray", batch=batch)
                times[jobs, batch] = time.perf_counter() - start
            result["run_overhead_s"] = times[1, 1]  # Ray up, its actor too: the node check and one task
            result["task_overhead_ms"] = 1e3 * (times[overhead_tasks, 1] - times[1, 1]) / (overhead_tasks - 1)
            result["batched_job_overhead_ms"] = 1e3 * (times[overhead_tasks, 100] - times[1, 1]) / (overhead_tasks - 1)
        settings = {"seed": 11, "samples": samples, "signal": "aprbs"}
        files = sorted((folder / "proc").glob("*/*.mcap"))
        result["identical"] = all(p.read_bytes() == (folder / "ray" / p.parent.name / p.name).read_bytes() for p in files)
        result["episode_bytes"] = sum(p.stat().st_size for p in files) / len(files)
        result["ratio"] = result["process_s"] / result["ray_s"]
        if cluster:
            scaling = _cluster_scaling(ray, folder, cluster_episodes, settings, int(result["episode_bytes"]))
            result["load"].update(scaling.pop("load"))
            result.update(scaling)
            write_start = time.perf_counter()
            data = bytes(int(result["episode_bytes"]))
            for k in range(20):
                write_atomic(folder / f"w{k}.bin", data)
            result["write_ms"] = 1e3 * (time.perf_counter() - write_start) / 20
    return result


def _cluster_scaling(ray, folder, episodes: int, settings: dict, size: int) -> dict:
    """Episodes/s on a local cluster of one node of 1 CPU, then two; the cost of moving a file between nodes."""
    from pamarm import ray_local
    from pamarm.simulate import simulate_many

    out: dict = {"cluster_episodes": episodes}
    nodes = ray_local.LocalCluster(cpus=(1,)).start()
    try:
        for count in (1, 2):
            if count == 2:
                nodes.add_node(1)
            out["load"] = {**out.get("load", {}), f"nodes_{count}": os.getloadavg()[0]}
            ray.init(address=nodes.address, logging_level="ERROR")
            try:
                warm = {**settings, "samples": 2_000}  # every node's workers started, their kernels loaded
                simulate_many(folder / f"warm{count}" / "ep.mcap", 2 * count, backend="ray", batch=1, **warm)
                start = time.perf_counter()
                simulate_many(folder / f"n{count}" / "ep.mcap", episodes, backend="ray", batch=1, **settings)
                out[f"nodes_{count}_eps"] = episodes / (time.perf_counter() - start)
                if count == 2:
                    out["transfer_ms"] = _transfer_ms(ray, size)
            finally:
                ray.shutdown()
    finally:
        nodes.stop()
    return out


def _transfer_ms(ray, size: int, count: int = 20) -> float:
    """Time to receive one ``size``-byte result that a task left on another node [ms] (the objects made first)."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    here = ray.get_runtime_context().get_node_id()
    other = next(n["NodeID"] for n in ray.nodes() if n["Alive"] and n["NodeID"] != here)
    remote = ray.remote(_episode_bytes).options(scheduling_strategy=NodeAffinitySchedulingStrategy(other, soft=False))
    refs = [remote.remote(size) for _ in range(count)]
    ray.wait(refs, num_returns=count, fetch_local=False)
    start = time.perf_counter()
    ray.get(refs)
    return 1e3 * (time.perf_counter() - start) / count


def projected_episodes_per_hour(result: dict, nodes: int, cpus_per_node: int = 1) -> tuple[float, str]:
    """Episodes/hour on ``nodes`` nodes from a :func:`ray_benchmark` result, and what limits it.

    Compute: the 1-node rate per CPU times the CPUs; the driver (files returned to it):
    one receive plus one write per episode, in series. The lower of the two is the projection.
    """
    compute = 3600 * result["nodes_1_eps"] * nodes * cpus_per_node
    driver = 3600 * 1e3 / (result["transfer_ms"] + result["write_ms"])
    return (compute, "compute") if compute <= driver else (driver, "the driver receiving and writing files")


def run_all(quick: bool = False, progress=None) -> dict:
    """Every benchmark of the project, in one run (``quick``: smaller sizes, same measures)."""

    def step(name):
        if progress is not None:
            progress(name)

    results = {"machine": machine(), "quick": quick}
    step("physics: PAM callbacks vs actuation disabled")
    results["physics"] = physics_benchmark(steps=20_000 if quick else 100_000, repeats=3 if quick else 15)
    step("physics: each arm with its valve and every hysteresis kind, vs actuation disabled")
    results["physics_kinds"] = physics_kinds_benchmark(steps=8_000 if quick else 24_000, repeats=3 if quick else 31)
    step("environment vs Reacher-v5")
    results["env"] = env_benchmark(steps=3_000 if quick else 20_000, repeats=2 if quick else 10)
    step("native vector env vs SyncVectorEnv")
    results["vector_env"] = vector_env_benchmark(steps=300 if quick else 2_000, repeats=2 if quick else 5)
    step("trace generation and reading")
    results["simulate"] = (
        simulate_benchmark(samples=28_000, episodes=4, episode_samples=14_000, repeats=1, read_samples=200_000)
        if quick
        else simulate_benchmark()
    )
    step("identification: MLP-NARX vs scikit-learn and SysIdentPy")
    results["identification"] = identification_benchmark(quick=quick)
    step("fuzzy-NARX GA: compiled vs numpy fitness")
    results["fuzzy"] = fuzzy_benchmark(5_000, 30, 1) if quick else fuzzy_benchmark()
    step("playback to .rrd")
    results["playback"] = playback_benchmark(100_000 if quick else 1_000_000)
    step("Ray backend vs processes, per-task overhead, 1 vs 2 nodes")
    try:
        quick_sizes = {"episodes": 4, "samples": 2_000, "overhead_tasks": 20, "cluster": False}  # no cluster: short
        results["ray"] = ray_benchmark(**quick_sizes) if quick else ray_benchmark()
    except BackendError as error:  # Ray not installed: the other figures stand
        results["ray"] = {"skipped": str(error)}
    step("calibration: six parameters vs mujoco.rollout's raw speed")
    results["calibration"] = calibration_benchmark(3_000 if quick else 28_000, repeats=1 if quick else 3)
    return results


def verdict(met: bool | None) -> str:
    """A summary row's last column: whether this run meets the row's target ("" where it has none)."""
    return "" if met is None else ("met" if met else "**not met**")


def summary_table(results: dict) -> str:
    """One Markdown table: each measure, its anchor measured in the same run, the ratio, the
    target, and whether this run meets it (``--quick`` runs other sizes than some targets name:
    those rows say so instead)."""
    p = {row["runner"]: row for row in results["physics"]}
    e, s, f, b = results["env"], results["simulate"], results["fuzzy"], results["playback"]
    v = results["vector_env"]
    ident = results["identification"]
    ours = ident["pamarm MlpNarx, simulation focus (LM, analytic Jacobian)"]
    physics = (PYTHON_LOOP, "mujoco.rollout, 1 thread", "mujoco.rollout, 2 threads")
    rows = [
        (
            f"PAM callbacks vs actuation disabled (same motion), {label}",
            f"{p[runner]['ratio']:.2f} (at rest: {p[runner]['ratio_rest']:.2f})",
            ">= 0.8",
            p[runner]["ratio"] >= 0.8,
        )
        for runner, label in zip(physics, ("Python loop", "rollout 1 thread", "rollout 2 threads"), strict=True)
    ]
    rows += [
        (
            f"PAM callbacks vs actuation disabled (same motion), rollout 1 thread: {k['profile']}, "
            f"hysteresis {k['hysteresis']}, valve {k['valve']} ({k['steps']:,} steps, best of {k['repeats']})",
            f"{k['ratio']:.2f}",
            ">= 0.8",
            k["ratio"] >= 0.8,
        )
        for k in results.get("physics_kinds", ())
    ]
    rows += [
        (
            "env steps/s vs Reacher-v5",
            f"{e['ratio']:.2f} ({e['pamarm_steps_per_s']:,.0f} vs {e['reacher_steps_per_s']:,.0f} steps/s)",
            ">= 3.0",
            e["ratio"] >= 3.0,
        ),
        (
            "env overhead over its physics (its own step)",
            f"{100 * e['overhead']:.0f} % of {e['physics_us']:.1f} us",
            "<= 25 %",
            e["overhead"] <= 0.25,
        ),
        ("env overhead over its physics, through gymnasium.make", f"{100 * e['overhead_wrapped']:.0f} %", "", None),
        ("env overhead over its physics, its Python path (no C core)", f"{100 * e['overhead_python']:.0f} %", "", None),
        (
            "env overhead, split inside its own steps (cycles in the physics)",
            "n/a (not x86-64)" if e["overhead_in_step"] is None else f"{100 * e['overhead_in_step']:.0f} %",
            "<= 25 %",
            None if e["overhead_in_step"] is None else e["overhead_in_step"] <= 0.25,
        ),
        (
            f"native vector env ({v['num_envs']} arms) vs SyncVectorEnv, steps/s per arm",
            f"{v['speedup']:.2f}x ({v['native_steps_per_s']:,.0f} vs {v['sync_steps_per_s']:,.0f}); "
            f"overhead {100 * v['overhead']:.0f} % per arm",
            "",
            None,
        ),
        (
            f"simulate real-time factor, in-process ({s['samples']:,} samples)",
            f"{s['in_process_rtf']:.0f}x (the physics alone, mujoco.rollout: {s['physics_rtf']:.0f}x)",
            ">= 300x",
            s["in_process_rtf"] >= 300,
        ),
        (
            "simulate real-time factor, end to end (process start included)",
            f"{s['end_to_end_rtf']:.0f}x",
            ">= 100x",
            s["end_to_end_rtf"] >= 100,
        ),
        (
            f"simulate, 2 workers vs 1 ({s['episodes']} episodes)",
            f"{s['workers_speedup']:.2f}x",
            ">= 1.7x",
            s["workers_speedup"] >= 1.7,
        ),
        ("read 1,000,000 samples", f"{s['read_1m_s']:.3f} s", "< 0.5 s", s["read_1m_s"] < 0.5),
    ]
    anchors = [row["fit"] for row in ident.values() if row is not ours and "fit" in row]
    rows.append(
        ("MLP-NARX free-run fit on test", f"{ours['fit']:.2f} %", "above both anchors", all(ours["fit"] > a for a in anchors))
    )
    for name, label in (
        ("scikit-learn MLPRegressor((10,)), series-parallel, free run by hand", "scikit-learn"),
        ("SysIdentPy NARXNN (10 sigmoid units + linear, Adam, 20 epochs)", "SysIdentPy NARXNN"),
    ):
        row = ident[name]
        if "skipped" in row:
            rows.append((f"MLP-NARX vs {label}", f"skipped ({row['skipped']} not installed)", "", None))
        else:
            faster = row["seconds"] / ours["seconds"]
            target, met = ("<= 1 (time)", faster >= 1.0) if label == "scikit-learn" else (">= 10x faster", faster >= 10.0)
            rows.append(
                (
                    f"MLP-NARX fit time vs {label} (their fit {row['fit']:.1f} %)",
                    f"{faster:.2f}x faster ({ours['seconds']:.2f} s vs {row['seconds']:.2f} s)",
                    target,
                    met,
                )
            )
    full_size = not results.get("quick")
    ga_size = f["samples"] == 28_000 and f.get("generations") == 150
    rows += [
        (
            "fuzzy-NARX fitness, compiled vs numpy (per chromosome)",
            f"{f['ratio']:.0f}x faster ({f['compiled_ms']:.1f} vs {f['numpy_ms']:.0f} ms)",
            "",
            None,
        ),
        (
            f"fuzzy-NARX GA run, 40 x {f['generations_run']} generations, {f['samples']:,} samples ({f['stop'].split(';')[0]})",
            f"{f['ga_seconds']:.1f} s",
            "<= 10 s (28,000 samples, 40 x 150)",
            f["ga_seconds"] <= 10.0 if ga_size else None,
        ),
        (
            f"playback, {b['samples']:,} samples to .rrd",
            f"{b['seconds']:.2f} s",
            "<= 20 s (1,000,000)",
            b["seconds"] <= 20.0 if b["samples"] == 1_000_000 else None,
        ),
    ]
    c = results.get("calibration")
    if c is not None:
        rows.append(
            (
                f"calibration, {c['parameters']} festo parameters on {c['samples']:,} samples, {c['threads']} threads",
                f"{c['seconds']:.1f} s ({c['cpu_seconds']:.1f} s CPU, {c['iterations']} iterations"
                f"{'' if c['converged'] else ', NOT converged'}, largest error {100 * c['largest_error']:.1g} %); "
                f"{c['runs_per_s']:.1f} free runs/s = {c['ratio']:.2f} x mujoco.rollout's raw {c['raw_runs_per_s']:.1f}/s",
                "<= 60 s (28,000 samples), each parameter within 5 %",
                c["seconds"] <= 60.0 and c["converged"] and c["largest_error"] <= 0.05 if c["samples"] == 28_000 else None,
            )
        )
    rows += _ray_rows(results.get("ray"))
    lines = ["| measure | this run | target | met |", "|---|---|---|---|"]
    for measure, value, target, met in rows:
        note = "n/a (quick run: other size)" if met is None and target and not full_size else verdict(met)
        lines.append(f"| {measure} | {value} | {target} | {note} |")
    return "\n".join(lines)


def _ray_rows(r: dict | None) -> list[tuple[str, str, str, bool | None]]:
    if r is None:
        return []
    if "skipped" in r:
        return [("Ray backend vs processes", f"skipped ({r['skipped']})", "", None)]
    rows = [
        (
            f"Ray, 2 CPUs vs processes, 2 workers ({r['episodes']} episodes of {r['samples']:,} samples), episodes/s",
            f"{r['ratio']:.2f}x ({r['episodes'] / r['ray_s']:.2f} vs {r['episodes'] / r['process_s']:.2f}/s; "
            f"files {'identical' if r['identical'] else 'DIFFERENT'}; Ray's start {r['ray_start_s']:.1f} s and "
            f"its first run of 2 episodes {r['ray_warm_s']:.1f} s, not counted)",
            ">= 0.9x",
            (r["ratio"] >= 0.9 and r["identical"]) if r["episodes"] == 64 and r["samples"] == 28_000 else None,
        ),
        (
            "Ray overhead: per later run / per task / per job batched 100 to a task (jobs that do nothing)",
            f"{r['run_overhead_s']:.2f} s / {r['task_overhead_ms']:.2f} ms / {r['batched_job_overhead_ms']:.3f} ms",
            "",
            None,
        ),
    ]
    if "nodes_2_eps" in r:
        rows.append(
            (
                f"Ray, 2 nodes vs 1 (1 CPU each, {r['cluster_episodes']} episodes)",
                f"{r['nodes_2_eps'] / r['nodes_1_eps']:.2f}x",
                "",
                None,
            )
        )
    return rows
