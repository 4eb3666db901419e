"""The muscle's static force, pressure dynamics, hysteresis and friction, on the real model."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pamarm
from pamarm import muscle
from pamarm.actuator_params import SLOT
from pamarm.model import model_params
from pamarm.response import step_response


def test_static_force_matches_festo_datasheet(festo):
    prm = festo.actuator_user[0]
    force = muscle.tension(prm, 600e3, 0.0, 0.0)
    assert abs(force - 1500.0) <= 0.10 * 1500.0
    eps_max = prm[SLOT["eps_max"]]
    assert eps_max == pytest.approx(0.25)
    assert muscle.tension(prm, 600e3, 0.0, eps_max) == 0.0
    assert muscle.tension(prm, 600e3, 0.0, eps_max + 0.05) == 0.0  # slack: a muscle never pushes


def test_force_rises_with_pressure_and_falls_with_contraction(festo):
    prm = festo.actuator_user[0]
    by_pressure = [muscle.tension(prm, p, 0.0, 0.1) for p in (1e5, 2e5, 4e5, 6e5)]
    by_contraction = [muscle.tension(prm, 4e5, 0.0, e) for e in (0.0, 0.05, 0.1, 0.2)]
    assert np.all(np.diff(by_pressure) > 0)
    assert np.all(np.diff(by_contraction) < 0)
    assert muscle.tension(prm, 0.0, 0.0, 0.1) == 0.0


@pytest.mark.parametrize("profile", ["festo", "anh"])
@pytest.mark.parametrize("command", ["joint", "muscle"])
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.5, 4.0))
def test_pressures_stay_within_regulator_range(profile, command, seed, scale):
    model = _model(profile, command)
    values = pamarm.model_params(model)["values"]
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    middle, half = (low + high) / 2, (high - low) / 2
    rng = np.random.default_rng(seed)
    controls = middle + scale * half * rng.uniform(-1, 1, size=(150, model.nu))  # often out of range
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    p_max = values["supply_pressure"] if values["valve"] == "flow" else values["p_max"]
    for u in controls:
        data.ctrl[:] = u
        mujoco.mj_step(model, data, nstep=5)
        state = pamarm.read_state(model, data)
        pressures = np.array([state[k] for k in ("p1a", "p1b", "p2a", "p2b")])
        assert np.all(pressures >= 0.0) and np.all(pressures <= p_max), pressures


_MODELS: dict[tuple[str, str], mujoco.MjModel] = {}


def _model(profile: str, command: str) -> mujoco.MjModel:
    if (profile, command) not in _MODELS:
        _MODELS[profile, command] = pamarm.load_model(profile, command=command)
    return _MODELS[profile, command]


@pytest.mark.parametrize("joint", [1, 2])
def test_steady_state_angle_rises_monotonically_with_voltage(festo, joint):
    finals = []
    for volts in (-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0):
        response = step_response(festo, joint, volts, duration=5.0, step_time=0.0)
        finals.append(response.signals[f"q{joint}"][-1])
    assert np.all(np.diff(finals) > math.radians(1.0)), np.degrees(finals)
    assert finals[3] == pytest.approx(0.0, abs=1e-9)


def test_the_5_3_valve_leaks_at_its_centre_and_follows_its_flow_curve(anh):
    prm = anh.actuator_user[0]
    leak = model_params(anh)["values"]["valve_leakage"]
    fill, vent = muscle.valve_openings(prm, 0, 5.0)
    assert fill == vent == pytest.approx(leak)  # both paths leak at the centre
    openings = np.array([muscle.valve_openings(prm, 0, u) for u in np.linspace(0.0, 10.0, 201)])
    assert np.all((openings >= 0.0) & (openings <= 1.0))
    assert np.all(np.diff(openings[:, 0]) >= 0.0) and np.all(np.diff(openings[:, 1]) <= 0.0)  # monotonic
    assert muscle.valve_openings(prm, 0, 10.0) == pytest.approx((1.0, 0.0))
    # the active path follows the tabulated characteristic beyond the leakage
    for i, q in enumerate(muscle.FLOW_CURVE_Q):
        x = i * muscle.FLOW_CURVE_STEP
        assert muscle.valve_openings(prm, 0, 5.0 + 5.0 * x)[0] == pytest.approx(leak + (1.0 - leak) * q)


def test_the_anh_arm_has_a_steady_angle_for_each_voltage_near_the_centre(anh):
    # a 5/3 valve with centre leakage self-regulates: each voltage has its own pressures and angle
    volts = (4.3, 4.65, 5.0, 5.35, 5.7)
    finals = [step_response(anh, 1, v, duration=20.0, step_time=0.0).signals for v in volts]
    angles = np.degrees([f["q1"][-1] for f in finals])
    assert np.all(np.diff(angles) > 5.0), angles
    for f in finals:
        assert abs(f["qd1"][-1]) < 1e-4
        for name in ("p1a", "p1b"):
            assert 5e3 < f[name][-1] < 600e3 - 5e3, (name, f[name][-1])


def test_a_zero_leakage_spool_makes_the_angle_integrate_the_voltage():
    # without centre leakage the pressure integrates the voltage: small and large steps end alike
    model = pamarm.load_model("anh", valve_leakage=0.0)
    finals = [np.degrees(step_response(model, 1, v, duration=20.0, step_time=0.0).signals["q1"][-1]) for v in (5.7, 6.5)]
    assert abs(finals[0] - finals[1]) < 5.0 and finals[0] > 30.0, finals


def test_pressure_step_shows_documented_delay_and_lag():
    for delay, lag in ((0.06, 0.06), (0.03, 0.15)):
        model = pamarm.load_model("festo", valve="lag", transport_delay=delay, pressure_lag=lag, sample_period=0.001)
        # the callbacks read the ctrl history ``delay`` back; MuJoCo's own delay is 0
        assert np.all(model.actuator_delay == 0) and np.all(model.actuator_user[:, SLOT["delay"]] == delay)
        assert np.all(model.actuator_history[:, 0] > delay / model.opt.timestep)
        response = step_response(model, 1, 6.0, duration=1.5, step_time=0.5)
        assert response.dead_time("p1a", share=1e-3) == pytest.approx(delay, abs=0.002)
        # first order: 63.2 % of the change one time constant after the dead time
        assert response.rise_time("p1a") == pytest.approx(delay + lag, rel=0.05)
        assert response.signals["p1a"][-1] == pytest.approx(300e3 + 6 * 37.5e3, rel=1e-3)


def test_actuators_whose_rows_have_another_layout_are_left_alone():
    """A row of another length (an older pamarm's layout) is not misread: its actuator does nothing."""
    spec = pamarm.model.build_spec("festo")
    spec.nuser_actuator = muscle.NUSER - 1
    for actuator in spec.actuators:
        actuator.userdata = list(actuator.userdata)[: muscle.NUSER - 1]
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    start = data.act.copy()
    data.ctrl[:] = [8.0, -8.0]
    mujoco.mj_step(model, data, nstep=500)
    assert np.array_equal(data.act, start) and np.all(data.actuator_force == 0.0)
    same = pamarm.load_model("festo")  # the same arm in this layout moves
    data = mujoco.MjData(same)
    pamarm.reset_data(same, data)
    data.ctrl[:] = [8.0, -8.0]
    mujoco.mj_step(same, data, nstep=500)
    assert np.abs(data.act - start).max() > 1e4 and np.abs(data.actuator_force).max() > 1.0


def test_positive_voltage_turns_each_joint_positive(festo, anh):
    for model, volts in ((festo, 3.0), (anh, 5.4)):
        for joint in (1, 2):
            response = step_response(model, joint, volts, duration=2.0, step_time=0.2)
            assert response.signals[f"q{joint}"][-1] > math.radians(2.0)


@pytest.mark.parametrize("command", ["joint", "muscle"])
def test_friction_grows_with_cocontraction_in_the_joints_friction_row(command):
    model = pamarm.load_model("festo", command=command)
    values = pamarm.model_params(model)["values"]
    data = mujoco.MjData(model)
    levels = []
    for volts in (1.0, 5.0, 9.0):  # per muscle: 60 / 300 / 540 kPa; per joint: the same on both
        mujoco.mj_resetData(model, data)
        stride = model.actuator_actnum[0] // (2 if command == "joint" else 1)
        data.act[0::stride] = 60e3 * volts
        mujoco.mj_forward(model, data)
        state = pamarm.read_state(model, data)
        rows = [r for r in range(data.nefc) if data.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF]
        by_dof = {int(data.efc_id[r]): data.efc_frictionloss[r] for r in rows}
        for joint in (1, 2):
            expected = values["friction_static"] + values["friction_cocontraction"] * values["sprocket_radius"] * (
                state[f"F{joint}a"] + state[f"F{joint}b"]
            )
            assert by_dof[joint - 1] == pytest.approx(expected, rel=1e-12)
        levels.append(by_dof[0])
    assert np.all(np.diff(levels) > 0), levels


def test_friction_holds_a_joint_below_its_level_and_lets_it_slide_above():
    model = pamarm.load_model("festo", hysteresis=False)
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    mujoco.mj_step(model, data, nstep=500)
    level = next(
        data.efc_frictionloss[r]
        for r in range(data.nefc)
        if data.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF and data.efc_id[r] == 1
    )
    start = data.qpos[1]
    data.qfrc_applied[1] = 0.9 * level  # stiction: the elbow does not move at all
    mujoco.mj_step(model, data, nstep=500)
    assert abs(data.qpos[1] - start) < 1e-5 and abs(data.qvel[1]) < 1e-4
    data.qfrc_applied[1] = 1.5 * level + 0.5
    mujoco.mj_step(model, data, nstep=500)
    assert data.qpos[1] - start > math.radians(0.5)


def test_per_muscle_mode_exposes_four_inputs_and_cocontraction(festo):
    model = _model("festo", "muscle")
    assert model.nu == 4
    data = mujoco.MjData(model)
    pamarm.reset_data(model, data)
    data.ctrl[:] = [8.0, 8.0, 5.0, 5.0]  # joint 1 stiffened symmetrically: it stays put
    mujoco.mj_step(model, data, nstep=3000)
    state = pamarm.read_state(model, data)
    assert state["p1a"] == pytest.approx(480e3) and state["p1b"] == pytest.approx(480e3)
    assert abs(state["q1"]) < 1e-6
    assert {"u1a", "u1b", "u2a", "u2b", "L1a", "F2b"} <= set(state)
    data.ctrl[:] = [8.0, 2.0, 5.0, 5.0]
    mujoco.mj_step(model, data, nstep=3000)
    assert pamarm.read_state(model, data)["q1"] > math.radians(5)


def test_non_finite_voltage_is_flagged_and_the_valve_holds_neutral(festo):
    data = mujoco.MjData(festo)
    pamarm.reset_data(festo, data)
    data.ctrl[:] = [float("nan"), float("inf")]
    mujoco.mj_step(festo, data, nstep=300)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number > 0
    assert np.all(np.isfinite(data.act)) and np.all(np.isfinite(data.qpos))
    state = pamarm.read_state(festo, data)
    assert state["p1a"] == pytest.approx(300e3) and state["p2b"] == pytest.approx(300e3)


@given(st.one_of(st.floats(0.0, 0.125), st.floats(0.1249, 0.1251), st.floats(0.125, 50.0), st.floats(5e-324, 1e-300)))
def test_one_minus_exp_agrees_with_expm1(x):
    """The callbacks' cheap 1 - exp(-x) is expm1's value to 2e-15 relative, series and exp branches alike."""
    exact = -math.expm1(-x)
    assert muscle.one_minus_exp(x) == pytest.approx(exact, rel=2e-15, abs=0.0)
