"""The compiled MuJoCo callbacks that run every PAM actuator, and their installation.

``mjcb_act_dyn`` integrates each muscle's states (pressure, hysteresis states) in
``mjData.act``; ``mjcb_act_bias`` returns the actuator's force from them and sets the
joint's Coulomb friction level, which grows with the muscles' tensions, in MuJoCo's
friction-loss constraint row of that joint (``efc_frictionloss``): MuJoCo's solver then
applies that friction implicitly, with exact stiction. This needs MuJoCo's constraint
islands off (``load_model`` sets ``mjDSBL_ISLAND``), because the island solver works on a
copy of the rows made before the actuators are computed. Both are numba
``cfunc``s installed through their ctypes pointers, so MuJoCo calls machine code without
the GIL (a Python callable would take it on every call and break model compilation, MuJoCo
issue #1014). They are compiled with numpy's error model, so no input can make them raise
inside MuJoCo. They keep no state of their own: parameters come from
``mjModel.actuator_user`` and states from ``mjData.act``, so they serve every model in the
process, in any thread. Actuators that are not pamarm's (no magic number, or rows of another
length than this version's layout) are left alone.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import sys
from pathlib import Path

import mujoco
import numba
import numpy as np
from numba import carray, types

from pamarm import actuator_params, mjlayout, muscle, pointers
from pamarm.actuator_params import MAGIC, SLOT
from pamarm.muscle import NUSER, physics_function
from pamarm.pointers import address, f64_at, f64_field, f64_ptr, f64_span, i32_at, i32_field, i32_ptr, i64_ptr

MODEL_FIELDS = (
    "actuator_user",
    "actuator_ctrladr",
    "actuator_actadr",
    "actuator_outadr",
    "actuator_gear",
    "actuator_history",
    "actuator_historyadr",
    "actuator_trnid",
    "jnt_dofadr",
    "dof_frictionloss",
)
DATA_FIELDS = ("ctrl", "act", "act_dot", "actuator_length", "actuator_velocity", "history")
#: Constraint arrays, allocated per step: checked on data after ``mj_forward``.
CONSTRAINT_FIELDS = ("efc_type", "efc_id", "efc_frictionloss", "efc_diagA", "efc_R", "efc_D")


_N_MUSCLES = SLOT["n_muscles"]
_P_MAX = SLOT["p_max"]
_U_NEUTRAL = SLOT["u_neutral"]
_PARTNER = SLOT["partner"]
_VALVE_KIND = SLOT["valve_kind"]
_DELAY = SLOT["delay"]
_SIGNATURE = types.float64(types.voidptr, types.voidptr, types.intc)
_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)


_MODEL_OFFSETS = (
    "actuator_user",
    "nuser_actuator",
    "actuator_ctrladr",
    "actuator_actadr",
    "actuator_outadr",
    "actuator_gear",
    "actuator_history",
    "actuator_historyadr",
    "opt.timestep",
    "actuator_trnid",
    "jnt_dofadr",
    "dof_frictionloss",
)
_DATA_OFFSETS = (
    "time",
    "ctrl",
    "act",
    "act_dot",
    "actuator_length",
    "actuator_velocity",
    "history",
    "nefc",
    "efc_type",
    "efc_id",
    "efc_frictionloss",
    "efc_diagA",
    "efc_R",
    "efc_D",
)
_NAMES = _MODEL_OFFSETS + _DATA_OFFSETS
# Positions in the offsets tuple, as plain ints for numba.
_O_CTRLADR = _NAMES.index("actuator_ctrladr")
_O_HISTORY, _O_HISTORYADR = _NAMES.index("actuator_history"), _NAMES.index("actuator_historyadr")
_O_TIMESTEP, _O_TIME = _NAMES.index("opt.timestep"), _NAMES.index("time")
_O_CTRL, _O_DHISTORY = _NAMES.index("ctrl"), _NAMES.index("history")
_O_TRNID, _O_DOFADR = _NAMES.index("actuator_trnid"), _NAMES.index("jnt_dofadr")
_O_FRICTIONLOSS, _O_NEFC = _NAMES.index("dof_frictionloss"), _NAMES.index("nefc")
_O_EFC_TYPE, _O_EFC_ID = _NAMES.index("efc_type"), _NAMES.index("efc_id")
_O_EFC_FRICTIONLOSS = _NAMES.index("efc_frictionloss")
_O_EFC_DIAG, _O_EFC_R, _O_EFC_D = _NAMES.index("efc_diagA"), _NAMES.index("efc_R"), _NAMES.index("efc_D")
#: Impedance of the joints' friction rows, set by the callback: stiffer than solimp's cap
#: (0.9999), as a held joint creeps at (1 - d) timeconst / 2 times its unbalanced
#: acceleration. Not stiffer still: at 1 - 1e-5 a held joint slips now and then under
#: MuJoCo 4.1 (1.3e-4 rad/s, measured), and at 1 - 1e-6 the solver's tolerance stops it
#: short and its velocity wanders.
STICTION_IMPEDANCE = 0.99995


def _offsets() -> tuple[int, ...]:
    return tuple(mjlayout.offset("mjModel", f) for f in _MODEL_OFFSETS) + tuple(
        mjlayout.offset("mjData", f) for f in _DATA_OFFSETS
    )


def _source_stamp() -> int:
    """A hash of the physics sources, so a cached compile never outlives an edit of them."""
    digest = hashlib.sha256(mujoco.__version__.encode())
    for module in (muscle, actuator_params, pointers, sys.modules[__name__]):
        digest.update(Path(module.__file__).read_bytes())
    return int.from_bytes(digest.digest()[:7], "little") + 1


@physics_function
def delayed_slot(buffer, nsample, when, tolerance):
    """Slot of the zero-order-hold sample of one actuator's MuJoCo ctrl history at time ``when`` [s].

    ``buffer`` is the actuator's slice of ``mjData.history``: a user slot, the index of
    the newest sample, then ``nsample`` times and ``nsample`` values, a ring in time order.
    Returns the slot (0 to ``nsample - 1``) of the newest sample taken at or before ``when +
    tolerance`` [s] (the oldest when all are later): ``mj_readCtrl``'s zero-order hold, which
    the model checks at load time, except within the tolerance. MuJoCo's own is 1e-15 s, so
    where ``time - delay`` rounds to just before a sample's time (about half the steps) it
    reads the sample before; with ``tolerance`` a fraction of the step, a delay of a whole
    number of steps is always that many steps. Found where the samples' spacing puts it (the
    history of a model stepped at a fixed step is evenly spaced), checked there, and by
    bisection where that guess fails, instead of MuJoCo's slower general lookup.
    """
    newest = int(buffer[1])
    times = 2  # where the times start in the buffer
    limit = when + tolerance
    t_newest = buffer[times + newest]
    if t_newest <= limit:
        return newest
    oldest = newest + 1 if newest + 1 < nsample else 0
    if buffer[times + oldest] > limit:
        return oldest
    previous = newest - 1 if newest > 0 else nsample - 1
    spacing = t_newest - buffer[times + previous]
    steps_back = (t_newest - limit) / spacing if spacing > 0.0 else math.inf
    if steps_back < nsample:
        back = math.ceil(steps_back)  # samples back from the newest, >= 1 as the newest is later
        k = newest - back if newest >= back else newest - back + nsample
        after = k + 1 if k + 1 < nsample else 0
        if buffer[times + k] <= limit < buffer[times + after]:
            return k
    low, high = 0, nsample - 1  # logical indices from oldest: time(low) <= limit < time(high)
    while high - low > 1:
        mid = (low + high) >> 1
        k = oldest + mid
        if k >= nsample:
            k -= nsample
        if buffer[times + k] <= limit:
            low = mid
        else:
            high = mid
    k = oldest + low
    return k - nsample if k >= nsample else k


@physics_function
def delayed_ctrl(buffer, nsample, when, tolerance):
    """Zero-order-hold read of one actuator's MuJoCo ctrl history at time ``when`` [s]: the
    value at :func:`delayed_slot`."""
    return buffer[2 + nsample + delayed_slot(buffer, nsample, when, tolerance)]


@physics_function
def delayed_ctrl_window(buffer, nsample, start, dt, tolerance, before):
    """The commands a valve behind a transport delay sees over one physics step of ``dt`` [s].

    ``start`` [s] is the step's time minus the delay, so the step sees the zero-order-hold
    ctrl history over ``[start, start + dt]``, and ``before`` before time 0 (no command has
    come through the delay yet). Returns ``(first, last, share)``: the command at the
    window's start, the one at its end, and the share of the step [0-1] that sees ``last``
    (from the newest sample inside the window, or from time 0, to the end). Where the delay
    is a whole number of steps one sample fills the window: ``(u, u, 0.0)`` with ``u`` what
    :func:`delayed_ctrl` reads at ``start``. Otherwise a command that came through the delay
    inside the step counts for the part of the step after it, so the delay acts to a fraction
    of a step instead of rounded up to whole steps. Samples within ``tolerance`` [s] of the
    window's ends count as at its ends; of two or more samples inside the window (a history
    spaced closer than the step) the last one counts. Samples from before time 0 (MuJoCo's
    reset fills the history with them) are not commands: a window that ends before the
    first command of time 0 or later sees ``before`` alone.
    """
    end = start + dt
    if end <= tolerance:
        return before, before, 0.0
    times, values = 2, 2 + nsample
    k_end = delayed_slot(buffer, nsample, end - 2.0 * tolerance, tolerance)
    last, t_last = buffer[values + k_end], buffer[times + k_end]
    if start <= -tolerance:  # the window straddles time 0
        if t_last < -tolerance:
            return before, before, 0.0  # no command of time 0 or later recorded yet
        return before, last, min(max((end - max(t_last, 0.0)) / dt, 0.0), 1.0)
    if t_last <= start + tolerance:
        return last, last, 0.0  # the common case: one sample fills the window
    k_start = delayed_slot(buffer, nsample, start, tolerance)
    if k_start == k_end:  # every sample is later than the window: the oldest holds it all
        return last, last, 0.0
    return buffer[values + k_start], last, (end - t_last) / dt


@physics_function
def _params(m_addr, i, user_offset, nuser_offset):
    """Actuator ``i``'s row of ``actuator_user``; empty when the model's rows are not this layout's.

    A row of another length is not a pamarm row of this version (an older pamarm's has
    other slots), so its actuator is left alone rather than misread.
    """
    nuser = carray(i64_ptr(m_addr + nuser_offset), 1)[0]
    if nuser != NUSER:
        return f64_field(m_addr, user_offset, 0)
    return f64_span(m_addr, user_offset, i * nuser, nuser)


@physics_function
def _joint_state(m_addr, d_addr, i, outadr_offset, gear_offset, length_offset, velocity_offset):
    """Joint angle [rad], velocity [rad/s] and gear of the joint actuator ``i`` drives."""
    out = i32_at(m_addr, outadr_offset, i)
    gear = f64_at(m_addr, gear_offset, 6 * out)
    q = f64_at(d_addr, length_offset, out) / gear
    qd = f64_at(d_addr, velocity_offset, out) / gear
    return q, qd, gear


@physics_function
def _valve_commands(m_addr, d_addr, i, prm, o):
    """The voltages [V] actuator ``i``'s valve sees over this step: the commands of ``delay`` s ago.

    Returns ``(first, last, share)`` as :func:`delayed_ctrl_window`: ``first`` until the
    share ``share`` of the step that sees ``last`` (0 where the delay is a whole number of
    steps). ``o`` is the tuple of struct offsets of :func:`_offsets`. A command that is not
    finite reads as the neutral voltage: MuJoCo flags the bad control (mjWARN_BADCTRL) and
    the valve holds neutral.
    """
    neutral = prm[_U_NEUTRAL]
    delay = prm[_DELAY]
    if delay > 0.0:
        time = carray(f64_ptr(d_addr + o[_O_TIME]), 1)[0]
        nsample = i32_at(m_addr, o[_O_HISTORY], 2 * i)
        adr = i32_at(m_addr, o[_O_HISTORYADR], i)
        buffer = f64_span(d_addr, o[_O_DHISTORY], adr, 2 + 2 * nsample)
        dt = carray(f64_ptr(m_addr + o[_O_TIMESTEP]), 1)[0]
        first, last, share = delayed_ctrl_window(buffer, nsample, time - delay, dt, 1e-6 * dt, neutral)
    else:
        first = f64_at(d_addr, o[_O_CTRL], i32_at(m_addr, o[_O_CTRLADR], i))
        last, share = first, 0.0
    if not math.isfinite(first):
        first = neutral
    if not math.isfinite(last):
        last = neutral
    return first, last, share


@physics_function
def _muscle_states(m_addr, d_addr, i, prm, actadr_offset, field_offset):
    """Actuator ``i``'s slice of ``act`` (or ``act_dot``): pressure, hysteresis states for each muscle."""
    n = int(prm[_N_MUSCLES])
    return f64_span(d_addr, field_offset, i32_at(m_addr, actadr_offset, i), muscle.states_per_muscle(prm) * n), n


