"""The physics of one pneumatic muscle, as numba functions shared by the callbacks and Python.

Every function takes ``prm``, the actuator's parameter row (its layout is defined here,
its values filled by :mod:`pamarm.actuator_params`), and ``j``, the muscle's index inside the actuator.
Units: pressures in Pa (gauge), forces in N, lengths in m, contraction dimensionless,
times in s, voltages in V.
"""

from __future__ import annotations

import math

import numba

#: Atmospheric pressure [Pa]; muscle pressures are gauge pressures.
P_ATM = 101325.0

# The layout of an actuator's parameter row (``actuator_user``): shared slots, then
# MUSCLE_STRIDE slots per muscle. Filled by pamarm.actuator_params.pack.
_SHARED = (
    "magic", "n_muscles", "valve_flow", "u_neutral",
    "r", "L0", "eps0", "A0", "a", "b", "k", "eps_max",
    "hyst", "hyst_strain", "p_max", "tau",
    "c0", "c1", "w0",
    "p_supply", "c_rho", "b_crit", "u_span", "u_dead", "n_poly", "RT", "V_dead", "Vc", "cos2",
)
_PER_MUSCLE = ("s", "c", "p_bias", "p_gain", "u_center")
MAX_MUSCLES = 2

SLOT: dict[str, int] = {name: i for i, name in enumerate(_SHARED)}
MUSCLE0 = len(_SHARED)
MUSCLE_STRIDE = len(_PER_MUSCLE)
MUSCLE_SLOT: dict[str, int] = {name: i for i, name in enumerate(_PER_MUSCLE)}
NUSER = MUSCLE0 + MAX_MUSCLES * MUSCLE_STRIDE

# Slot indices as plain ints, which numba compiles in as constants.
_A0 = SLOT["A0"]
_L0 = SLOT["L0"]
_RT = SLOT["RT"]
_V_DEAD = SLOT["V_dead"]
_VC = SLOT["Vc"]
_A = SLOT["a"]
_B = SLOT["b"]
_B_CRIT = SLOT["b_crit"]
_C0 = SLOT["c0"]
_C1 = SLOT["c1"]
_C_RHO = SLOT["c_rho"]
_COS2 = SLOT["cos2"]
_EPS0 = SLOT["eps0"]
_EPS_MAX = SLOT["eps_max"]
_HYST = SLOT["hyst"]
_HYST_STRAIN = SLOT["hyst_strain"]
_K = SLOT["k"]
_N_POLY = SLOT["n_poly"]
_P_MAX = SLOT["p_max"]
_P_SUPPLY = SLOT["p_supply"]
_R = SLOT["r"]
_TAU = SLOT["tau"]
_U_DEAD = SLOT["u_dead"]
_U_SPAN = SLOT["u_span"]
_VALVE_FLOW = SLOT["valve_flow"]
_W0 = SLOT["w0"]
_M_C = MUSCLE_SLOT["c"]
_M_P_BIAS = MUSCLE_SLOT["p_bias"]
_M_P_GAIN = MUSCLE_SLOT["p_gain"]
_M_S = MUSCLE_SLOT["s"]
_M_U_CENTER = MUSCLE_SLOT["u_center"]


@numba.njit(cache=True, error_model="numpy")
def contraction(prm, j, q):
    """Contraction ratio eps = (L0 - L)/L0 of muscle ``j`` at joint angle ``q`` [rad]."""
    s = prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S]
    return prm[_EPS0] + s * prm[_R] * q / prm[_L0]


@numba.njit(cache=True, error_model="numpy")
def length(prm, eps):
    """Muscle length [m] at contraction ``eps``."""
    return prm[_L0] * (1.0 - eps)


@numba.njit(cache=True, error_model="numpy")
def contraction_rate(prm, j, qd):
    """d eps / dt [1/s] of muscle ``j`` at joint velocity ``qd`` [rad/s]."""
    s = prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S]
    return s * prm[_R] * qd / prm[_L0]


@numba.njit(cache=True, error_model="numpy")
def static_force(prm, p, eps):
    """Tondu-Lopez force [N] at gauge pressure ``p`` [Pa] and contraction ``eps``; 0 when slack."""
    if eps >= prm[_EPS_MAX] or p <= 0.0:
        return 0.0
    g = 1.0 - prm[_K] * eps
    return prm[_A0] * p * (prm[_A] * g * g - prm[_B])


