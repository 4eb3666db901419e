"""The compiled inner step of ``PamArmEnv``: voltages in, physics, sensors, reference, reward.

One numba call per env step instead of dozens of small numpy operations (which cost more
than the physics). Units as in the env: rad, rad/s, Pa (pressures are reported in kPa by
the env), V, s.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pamarm.stepping import step_physics

TASK_TRACK, TASK_REACH, TASK_FREE = 0, 1, 2


@numba.njit(cache=True)
def reference(task, t, amps, freqs, phases, target, out):
    """The reference [rad] of both joints at time ``t`` [s] into ``out``."""
    for j in range(2):
        if task == TASK_REACH:
            out[j] = target[j]
        else:
            r = 0.0
            for k in range(amps.shape[1]):
                r += amps[j, k] * (math.sin(2 * math.pi * freqs[j, k] * t + phases[j, k]) - math.sin(phases[j, k]))
            out[j] = r


@numba.njit(cache=True)
def sense(qpos, act, qpos_adr, pressure_adr, resolution, filt, alpha, period, noise, task, t, amps, freqs, phases,
          target, obs):
    """Fill ``obs``: encoder angles, filtered velocity, noisy pressures [kPa], reference and error.

    ``filt`` holds the previous encoder angles (0, 1) and the velocity estimate (2, 3).
    """
    for j in range(2):
        q = round(qpos[qpos_adr[j]] / resolution) * resolution
        raw = (q - filt[j]) / period
        filt[2 + j] += alpha * (raw - filt[2 + j])
        filt[j] = q
        obs[j] = q
        obs[2 + j] = filt[2 + j]
    for k in range(4):
        obs[4 + k] = (act[pressure_adr[k]] + noise[k]) / 1e3
    if task != TASK_FREE:
        reference(task, t, amps, freqs, phases, target, obs[8:10])
        obs[10] = obs[8] - obs[0]
        obs[11] = obs[9] - obs[1]


@numba.njit(cache=True)
def advance(m_addr, d_addr, substeps, action, low, high, ctrl, applied):
    """Clip ``action`` into [low, high] as the valves saturate, apply it, step the physics.

    Returns -1 if the action holds a NaN or infinity (nothing applied), else the number
    of clipped entries.
    """
    clipped = 0
    for i in range(action.size):
        if not math.isfinite(action[i]):
            return -1
    for i in range(action.size):
        u = min(max(action[i], low[i]), high[i])
        clipped += u != action[i]
        applied[i] = u
        ctrl[i] = u
    step_physics(m_addr, d_addr, substeps)
    return clipped


@numba.njit(cache=True)
def reward(task, qpos, qpos_adr, obs, applied, u_mid, u_half, effort_weight, error):
    """Tracking reward from the true angles: -(|e|^2) - effort_weight * mean(((u - mid) / half)^2)."""
    if task == TASK_FREE:
        return 0.0
    effort = 0.0
    for i in range(applied.size):
        x = (applied[i] - u_mid[i]) / u_half[i]
        effort += x * x
    effort /= applied.size
    squared = 0.0
    for j in range(2):
        error[j] = obs[8 + j] - qpos[qpos_adr[j]]
        squared += error[j] * error[j]
    return -squared - effort_weight * effort


def warm_up() -> None:
    """Compile (or load from cache) every kernel with the env's argument types."""
    f = np.zeros(4)
    i = np.zeros(4, dtype=np.int64)
    grid = np.zeros((2, 1))
    obs = np.zeros(12)
    reference(0, 0.0, grid, grid, grid, f[:2], obs[:2])
    sense(f, f, i[:2], i, 0.1, f.copy(), 0.5, 0.003, f, 0, 0.0, grid, grid, grid, f[:2], obs)
    reward(0, f, i[:2], obs, f[:2], f[:2], np.ones(2), 0.01, f[:2].copy())