@physics_function
def _tensions(m_addr, d_addr, i, prm, q, actadr_offset, act_offset):
    """Joint torque [N m] of actuator ``i``'s muscles at angle ``q`` and the sum of their tensions [N]."""
    act, n = _muscle_states(m_addr, d_addr, i, prm, actadr_offset, act_offset)
    stride = muscle.states_per_muscle(prm)
    torque, total = 0.0, 0.0
    for j in range(n):
        k = stride * j
        t = muscle.tension(prm, act[k], muscle.hysteresis_share(prm, act, k), muscle.contraction(prm, j, q))
        torque += muscle.joint_torque(prm, j, t)
        total += t
    return torque, total


@physics_function
def _set_friction_level(m_addr, d_addr, i, level, o):
    """Set the friction-loss row of actuator ``i``'s joint to the joint's own plus ``level`` [N m].

    Also sets the row's regularisation for :data:`STICTION_IMPEDANCE`, so that a held joint
    does not creep. ``o`` is the tuple of struct offsets of :func:`_offsets`. Does nothing
    when the joint has no such row this step (its ``frictionloss`` is 0, or friction is
    disabled).
    """
    joint = i32_at(m_addr, o[_O_TRNID], 2 * i)
    dof = i32_at(m_addr, o[_O_DOFADR], joint)
    nefc = carray(i32_ptr(d_addr + o[_O_NEFC]), 1)[0]
    if nefc == 0:
        return
    kinds = i32_field(d_addr, o[_O_EFC_TYPE], nefc)
    ids = i32_field(d_addr, o[_O_EFC_ID], nefc)
    for row in range(nefc):
        if kinds[row] == _FRICTION_DOF and ids[row] == dof:
            base = f64_at(m_addr, o[_O_FRICTIONLOSS], dof)
            f64_field(d_addr, o[_O_EFC_FRICTIONLOSS], nefc)[row] = base + level
            # MuJoCo's regularisation R = (1 - d) / d * diagA, for the stiffer impedance
            r = (1.0 - STICTION_IMPEDANCE) / STICTION_IMPEDANCE * f64_field(d_addr, o[_O_EFC_DIAG], nefc)[row]
            f64_field(d_addr, o[_O_EFC_R], nefc)[row] = r
            f64_field(d_addr, o[_O_EFC_D], nefc)[row] = 1.0 / r
            return


