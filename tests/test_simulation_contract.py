"""Determinism, rollout threads, several models in one process, resets, and the model's interface."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from mujoco import rollout

import pamarm
from pamarm import mjlayout

from .conftest import run


def _aprbs(n: int, nu: int, seed: int, amplitude: float = 8.0, hold: int = 40) -> np.ndarray:
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-amplitude, amplitude, size=(n // hold + 1, nu))
    return np.repeat(levels, hold, axis=0)[:n]


def test_same_inputs_same_result_bit_for_bit(festo):
    controls = _aprbs(600, 2, seed=3)
    assert np.array_equal(run(festo, controls), run(festo, controls))


def test_rollout_threads_match_python_stepping_bit_for_bit(festo):
    nbatch, nstep = 4, 900
    data = mujoco.MjData(festo)
    pamarm.reset_data(festo, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(festo, spec))
    mujoco.mj_getState(festo, data, state0, spec)
    controls = np.stack([_aprbs(nstep, 2, seed=s, hold=120) for s in range(nbatch)])
    expected = []
    for b in range(nbatch):
        mujoco.mj_setState(festo, data, state0, spec)
        states = []
        for u in controls[b]:
            data.ctrl[:] = u
            mujoco.mj_step(festo, data)
            out = np.empty_like(state0)
            mujoco.mj_getState(festo, data, out, spec)
            states.append(out)
        expected.append(states)
    expected = np.array(expected)
    for nthread in (1, 2):
        datas = [mujoco.MjData(festo) for _ in range(max(nthread, 1))]
        with rollout.Rollout(nthread=nthread) as pool:
            state, _ = pool.rollout(festo, datas, np.tile(state0, (nbatch, 1)), controls)
        assert np.array_equal(state, expected), f"nthread={nthread}"


def test_models_with_different_parameters_do_not_disturb_each_other():
    stiff = pamarm.load_model("festo", sprocket_radius=0.03, joint_range=1.0, hysteresis=False)
    soft = pamarm.load_model("festo", pressure_lag=0.2, payload_mass=2.0)
    controls = _aprbs(500, 2, seed=5)
    solo = [run(stiff, controls), run(soft, controls)]
    pairs = [(stiff, mujoco.MjData(stiff)), (soft, mujoco.MjData(soft))]
    for model, data in pairs:
        pamarm.reset_data(model, data)
    interleaved = [[], []]
    for u in controls:
        for k, (model, data) in enumerate(pairs):
            data.ctrl[:] = u
            mujoco.mj_step(model, data, nstep=3)
            interleaved[k].append(np.concatenate([data.qpos, data.qvel, data.act]))
    assert np.array_equal(np.array(interleaved[0]), solo[0])
    assert np.array_equal(np.array(interleaved[1]), solo[1])
    assert not np.array_equal(solo[0], solo[1])


def test_reset_data_resets_every_muscle_state(festo):
    data = mujoco.MjData(festo)
    controls = _aprbs(300, 2, seed=9)
    first = []
    for _ in range(2):
        mujoco.mj_resetData(festo, data)
        assert np.all(data.act == 0.0) and np.all(data.qpos == 0.0) and data.time == 0.0
        trajectory = []
        for u in controls:
            data.ctrl[:] = u
            mujoco.mj_step(festo, data, nstep=3)
            trajectory.append(data.act.copy())
        assert np.any(np.array(trajectory) != 0.0)
        first.append(np.array(trajectory))
    assert np.array_equal(first[0], first[1])


def test_read_state_names_and_units(festo):
    data = mujoco.MjData(festo)
    pamarm.reset_data(festo, data)
    state = pamarm.read_state(festo, data)
    for name in ("q1", "q2", "qd1", "qd2", "p1a", "p1b", "p2a", "p2b", "dp1", "dp2", "u1", "u2"):
        assert isinstance(state[name], float)
    assert state["p1a"] == pytest.approx(300e3) and state["dp1"] == 0.0
    assert festo.nu == 2 and festo.actuator_ctrlrange.tolist() == [[-10, 10], [-10, 10]]


def test_unknown_parameter_lists_valid_names():
    with pytest.raises(ValueError, match=r"unknown parameter.*'sprocket_radiu'.*valid names:.*sprocket_radius"):
        pamarm.load_model("festo", sprocket_radiu=0.02)


def test_out_of_range_parameter_gives_range():
    with pytest.raises(ValueError, match=r"'pressure_lag' = -1 is outside its physical range \[0.001, 5\] s"):
        pamarm.load_model("festo", pressure_lag=-1)
    with pytest.raises(ValueError, match=r"hysteresis.*True or False"):
        pamarm.load_model("festo", hysteresis="maybe")
    with pytest.raises(ValueError, match=r"valve_deadband.*below valve_span"):
        pamarm.load_model("anh", valve_deadband=2.0, valve_span=1.0)
    with pytest.raises(ValueError, match=r"joint_range.*at most"):
        pamarm.load_model("festo", joint_range=2.5)


def test_unknown_profile_and_command_mode():
    with pytest.raises(ValueError, match=r"unknown profile 'kuka'.*festo, anh"):
        pamarm.load_model("kuka")
    with pytest.raises(ValueError, match="unknown command mode 'torque'"):
        pamarm.load_model("festo", command="torque")


def test_field_offsets_verified_against_live_model(festo):
    data = mujoco.MjData(festo)
    pamarm.callbacks.verify_layout(festo, data)
    with pytest.raises(mjlayout.LayoutError, match=rf"mjData has no field 'no_such_field'.*MuJoCo {mujoco.__version__}"):
        mjlayout.offset("mjData", "no_such_field")


@pytest.mark.parametrize("rotated", [False, True])
@pytest.mark.parametrize("spacing", ["even", "uneven"])
def test_the_delayed_command_is_what_mj_readctrl_reads_on_even_and_uneven_histories(spacing, rotated):
    """The callbacks' reader guesses from the samples' spacing, and bisects where the guess fails.

    ``rotated``: the ring's newest sample in a slot of its middle, as stepping leaves it (so
    the reader's wrap-around is used). A sample taken within the reader's tolerance after
    the time asked is read as taken at it, where MuJoCo (tolerance 1e-15 s) reads the one
    before: so the 60 ms delay is 60 steps however ``time - delay`` rounds.
    """
    model = pamarm.load_model("festo", transport_delay=0.06)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    i = int(np.nonzero(model.actuator_history[:, 0] > 0)[0][0])
    nsample, dt = int(model.actuator_history[i, 0]), model.opt.timestep
    gaps = np.full(nsample, dt) if spacing == "even" else rng.uniform(0.2, 3.0, nsample) * dt
    times, values = 0.7 + np.cumsum(gaps), rng.normal(size=nsample)
    mujoco.mj_initCtrlHistory(model, data, i, times, values.reshape(nsample, 1))
    adr = model.actuator_historyadr[i]
    buffer = data.history[adr : adr + 2 + 2 * nsample]
    if rotated:
        newest = nsample // 3
        slots = (newest + 1 + np.arange(nsample)) % nsample  # oldest first
        buffer[2 + slots], buffer[2 + nsample + slots], buffer[1] = times, values, newest
    tolerance = 1e-6 * dt
    queries = np.concatenate([times, times + 0.5 * gaps, times - 1e-7, [times[0] - 1.0, times[-1] + 1.0]])
    for when in queries:
        theirs = mujoco.mj_readCtrl(model, data, i, when, np.zeros(1), 0)[0]
        assert pamarm.callbacks.delayed_ctrl(buffer, nsample, when, tolerance) == theirs, when
    for when, value in zip(times - 1e-12, values, strict=True):  # inside the tolerance: the sample itself
        assert pamarm.callbacks.delayed_ctrl(buffer, nsample, when, tolerance) == value, when


def test_model_carries_its_parameters(festo):
    meta = pamarm.model_params(pamarm.load_model("anh", command="muscle", payload_mass=1.5))
    assert meta["profile"] == "anh" and meta["command"] == "muscle"
    assert meta["values"]["payload_mass"] == 1.5 and meta["overrides"] == ["payload_mass"]


def test_rollout_of_differently_parameterised_models_in_threads_matches_each_solo():
    models = [
        pamarm.load_model("festo", pressure_lag=lag, payload_mass=mass)
        for lag, mass in ((0.04, 0.2), (0.12, 1.5), (0.06, 0.5), (0.2, 0.0))
    ]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial, expected = [], []
    controls = np.stack([_aprbs(600, 2, seed=20 + k, hold=90) for k in range(len(models))])
    for model, u in zip(models, controls, strict=True):
        data = mujoco.MjData(model)
        pamarm.reset_data(model, data)
        state0 = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state0, spec)
        initial.append(state0)
        with rollout.Rollout(nthread=0) as solo:
            states, _ = solo.rollout(model, data, state0[None], u[None])
        expected.append(states[0])
    datas = [mujoco.MjData(models[0]) for _ in range(2)]
    with rollout.Rollout(nthread=2) as pool:
        states, _ = pool.rollout(models, datas, np.array(initial), controls)
    assert np.array_equal(states, np.array(expected))
    assert not np.array_equal(expected[0], expected[1])