@numba.njit(cache=True, error_model="numpy")
def tension(prm, p, z, eps):
    """Muscle tension [N]: static force less the Bouc-Wen braid friction, never pushing."""
    span = prm[_A0] * max(p, 0.0) * (prm[_A] - prm[_B])
    force = static_force(prm, p, eps) - prm[_HYST] * span * z
    return force if force > 0.0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def bouc_wen_rate(prm, z, eps_rate):
    """dz/dt of the Bouc-Wen state (n = 1, beta = gamma = 1/2, so |z| saturates at 1)."""
    x = eps_rate / prm[_HYST_STRAIN]
    sign = 1.0 if x * z > 0.0 else -1.0 if x * z < 0.0 else 0.0
    return x * (1.0 - abs(z) * (0.5 * sign + 0.5))


@numba.njit(cache=True, error_model="numpy")
def volume(prm, eps):
    """Chamber volume [m^3] at contraction ``eps``, dead volume included."""
    e = 1.0 - eps
    return prm[_V_DEAD] + prm[_VC] * e * (1.0 - prm[_COS2] * e * e)


@numba.njit(cache=True, error_model="numpy")
def volume_slope(prm, eps):
    """dV/d eps [m^3]."""
    e = 1.0 - eps
    return prm[_VC] * (3.0 * prm[_COS2] * e * e - 1.0)


@numba.njit(cache=True, error_model="numpy")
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


@numba.njit(cache=True, error_model="numpy")
def valve_openings(prm, j, u):
    """Openings [0, 1] of muscle ``j``'s flow valve at voltage ``u``: to the supply (fills), to the exhaust (vents).

    The spool's lap ``u_dead`` [V] sets the centre: positive (overlap, a deadband) closes
    both paths there; negative (underlap) leaves both partly open, so the pressure settles
    where filling and venting balance instead of integrating the voltage.
    """
    base = MUSCLE0 + j * MUSCLE_STRIDE
    x = prm[base + _M_C] * (u - prm[base + _M_U_CENTER]) / prm[_U_SPAN]
    lap = prm[_U_DEAD] / prm[_U_SPAN]
    fill = min(max((x - lap) / (1.0 - lap), 0.0), 1.0)
    vent = min(max((-x - lap) / (1.0 - lap), 0.0), 1.0)
    return fill, vent


@numba.njit(cache=True, error_model="numpy")
def commanded_pressure(prm, j, u):
    """Pressure [Pa] a regulator is asked for at voltage ``u``, saturated to [0, p_max]."""
    base = MUSCLE0 + j * MUSCLE_STRIDE
    p = prm[base + _M_P_BIAS] + prm[base + _M_P_GAIN] * prm[base + _M_C] * (u - prm[base + _M_U_CENTER])
    return min(max(p, 0.0), prm[_P_MAX])


@numba.njit(cache=True, error_model="numpy")
def pressure_rate(prm, j, u, p, eps, eps_rate):
    """dp/dt [Pa/s] of muscle ``j`` under (delayed) voltage ``u``."""
    if prm[_VALVE_FLOW] == 0.0:
        return (commanded_pressure(prm, j, u) - p) / prm[_TAU]
    fill, vent = valve_openings(prm, j, u)
    p_abs = p + P_ATM
    mdot = 0.0
    if fill > 0.0:
        mdot += fill * orifice_flow(prm, prm[_P_SUPPLY] + P_ATM, p_abs)
    if vent > 0.0:
        mdot -= vent * orifice_flow(prm, p_abs, P_ATM)
    v = volume(prm, eps)
    n = prm[_N_POLY]
    return n * prm[_RT] * mdot / v - n * p_abs / v * volume_slope(prm, eps) * eps_rate


@numba.njit(cache=True, error_model="numpy")
def bounded_rate(rate, x, low, high, dt):
    """``rate`` limited so that one explicit step of ``dt`` keeps ``x`` within [low, high]."""
    if x + dt * rate > high:
        return (high - x) / dt
    if x + dt * rate < low:
        return (low - x) / dt
    return rate


@numba.njit(cache=True, error_model="numpy")
def joint_torque(prm, j, t, qd):
    """Torque [N m] muscle ``j`` with tension ``t`` [N] puts on its joint, friction share included."""
    s = prm[MUSCLE0 + j * MUSCLE_STRIDE + _M_S]
    r = prm[_R]
    friction = math.tanh(qd / prm[_W0]) * (0.5 * prm[_C0] + prm[_C1] * r * t)
    return s * r * t - friction