def _compile(offsets: tuple[int, ...], stamp: int):
    """Compile (or load from numba's cache) the two callbacks for these struct offsets.

    The offsets and the source stamp are closure variables: numba hashes them into the
    cache key, so a cached compile for another MuJoCo layout or older sources is never used.
    """
    field = dict(zip(_NAMES, offsets, strict=True))
    M_USER, M_NUSER, M_ACTADR = field["actuator_user"], field["nuser_actuator"], field["actuator_actadr"]
    M_OUTADR, M_GEAR, M_TIMESTEP = field["actuator_outadr"], field["actuator_gear"], field["opt.timestep"]
    D_ACT, D_ACT_DOT = field["act"], field["act_dot"]
    D_LENGTH, D_VELOCITY = field["actuator_length"], field["actuator_velocity"]

    @numba.cfunc(_SIGNATURE, nopython=True, cache=True, error_model="numpy")
    def act_dyn(m, d, i):
        """Write act_dot of every muscle of actuator ``i``; returns 0 (ignored for actdim > 1)."""
        m_addr, d_addr = address(m), address(d)
        prm = _params(m_addr, i, M_USER, M_NUSER)
        if prm.size == 0 or prm[0] != MAGIC or stamp == 0:
            return 0.0
        u, u_last, share = _valve_commands(m_addr, d_addr, i, prm, offsets)
        q, qd, _ = _joint_state(m_addr, d_addr, i, M_OUTADR, M_GEAR, D_LENGTH, D_VELOCITY)
        dt = carray(f64_ptr(m_addr + M_TIMESTEP), 1)[0]
        act, n = _muscle_states(m_addr, d_addr, i, prm, M_ACTADR, D_ACT)
        act_dot, _ = _muscle_states(m_addr, d_addr, i, prm, M_ACTADR, D_ACT_DOT)
        stride = muscle.states_per_muscle(prm)
        lag_factor = muscle.lag_rate_factor(prm, dt) if prm[_VALVE_KIND] == muscle.VALVE_LAG else 0.0
        for j in range(n):
            k = stride * j
            eps = muscle.contraction(prm, j, q)
            eps_rate = muscle.contraction_rate(prm, j, qd)
            rate = muscle.pressure_rate(prm, j, u, act[k], eps, eps_rate, dt, lag_factor)
            if share > 0.0:  # a command came through the delay within the step: its share of the step
                rate_last = muscle.pressure_rate(prm, j, u_last, act[k], eps, eps_rate, dt, lag_factor)
                rate += share * (rate_last - rate)
            act_dot[k] = muscle.bounded_rate(rate, act[k], 0.0, prm[_P_MAX], dt)
            muscle.hysteresis_rates(prm, act, k, eps_rate, dt, act_dot)
        return 0.0

    @numba.cfunc(_SIGNATURE, nopython=True, cache=True, error_model="numpy")
    def act_bias(m, d, i):
        """The force of actuator ``i`` in actuation space (joint torque over the gear).

        Also sets the joint's Coulomb friction, ``c0 + c1 r (F_a + F_b)``, in its
        friction-loss row. Per muscle, the pair's first actuator sets it, adding the
        antagonist's (``partner``'s) tension; the second leaves it.
        """
        m_addr, d_addr = address(m), address(d)
        prm = _params(m_addr, i, M_USER, M_NUSER)
        if prm.size == 0 or prm[0] != MAGIC or stamp == 0:
            return 0.0
        q, _, gear = _joint_state(m_addr, d_addr, i, M_OUTADR, M_GEAR, D_LENGTH, D_VELOCITY)
        torque, total = _tensions(m_addr, d_addr, i, prm, q, M_ACTADR, D_ACT)
        partner = int(prm[_PARTNER])
        if 0 <= partner < i:
            return torque / gear  # per muscle: the pair's first actuator sets the joint's friction
        if partner > i:
            partner_prm = _params(m_addr, partner, M_USER, M_NUSER)
            total += _tensions(m_addr, d_addr, partner, partner_prm, q, M_ACTADR, D_ACT)[1]
        _set_friction_level(m_addr, d_addr, i, muscle.friction_share(prm, total), offsets)
        return torque / gear

    return act_dyn, act_bias


