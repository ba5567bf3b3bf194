"""Shared test fixtures: tiny deterministic envs whose state is a step counter."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces


class CounterEnv(gym.Env[np.ndarray, Any]):
    """State = (episode id, step counter); ends after ``length`` steps (terminated or truncated).

    The episode id comes from the reset seed, so every x_t is unique across episodes and a
    window that leaked across a boundary would show the wrong id.
    """

    def __init__(self, length: int = 7, discrete: bool = True, truncate: bool = False):
        self.length = length
        self.truncate = truncate
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Discrete(3) if discrete else spaces.Box(-1, 1, (2,), np.float32)
        self._t = 0
        self._ep = 0.0

    def _obs(self) -> np.ndarray:
        return np.array([self._ep, self._t], np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        self._ep = float(seed if seed is not None else 0)
        if options and "length" in options:
            self.length = int(options["length"])
        return self._obs(), {}

    def step(self, action: Any):
        self._t += 1
        done = self._t >= self.length
        return self._obs(), float(self._t), done and not self.truncate, done and self.truncate, {}


@pytest.fixture
def counter_env():
    return CounterEnv
