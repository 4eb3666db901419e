"""The physics of one pneumatic muscle, as numba functions shared by the callbacks and Python.

Every function takes ``prm``, the actuator's parameter row (its layout is defined here,
its values filled by :mod:`pamarm.actuator_params`), and ``j``, the muscle's index inside the actuator.
Units: pressures in Pa (gauge), forces in N, lengths in m, contraction dimensionless,
times in s, voltages in V.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: How every physics function here and in :mod:`pamarm.callbacks` is compiled: cached,
#: with numpy's error model, and inlined into its callers at numba's level. A called numba
#: function gets each array as a row of scalars and hands back an error status to check;
#: inlined, the callbacks run far fewer instructions per step (BENCHMARKS.md) and give
#: bitwise the same results. Inlined code takes its caller's error model, so every numba
#: caller of these uses numpy's too: nothing can raise inside MuJoCo.
physics_function = numba.njit(cache=True, error_model="numpy", inline="always")

#: Atmospheric pressure [Pa]; muscle pressures are gauge pressures.
P_ATM = 101325.0

# The layout of an actuator's parameter row (``actuator_user``): shared slots, then
# MUSCLE_STRIDE slots per muscle, then the shared slots of _TAIL. Filled by pamarm.actuator_params.pack.
_SHARED = (
    "magic",
    "n_muscles",
    "valve_kind",
    "u_neutral",
    "r",
    "L0",
    "eps0",
    "A0",
    "a",
    "b",
    "k",
    "eps_max",
    "f_el",
    "eps_el",
    "hyst_kind",
    "n_hyst",
    "hyst",
    "hyst_strain",
    "p_max",
    "tau",
    "c0",
    "c1",
    "partner",
    "p_supply",
    "c_rho",
    "b_crit",
    "u_span",
    "u_dead",
    "leak",
    "leak_span",
    "band",
    "n_poly",
    "RT",
    "V_dead",
    "Vc",
    "cos2",
)
#: ``valve_kind`` values: an ideal lag to the commanded pressure, a pressure regulator
#: (internal pressure loop around limited inlet and exhaust stages), a 5/3 proportional
#: directional valve.
VALVE_LAG, VALVE_REGULATOR, VALVE_FLOW = 0.0, 1.0, 2.0
#: ``hyst_kind`` values: no hysteresis, a Bouc-Wen state, Maxwell-slip elements.
HYST_OFF, HYST_BOUC_WEN, HYST_MAXWELL_SLIP = 0.0, 1.0, 2.0
_PER_MUSCLE = ("s", "c", "p_bias", "p_gain", "u_center")
MAX_MUSCLES = 2

#: Shared slots added after the muscles' block, so that no earlier slot moved: the valve's
#: transport delay [s].
_TAIL = ("delay",)

MUSCLE0 = len(_SHARED)
MUSCLE_STRIDE = len(_PER_MUSCLE)
MUSCLE_SLOT: dict[str, int] = {name: i for i, name in enumerate(_PER_MUSCLE)}
_TAIL0 = MUSCLE0 + MAX_MUSCLES * MUSCLE_STRIDE
SLOT: dict[str, int] = {name: i for i, name in enumerate(_SHARED)} | {name: _TAIL0 + i for i, name in enumerate(_TAIL)}
NUSER = _TAIL0 + len(_TAIL)

# Slot indices as plain ints, which numba compiles in as constants.
_A0 = SLOT["A0"]
_L0 = SLOT["L0"]
_RT = SLOT["RT"]
_V_DEAD = SLOT["V_dead"]
_VC = SLOT["Vc"]
_A = SLOT["a"]
_B = SLOT["b"]
_B_CRIT = SLOT["b_crit"]
_C1 = SLOT["c1"]
_C_RHO = SLOT["c_rho"]
_COS2 = SLOT["cos2"]
_EPS0 = SLOT["eps0"]
_EPS_MAX = SLOT["eps_max"]
_HYST = SLOT["hyst"]
_HYST_STRAIN = SLOT["hyst_strain"]
_K = SLOT["k"]
_F_EL = SLOT["f_el"]
_EPS_EL = SLOT["eps_el"]
_HYST_KIND = SLOT["hyst_kind"]
_N_HYST = SLOT["n_hyst"]
_N_POLY = SLOT["n_poly"]
_P_MAX = SLOT["p_max"]
_P_SUPPLY = SLOT["p_supply"]
_R = SLOT["r"]
_TAU = SLOT["tau"]
_U_DEAD = SLOT["u_dead"]
_U_SPAN = SLOT["u_span"]
_VALVE_KIND = SLOT["valve_kind"]
_LEAK = SLOT["leak"]
_LEAK_SPAN = SLOT["leak_span"]
_BAND = SLOT["band"]
_M_C = MUSCLE_SLOT["c"]
_M_P_BIAS = MUSCLE_SLOT["p_bias"]
_M_P_GAIN = MUSCLE_SLOT["p_gain"]
_M_S = MUSCLE_SLOT["s"]
_M_U_CENTER = MUSCLE_SLOT["u_center"]


@physics_function
def contraction(prm, j, q):
    """Contraction ratio eps = (L0 - L)/L0 of muscle ``j`` at joint angle ``q`` [rad]."""
    s = prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S]
    return prm[_EPS0] + s * prm[_R] * q / prm[_L0]


@physics_function
def length(prm, eps):
    """Muscle length [m] at contraction ``eps``."""
    return prm[_L0] * (1.0 - eps)


@physics_function
def contraction_rate(prm, j, qd):
    """d eps / dt [1/s] of muscle ``j`` at joint velocity ``qd`` [rad/s]."""
    s = prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S]
    return s * prm[_R] * qd / prm[_L0]


@physics_function
def one_minus_exp(x):
    """``1 - exp(-x)`` for ``x >= 0`` to 2e-15 relative, at a fraction of ``expm1``'s cost.

    Below 0.125 (where the regulator's and the lag's steps fall) a ten-term series, its
    truncation error under 1e-16 relative; above it ``1 - exp(-x)``, whose rounding error of
    one ulp of 1 is then at most 2e-15 relative. The callbacks evaluate this for every
    muscle at every step, where libm's ``expm1`` was their most expensive call and ``exp``
    the next.
    """
    if x < 0.125:
        c = x * (1.0 / 3628800.0)
        c = x * (1.0 / 362880.0 - c)
        c = x * (1.0 / 40320.0 - c)
        c = x * (1.0 / 5040.0 - c)
        c = x * (1.0 / 720.0 - c)
        c = x * (1.0 / 120.0 - c)
        c = x * (1.0 / 24.0 - c)
        c = x * (1.0 / 6.0 - c)
        c = x * (0.5 - c)
        return x * (1.0 - c)
    return 1.0 - math.exp(-x)


@physics_function
def static_force(prm, p, eps):
    """Static force [N] at gauge pressure ``p`` [Pa] and contraction ``eps``; 0 when slack.

    Tondu-Lopez's braid force less the membrane's elastic resistance to contraction:
    ``pi r0^2 p [a (1 - k eps)^2 - b] - f_el (1 - exp(-eps / eps_el))`` (linear in eps
    when stretched, eps < 0). The membrane term does not scale with pressure, so the
    stroke (where the force reaches zero) grows with pressure, as FESTO's curves show.
    Past ``eps_max`` (the muscle's stroke limit) it pulls no more.
    """
    if eps >= prm[_EPS_MAX]:
        return 0.0
    g = 1.0 - prm[_K] * eps
    braid = prm[_A0] * max(p, 0.0) * (prm[_A] * g * g - prm[_B])
    x = eps / prm[_EPS_EL]
    membrane = prm[_F_EL] * (one_minus_exp(x) if x > 0.0 else x)
    force = braid - membrane
    return force if force > 0.0 else 0.0


@physics_function
def tension(prm, p, h, eps):
    """Muscle tension [N]: static force less the braid friction, never pushing.

    ``h`` in [-1, 1] is the hysteresis state as a share of its largest force (the Bouc-Wen
    state, or the Maxwell-slip elements' force over their sum of slip forces; see
    :func:`hysteresis_share`); the braid friction is ``hyst * pi r0^2 p (a - b) * h``.
    """
    span = prm[_A0] * max(p, 0.0) * (prm[_A] - prm[_B])
    force = static_force(prm, p, eps) - prm[_HYST] * span * h
    return force if force > 0.0 else 0.0


@physics_function
def states_per_muscle(prm):
    """act entries of one muscle: its pressure, then its hysteresis states."""
    return 1 + int(prm[_N_HYST])


@physics_function
def slip_strain(prm, i):
    """Slip strain [-] of Maxwell-slip element ``i``: evenly spread up to ``hyst_strain``."""
    return prm[_HYST_STRAIN] * (i + 1) / prm[_N_HYST]


@physics_function
def hysteresis_share(prm, act, k):
    """The hysteresis state of the muscle whose states start at ``act[k]``, in [-1, 1].

    Bouc-Wen: its state z. Maxwell-slip: the elements' force over their total slip force.
    Every element has the same stiffness, so element ``i``'s force is proportional to its
    deflection ``act[k + 1 + i]`` (within +-its slip strain).
    """
    if prm[_HYST_KIND] != HYST_MAXWELL_SLIP:
        return act[k + 1]
    n = int(prm[_N_HYST])
    total = 0.0
    for i in range(n):
        total += act[k + 1 + i]
    return total / (prm[_HYST_STRAIN] * 0.5 * (n + 1))


@physics_function
def hysteresis_rates(prm, act, k, eps_rate, dt, act_dot):
    """Write the rates of the hysteresis states of the muscle whose states start at ``act[k]``.

    Maxwell-slip: each element follows the contraction until it reaches its slip strain,
    then slides (its deflection stays there while the motion continues); the bounded rate
    makes that saturation exact for the explicit step.
    """
    if prm[_HYST_KIND] == HYST_MAXWELL_SLIP:
        for i in range(int(prm[_N_HYST])):
            limit = slip_strain(prm, i)
            act_dot[k + 1 + i] = bounded_rate(eps_rate, act[k + 1 + i], -limit, limit, dt)
    else:
        act_dot[k + 1] = bounded_rate(bouc_wen_rate(prm, act[k + 1], eps_rate), act[k + 1], -1.0, 1.0, dt)


@physics_function
def bouc_wen_rate(prm, z, eps_rate):
    """dz/dt of the Bouc-Wen state (n = 1, beta = gamma = 1/2, so |z| saturates at 1)."""
    x = eps_rate / prm[_HYST_STRAIN]
    return x * (1.0 - abs(z)) if x * z > 0.0 else x


@physics_function
def volume(prm, eps):
    """Chamber volume [m^3] at contraction ``eps``, dead volume included."""
    e = 1.0 - eps
    return prm[_V_DEAD] + prm[_VC] * e * (1.0 - prm[_COS2] * e * e)


@physics_function
def volume_slope(prm, eps):
    """dV/d eps [m^3]."""
    e = 1.0 - eps
    return prm[_VC] * (3.0 * prm[_COS2] * e * e - 1.0)


@physics_function
def orifice_flow(prm, p_up, p_down):
    """Mass flow [kg/s] of a fully open valve from absolute ``p_up`` to ``p_down`` [Pa] (ISO 6358)."""
    if p_up <= p_down:
        return 0.0
    ratio = p_down / p_up
    b = prm[_B_CRIT]
    if ratio <= b:
        return prm[_C_RHO] * p_up
    x = (ratio - b) / (1.0 - b)
    return prm[_C_RHO] * p_up * math.sqrt(1.0 - x * x)


#: The 5/3 valve's flow characteristic: the share of its nominal flow through the active path
#: (6 -> 5 bar) at spool positions x = 0, 0.05, ..., 1 (voltage from the centre over
#: ``valve_span``). FESTO's MPYE curve, the mean of its two sides (1->2 and 1->4) as two
#: digitisations give them; see docs/valve-data.md. Flat near the centre, where the
#: spool's lands still overlap.
FLOW_CURVE_STEP = 0.05
FLOW_CURVE_Q = np.array(
    [
        0.0,
        0.0073,
        0.0368,
        0.0768,
        0.1311,
        0.1942,
        0.2640,
        0.3302,
        0.3960,
        0.4575,
        0.5138,
        0.5819,
        0.6411,
        0.6902,
        0.7390,
        0.7873,
        0.8340,
        0.8800,
        0.9245,
        0.9644,
        1.0,
    ]
)


@physics_function
def flow_characteristic(x):
    """Opening [0, 1] of the active path at spool position ``x`` in [0, 1] (:data:`FLOW_CURVE_Q`, linear between)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    position = x / FLOW_CURVE_STEP
    i = int(position)
    return FLOW_CURVE_Q[i] + (FLOW_CURVE_Q[i + 1] - FLOW_CURVE_Q[i]) * (position - i)


@physics_function
def valve_openings(prm, j, u):
    """Openings [0, 1] of muscle ``j``'s port of the 5/3 valve at voltage ``u``: to the supply (fills), to the exhaust (vents).

    Each path is its centre leakage ``leak`` (a share of the full opening), which closes
    linearly over ``leak_span`` of spool travel as the spool moves away from that path,
    plus the rest of the opening along the valve's flow characteristic. So at the centre
    both paths leak and the pressure settles where filling and venting balance; a spool
    overlap ``u_dead`` [V] shifts the characteristic outwards.
    """
    base = MUSCLE0 + j * MUSCLE_STRIDE
    x = prm[base + _M_C] * (u - prm[base + _M_U_CENTER]) / prm[_U_SPAN]
    x = min(max(x, -1.0), 1.0)
    lap = prm[_U_DEAD] / prm[_U_SPAN]
    leak = prm[_LEAK]
    main = flow_characteristic((abs(x) - lap) / (1.0 - lap)) * (1.0 - leak)
    closing = min(abs(x) / prm[_LEAK_SPAN], 1.0)
    if x >= 0.0:
        return leak + main, leak * (1.0 - closing)
    return leak * (1.0 - closing), leak + main


@physics_function
def commanded_pressure(prm, j, u):
    """Pressure [Pa] a regulator is asked for at voltage ``u``, saturated to [0, p_max]."""
    base = MUSCLE0 + j * MUSCLE_STRIDE
    p = prm[base + _M_P_BIAS] + prm[base + _M_P_GAIN] * prm[base + _M_C] * (u - prm[base + _M_U_CENTER])
    return min(max(p, 0.0), prm[_P_MAX])


@physics_function
def lag_rate_factor(prm, dt):
    """``(1 - exp(-dt / tau)) / dt`` [1/s]: the ideal lag's exact step over ``dt`` [s] as a rate factor."""
    return one_minus_exp(dt / prm[_TAU]) / dt


@physics_function
def chamber_rate(prm, mdot, p_abs, eps, eps_rate):
    """dp/dt [Pa/s] of a chamber at absolute pressure ``p_abs`` [Pa] with net inflow ``mdot`` [kg/s].

    Polytropic air in the muscle's volume (its contraction's plus the dead volume): the
    inflow raises the pressure, the muscle's own growth in volume lowers it.
    """
    v = volume(prm, eps)
    return prm[_N_POLY] * prm[_RT] * mdot / v - expansion_rate(prm, p_abs, v, eps, eps_rate)


@physics_function
def expansion_rate(prm, p_abs, v, eps, eps_rate):
    """The pressure drop rate [Pa/s] from the chamber's own growth: ``n p / V dV/dt``, ``v`` its volume [m^3]."""
    return prm[_N_POLY] * p_abs / v * volume_slope(prm, eps) * eps_rate


@physics_function
def regulator_rate(prm, j, u, p, eps, eps_rate, dt):
    """dp/dt [Pa/s] of muscle ``j`` behind a proportional pressure regulator commanded ``u`` [V].

    The regulator's internal controller opens its inlet stage (from the supply) or its
    exhaust stage in proportion to the pressure error, fully at an error of ``band`` [Pa];
    each stage is an ISO 6358 orifice of the regulator's size. So small steps are set by
    the loop gain and large ones by the stages' flow, and the pressure dips while the
    muscle's volume grows faster than the stage can fill it. Within the proportional
    band the loop's first-order approach to the setpoint is stepped exactly over ``dt``
    [s] (its rate frozen over the step), so no loop gain makes the step unstable or
    overshoot, and its accuracy does not depend on the time step.
    """
    error = commanded_pressure(prm, j, u) - p
    p_abs = p + P_ATM
    full = orifice_flow(prm, prm[_P_SUPPLY] + P_ATM, p_abs) if error >= 0.0 else -orifice_flow(prm, p_abs, P_ATM)
    v = volume(prm, eps)
    n_rt = prm[_N_POLY] * prm[_RT]
    span = abs(error) / prm[_BAND]
    if span < 1.0:
        gain = n_rt * abs(full) / (v * prm[_BAND])  # 1/s: the loop's rate near the setpoint
        valve = one_minus_exp(gain * dt) * error / dt
    else:
        valve = n_rt * full / v
        if abs(valve) * dt > abs(error):
            valve = error / dt
    return valve - expansion_rate(prm, p_abs, v, eps, eps_rate)


@physics_function
def flow_valve_rate(prm, j, u, p, eps, eps_rate):
    """dp/dt [Pa/s] of muscle ``j`` on its port of a 5/3 proportional directional valve at ``u`` [V]."""
    fill, vent = valve_openings(prm, j, u)
    p_abs = p + P_ATM
    mdot = 0.0
    if fill > 0.0:
        mdot += fill * orifice_flow(prm, prm[_P_SUPPLY] + P_ATM, p_abs)
    if vent > 0.0:
        mdot -= vent * orifice_flow(prm, p_abs, P_ATM)
    return chamber_rate(prm, mdot, p_abs, eps, eps_rate)


@physics_function
def pressure_rate(prm, j, u, p, eps, eps_rate, dt, lag_factor):
    """dp/dt [Pa/s] of muscle ``j`` under (delayed) voltage ``u``, for the actuator's valve kind.

    ``lag_factor`` is :func:`lag_rate_factor` for the step (used by the ideal lag only):
    the lag is integrated exactly over the step, so its accuracy does not depend on the
    time step ``dt`` [s].
    """
    kind = prm[_VALVE_KIND]
    if kind == VALVE_REGULATOR:
        return regulator_rate(prm, j, u, p, eps, eps_rate, dt)
    if kind == VALVE_FLOW:
        return flow_valve_rate(prm, j, u, p, eps, eps_rate)
    return (commanded_pressure(prm, j, u) - p) * lag_factor


@physics_function
def bounded_rate(rate, x, low, high, dt):
    """``rate`` limited so that one explicit step of ``dt`` keeps ``x`` within [low, high]."""
    if x + dt * rate > high:
        return (high - x) / dt
    if x + dt * rate < low:
        return (low - x) / dt
    return rate


@physics_function
def joint_torque(prm, j, t):
    """Torque [N m] muscle ``j`` with tension ``t`` [N] puts on its joint."""
    return prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S] * prm[_R] * t


@physics_function
def friction_share(prm, t):
    """Coulomb friction [N m] that a muscle of tension ``t`` [N] adds to its joint: c1 r t."""
    return prm[_C1] * prm[_R] * t