OFFSETS = _offsets()
act_dyn, act_bias = _compile(OFFSETS, _source_stamp())
_M_NUSER, _M_TIMESTEP, _D_TIME = OFFSETS[_NAMES.index("nuser_actuator")], OFFSETS[_O_TIMESTEP], OFFSETS[_O_TIME]

_installed = False


def install() -> None:
    """Install the PAM callbacks as MuJoCo's global actuator callbacks (idempotent).

    Raises:
        RuntimeError: if another library already installed different actuator callbacks.
    """
    global _installed
    if _installed:
        return
    for name in ("act_dyn", "act_bias"):
        current = getattr(mujoco, f"get_mjcb_{name}")()
        if current is not None and not _is_ours(current):
            raise RuntimeError(
                f"mjcb_{name} is already set by another library; pamarm's muscle actuators "
                "need it (MuJoCo's actuator callbacks are process-global)"
            )
    mujoco.set_mjcb_act_dyn(act_dyn.ctypes)
    mujoco.set_mjcb_act_bias(act_bias.ctypes)
    _installed = True


def _is_ours(callback: object) -> bool:
    ours = {ctypes.cast(f.ctypes, ctypes.c_void_p).value for f in (act_dyn, act_bias)}
    try:
        return ctypes.cast(callback, ctypes.c_void_p).value in ours
    except (TypeError, ctypes.ArgumentError):
        return False


