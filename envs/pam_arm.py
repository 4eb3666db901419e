"""``pamarm/PamArm-v0``: the PAM-driven 2-DOF arm as a gymnasium environment."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

import pamarm
from pamarm import randomisation
from pamarm.envs import kernels
from pamarm.model import model_params

TASKS = ("track", "reach", "free")
_BAND = (0.025, 0.2)  # Hz: the seed 000 arm's rehabilitation band


class PamArmEnv(gym.Env):
    """The 2-DOF chain-driven arm turned by four pneumatic muscles, voltages in, sensors out.

    ## Description

    Each joint of a vertical 2-DOF arm (joint 1 the upper axis, joint 2 the lower; q = 0
    hangs straight down) is turned by an antagonistic pair of pneumatic artificial muscles
    through a chain over a sprocket. The muscles are pamarm's MuJoCo actuators: valve or
    pressure regulator with lag and transport delay, Tondu-Lopez force with slack,
    Bouc-Wen hysteresis, friction growing with co-contraction (``models/pam_arm/README.md``).
    ``profile="festo"`` is the seed 001 arm (pressure regulators, 3 ms control period),
    ``profile="anh"`` the seed 000 arm (proportional flow valves, 10 ms).

    ## Action space

    ``Box(low, high, (nu,), float32)``: valve voltages [V], held for one control period
    (the profile's ``sample_period``; physics substeps inside).

    | command | nu | action | festo range | anh range |
    |---|---|---|---|---|
    | ``"joint"`` (default) | 2 | ``u1 u2``: one voltage per joint (+ turns it +) | -10..10 V | 0..10 V (5 V: closed) |
    | ``"muscle"`` | 4 | ``u1a u1b u2a u2b``: one voltage per muscle ("a" turns its joint positive) | 0..10 V | 0..10 V |

    A voltage outside the range is clipped as a saturating valve would, and
    ``info["action_clipped"]`` says so. A NaN or infinite action raises ``ValueError``.

    ## Observation space

    ``Box(-inf, inf, (n,), float64)``, what a real controller of this arm measures:

    | index | observation | unit | how it is measured |
    |---|---|---|---|
    | 0, 1 | q1, q2 | rad | incremental encoder: the angle quantised to ``2 pi / encoder_counts`` |
    | 2, 3 | qd1, qd2 | rad/s | backward difference of the encoder angle, first-order low-pass (``velocity_filter`` s) |
    | 4-7 | p1a, p1b, p2a, p2b | kPa | pressure sensors (gauge) with Gaussian noise of ``pressure_noise`` Pa |
    | 8, 9 | r1, r2 (``track``, ``reach``) | rad | the reference (``track``) or the target (``reach``) |
    | 10, 11 | e1, e2 (``track``, ``reach``) | rad | r - measured q |

    ``info`` carries the noise-free state under ``pamarm.read_state``'s names (SI units)
    in ``info["state"]``, so estimators can be studied against the truth.

    ## Rewards

    ``track`` and ``reach``: ``reward = -(e1^2 + e2^2) - effort_weight * sum(((u - u_mid) / u_half)^2) / nu``
    with the true (noise-free) tracking error e [rad], u the applied voltages and u_mid,
    u_half the centre and half-width of the action range: squared error plus a small
    normalised effort penalty. ``free``: 0 (data collection with any signal).

    ## Tasks

    - ``track`` (default): follow a reference drawn per episode on each joint, a sum of
      ``reference_terms`` sines with frequencies in 0.025-0.2 Hz (the band the seed 000 arm
      was built for), random phases, starting at 0 and bounded by ``reference_amplitude`` rad.
    - ``reach``: hold target angles drawn uniformly in +-``reference_amplitude`` rad.
    - ``free``: no reference and no reward.

    ## Starting state

    The arm hangs at rest (q = 0) with every muscle at its bias pressure (``pamarm.reset_data``).

    ## Episode end

    No termination: the arm cannot fail. Truncation after ``episode_seconds`` by
    gymnasium's ``TimeLimit`` (``max_episode_steps = episode_seconds / sample_period``,
    set at registration).

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | ``profile`` | ``"festo"`` | ``"festo"`` (seed 001) or ``"anh"`` (seed 000) |
    | ``task`` | ``"track"`` | ``"track"``, ``"reach"`` or ``"free"`` |
    | ``command`` | ``"joint"`` | ``"joint"`` (2 actions) or ``"muscle"`` (4) |
    | ``episode_seconds`` | 20.0 | episode length [s] |
    | ``hysteresis`` | True | muscle hysteresis on or off |
    | ``overrides`` | None | any documented arm parameter by name (``pamarm info``) |
    | ``randomise`` | False | True: draw the default parameter ranges per reset; or ``{name: (low, high)}`` |
    | ``encoder_counts`` | 4096 | encoder counts per revolution (Kubler 3610: 1024 lines, 4x decoding) |
    | ``velocity_filter`` | 0.02 | time constant [s] of the velocity estimate's low-pass |
    | ``pressure_noise`` | 2000.0 | standard deviation [Pa] of the pressure sensors' noise |
    | ``reference_amplitude`` | 0.5 | bound [rad] of references and targets |
    | ``reference_terms`` | 3 | sines per reference |
    | ``effort_weight`` | 0.01 | weight of the effort penalty |
    | ``render_mode`` | None | ``"rgb_array"`` (offscreen) or ``"human"`` (a window; needs a display) |
    | ``width``, ``height`` | 640, 480 | frame size [px] |

    Drawn parameters are in ``info["randomised"]`` at reset, with the whole parameter set
    in ``info["params"]``.

    ## Baseline

    ``pamarm.baseline.PidController`` (PI with reference feedforward for festo, P for the
    integrating anh arm; it sees only the observation) tracks the default ``track`` task
    with an RMSE of 1.02 / 0.91 deg (festo, joint 1 / joint 2) and 1.54 / 1.44 deg (anh),
    over 10 episodes of 60 s, seeds 0-9 (``python scripts/baseline_pid.py --episodes 10``).
    A controller worth publishing should beat that.

    ## Version history

    - v0: first version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": None}

    def __init__(self, profile: str = "festo", task: str = "track", command: str = "joint",
                 episode_seconds: float = 20.0, hysteresis: bool = True, overrides: Mapping[str, Any] | None = None,
                 randomise: bool | Mapping[str, tuple[float, float]] = False, encoder_counts: int = 4096,
                 velocity_filter: float = 0.02, pressure_noise: float = 2000.0, reference_amplitude: float = 0.5,
                 reference_terms: int = 3, effort_weight: float = 0.01, render_mode: str | None = None,
                 width: int = 640, height: int = 480):
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        for name, value in (("episode_seconds", episode_seconds), ("velocity_filter", velocity_filter),
                            ("reference_amplitude", reference_amplitude)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(pressure_noise, (int, float)) and math.isfinite(pressure_noise) and pressure_noise >= 0):
            raise ValueError(f"pressure_noise must be >= 0 Pa, got {pressure_noise!r}")
        if int(encoder_counts) != encoder_counts or encoder_counts < 4:
            raise ValueError(f"encoder_counts must be a whole number >= 4, got {encoder_counts!r}")
        if int(reference_terms) != reference_terms or reference_terms < 1:
            raise ValueError(f"reference_terms must be a whole number >= 1, got {reference_terms!r}")
        self.profile, self.task, self.command = profile, task, command
        self.overrides = {**dict(overrides or {}), "hysteresis": hysteresis}
        self.randomise = randomise
        self.encoder_resolution = 2 * math.pi / int(encoder_counts)
        self.velocity_filter, self.pressure_noise = float(velocity_filter), float(pressure_noise)
        self.reference_amplitude, self.reference_terms = float(reference_amplitude), int(reference_terms)
        self.effort_weight = float(effort_weight)
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self._renderer = None
        self._build(self.overrides)
        self.episode_seconds = float(episode_seconds)
        self.episode_steps = max(1, round(self.episode_seconds / self.period))
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.period}
        low, high = self.model.actuator_ctrlrange[:, 0], self.model.actuator_ctrlrange[:, 1]
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._u_mid, self._u_half = (low + high) / 2, (high - low) / 2
        self._low, self._high = low.astype(np.float64), high.astype(np.float64)
        self._task_code = TASKS.index(task)
        self._alpha = self.period / (self.velocity_filter + self.period)
        self._amps = self._freqs = self._phases = np.zeros((2, self.reference_terms))
        self._target = np.zeros(2)
        kernels.warm_up()
        n_obs = 8 if task == "free" else 12
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self._drawn: dict[str, float] = {}

    # --- physics -----------------------------------------------------------------------------
    def _build(self, overrides: Mapping[str, Any]) -> None:
        self.model = pamarm.load_model(self.profile, command=self.command, **overrides)
        self.data = mujoco.MjData(self.model)
        self.params = model_params(self.model)["values"]
        self.period = self.params["sample_period"]
        self.substeps = round(self.period / self.model.opt.timestep)
        self._pressure_adr = np.array([adr for *_, adr in pamarm.model._muscle_index(self.model)], dtype=np.int64)
        self._qpos_adr = np.array([self.model.jnt_qposadr[self.model.joint(j).id] for j in pamarm.model.JOINTS],
                                  dtype=np.int64)
        if self._renderer is not None:  # the old renderer holds the old model
            self._renderer.close()
            self._renderer = None

    def _reference_at(self, step: int) -> np.ndarray:
        """The reference [rad] (``track``) or target (``reach``) at step ``step``."""
        out = np.zeros(2)
        kernels.reference(self._task_code, step * self.period, self._amps, self._freqs, self._phases,
                          self._target, out)
        return out

    def _noise(self) -> np.ndarray:
        """The next four pressure-sensor noise samples [Pa], drawn in blocks from ``np_random``."""
        if self._noise_next >= len(self._noise_block):
            self._noise_block = self.np_random.normal(0.0, self.pressure_noise, size=(4096, 4))
            self._noise_next = 0
        self._noise_next += 1
        return self._noise_block[self._noise_next - 1]

    def _measure(self) -> np.ndarray:
        obs = np.empty(self.observation_space.shape[0])
        kernels.sense(self.data.qpos, self.data.act, self._qpos_adr, self._pressure_adr, self.encoder_resolution,
                      self._filter, self._alpha, self.period, self._noise(), self._task_code, self._step * self.period,
                      self._amps, self._freqs, self._phases, self._target, obs)
        return obs

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.randomise:
            ranges = None if self.randomise is True else self.randomise
            self._drawn = randomisation.draw(self.profile, self.np_random, ranges, base=self.overrides)
            self._build({**self.overrides, **self._drawn})
        pamarm.reset_data(self.model, self.data)
        self._step = 0
        amplitude = self.reference_amplitude
        self._target = self.np_random.uniform(-amplitude, amplitude, size=2)
        self._freqs = self.np_random.uniform(*_BAND, size=(2, self.reference_terms))
        self._phases = self.np_random.uniform(0, 2 * np.pi, size=(2, self.reference_terms))
        weights = self.np_random.uniform(0.5, 1.0, size=(2, self.reference_terms))
        self._amps = 0.5 * amplitude * weights / weights.sum(axis=1, keepdims=True)  # |r| <= amplitude
        q0 = np.round(self.data.qpos[self._qpos_adr] / self.encoder_resolution) * self.encoder_resolution
        self._filter = np.concatenate([q0, np.zeros(2)])  # last encoder angles, velocity estimate
        self._noise_block, self._noise_next = np.empty((0, 4)), 0
        observation = self._measure()
        info = {"state": pamarm.read_state(self.model, self.data), "randomised": dict(self._drawn),
                "params": dict(self.params)}
        if self.render_mode == "human":
            self.render()
        return observation, info

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (self.model.nu,):
            raise ValueError(f"action must have shape ({self.model.nu},), got {action.shape}")
        applied = np.empty(self.model.nu)
        clipped = kernels.advance(self.model._address, self.data._address, self.substeps, action, self._low,
                                  self._high, self.data.ctrl, applied)
        if clipped < 0:
            raise ValueError(f"action contains NaN or infinite voltages: {action.tolist()}")
        self._step += 1
        observation = self._measure()
        info = {"state": pamarm.read_state(self.model, self.data), "action_clipped": clipped > 0,
                "action_applied": applied}
        reward = 0.0
        if self.task != "free":
            error = np.zeros(2)
            reward = float(kernels.reward(self._task_code, self.data.qpos, self._qpos_adr, observation, applied,
                                          self._u_mid, self._u_half, self.effort_weight, error))
            info["tracking_error"] = error
        if self.render_mode == "human":
            self.render()
        return observation, reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer
            self._renderer = MujocoRenderer(self.model, self.data, width=self.width, height=self.height,
                                            camera_name="front")
        return self._renderer.render(self.render_mode)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
