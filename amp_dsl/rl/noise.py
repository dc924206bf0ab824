"""A learn block's exploration noise with its schedule (`scale K`, `decay to F over N steps`)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.noise import ActionNoise

from amp_dsl.lang import model as m


class ScheduledNoise(ActionNoise):
    """SB3 action noise times the schedule's factor, which the trainer moves on every environment step
    (`advance`). With several environments SB3 keeps one deep copy per environment."""

    def __init__(self, noise: ActionNoise, schedule: m.Noise):
        super().__init__()
        self.noise, self.schedule = noise, schedule
        self.factor = schedule.factor(0)

    def __call__(self) -> np.ndarray:
        return self.factor * self.noise()

    def reset(self) -> None:
        self.noise.reset()

    def __repr__(self) -> str:
        return f"ScheduledNoise({self.noise!r}, factor={self.factor:g})"


def advance(action_noise: ActionNoise, steps: int) -> None:
    """Every copy of the noise (one per environment) to its factor after `steps` environment steps."""
    for noise in getattr(action_noise, "noises", [action_noise]):
        if isinstance(noise, ScheduledNoise):
            noise.factor = noise.schedule.factor(steps)
