"""A baseline tracking controller: discrete PID with reference feedforward, per joint.

For the ``track`` task of ``pamarm/PamArm-v0``; it acts only on the observation (encoder
angle, estimated velocity, reference), as a real controller would. Its tracking RMSE is
the number to beat, quoted in the env's documentation (``scripts/baseline_pid.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Gains per profile [choice], tuned by hand on the default arms: feedforward [V/rad],
#: proportional [V/rad], integral [V/(rad s)], derivative [V s/rad].
#: Tuned by a small grid search (30 s track episodes, seeds 0-3), then backed off from the
#: best to keep a stability margin on other seeds and randomised arms: the festo arm is a
#: near-static voltage-to-angle map (4 V gives about 21 deg) behind 120 ms of delay and lag,
#: so feedforward plus PI; the anh arm's flow valves integrate, so PD alone.
GAINS = {
    "festo": {"feedforward": (11.0, 11.0), "kp": (5.0, 5.0), "ki": (30.0, 30.0), "kd": (0.0, 0.0)},
    "anh": {"feedforward": (0.0, 0.0), "kp": (8.0, 8.0), "ki": (0.0, 0.0), "kd": (0.0, 0.0)},
}


@dataclasses.dataclass
class PidController:
    """``u = u_mid + ff*r + kp*e + ki*integral(e) - kd*qd``, clipped to the valves' range, anti-windup."""

    feedforward: tuple[float, float]
    kp: tuple[float, float]
    ki: tuple[float, float]
    kd: tuple[float, float]
    period: float
    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        self._integral = np.zeros(2)
        self._mid = (np.asarray(self.low) + np.asarray(self.high)) / 2

    @classmethod
    def for_env(cls, env) -> PidController:
        """The baseline for an env (the unwrapped ``PamArmEnv``) in the per-joint command mode."""
        base = env.unwrapped
        if base.command != "joint":
            raise ValueError("the baseline PID drives the per-joint command mode")
        return cls(**GAINS[base.profile], period=base.period, low=env.action_space.low, high=env.action_space.high)

    def reset(self) -> None:
        self._integral[:] = 0.0

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        qd, reference, error = observation[2:4], observation[8:10], observation[10:12]
        unclipped = (self._mid + np.multiply(self.feedforward, reference) + np.multiply(self.kp, error)
                     + np.multiply(self.ki, self._integral) - np.multiply(self.kd, qd))
        u = np.clip(unclipped, self.low, self.high)
        saturated = u != unclipped
        self._integral += np.where(saturated & (np.sign(error) == np.sign(unclipped - self._mid)), 0.0,
                                   error * self.period)
        return u.astype(np.float32)


def evaluate(profile: str, seeds: range = range(5), episode_seconds: float = 60.0) -> dict[str, float]:
    """Tracking RMSE [deg] of the baseline per joint, over ``seeds`` episodes of the track task."""
    import gymnasium as gym

    import pamarm  # noqa: F401  (registers the env)

    env = gym.make("pamarm/PamArm-v0", profile=profile, task="track", episode_seconds=episode_seconds)
    controller = PidController.for_env(env)
    squares, count = np.zeros(2), 0
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        controller.reset()
        truncated = False
        while not truncated:
            observation, _, _, truncated, info = env.step(controller(observation))
            squares += info["tracking_error"] ** 2
            count += 1
    env.close()
    rmse = np.degrees(np.sqrt(squares / count))
    return {"joint1_deg": float(rmse[0]), "joint2_deg": float(rmse[1]), "episodes": len(seeds),
            "episode_seconds": episode_seconds}