def verify_layout(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Check the callbacks' field offsets against a live model (raises ``LayoutError``)."""
    mjlayout.verify(model, data, MODEL_FIELDS, DATA_FIELDS)
    stepped = mujoco.MjData(model)
    mujoco.mj_forward(model, stepped)
    mjlayout.verify(model, stepped, (), CONSTRAINT_FIELDS)
    if ctypes.c_int.from_address(stepped._address + OFFSETS[_O_NEFC]).value != stepped.nefc:
        raise mjlayout.LayoutError(f"mjData.nefc: offset {OFFSETS[_O_NEFC]} does not hold nefc in MuJoCo {mujoco.__version__}")
    checks = (("mjModel.nuser_actuator", model._address, _M_NUSER, model.nuser_actuator),)
    for name, base, byte_offset, expected in checks:
        if mjlayout.stored_int64(base, byte_offset) != expected:
            raise mjlayout.LayoutError(
                f"{name}: offset {byte_offset} does not hold the value {expected} in MuJoCo {mujoco.__version__}"
            )
    for name, byte_offset, expected in (
        ("mjModel.opt.timestep", _M_TIMESTEP, model.opt.timestep),
        ("mjData.time", _D_TIME, data.time),
    ):
        base = model._address if name.startswith("mjModel") else data._address
        if ctypes.c_double.from_address(base + byte_offset).value != expected:
            raise mjlayout.LayoutError(
                f"{name}: offset {byte_offset} does not hold the value {expected} in MuJoCo {mujoco.__version__}"
            )
    _verify_history_reader(model)


def _verify_history_reader(model: mujoco.MjModel) -> None:
    """Check :func:`delayed_ctrl` against ``mj_readCtrl`` on a history filled with known samples."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for i in np.nonzero(model.actuator_history[:, 0] > 0)[0]:
        nsample = model.actuator_history[i, 0]
        start = rng.uniform(0.0, 1.0)
        times = start + model.opt.timestep * np.arange(nsample)
        values = rng.normal(size=nsample)
        mujoco.mj_initCtrlHistory(model, data, int(i), times, values.reshape(nsample, 1))
        adr = model.actuator_historyadr[i]
        buffer = data.history[adr : adr + 2 + 2 * nsample]
        for when in (*(times + 0.3 * model.opt.timestep), times[0] - 1.0, times[-1] + 1.0):
            theirs = mujoco.mj_readCtrl(model, data, int(i), when + model.actuator_delay[i], np.zeros(1), 0)[0]
            ours = delayed_ctrl(buffer, nsample, when, 1e-6 * model.opt.timestep)
            if ours != theirs:
                raise mjlayout.LayoutError(
                    f"mjData.history: pamarm's reader of the ctrl history disagrees with mj_readCtrl "
                    f"({ours} != {theirs} at t = {when}) in MuJoCo {mujoco.__version__}"
                )
