"""An example user module, as a practitioner would write it: two tasks registered with gymnasium.

It lives outside ``adrl/`` on purpose: adrl only sees it as ``myrobot:MyPoint-v0`` and
``myrobot:MyChain-v0`` (gymnasium's ``module:EnvId`` syntax). Tests copy this file into an
empty directory, so nothing here may import from adrl or from the tests.

- ``MyPoint-v0``: a point on a line, pushed by a Box action in [-1, 1]; reward −|x|.
- ``MyChain-v0``: a chain of ``n`` cells (a Discrete observation, so the observation space
  depends on the constructor's ``n``), two Discrete actions (left, right); reward 1 at the end.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__version__ = "1.0"


class MyPoint(gym.Env[np.ndarray, np.ndarray]):
    """x' = x + 0.2·a + noise; observation (x, v) float32; 50 steps per episode (TimeLimit)."""

    def __init__(self, noise: float = 0.01):
        self.noise = float(noise)
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._x = 0.0
        self._v = 0.0

    def _obs(self) -> np.ndarray:
        return np.array([self._x, self._v], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)  # every draw below comes from self.np_random
        self._x = float(self.np_random.uniform(-2.0, 2.0))
        self._v = 0.0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        self._v = 0.2 * a
        self._x = float(np.clip(self._x + self._v + self.noise * self.np_random.normal(),
                                -10.0, 10.0))
        return self._obs(), -abs(self._x), False, False, {}


class MyChain(gym.Env[int, int]):
    """Cells 0..n-1, start in cell 0; action 1 moves right, 0 left; reward 1 and the end at n-1."""

    def __init__(self, n: int = 5, slip: float = 0.0):
        if n < 2:
            raise ValueError(f"n={n} must be >= 2")
        self.n = int(n)
        self.slip = float(slip)
        self.observation_space = spaces.Discrete(self.n)
        self.action_space = spaces.Discrete(2)
        self._cell = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._cell = 0
        return self._cell, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        move = 1 if int(action) == 1 else -1
        if self.slip and self.np_random.random() < self.slip:
            move = -move
        self._cell = min(max(self._cell + move, 0), self.n - 1)
        done = self._cell == self.n - 1
        return self._cell, float(done), done, False, {}


gym.register("MyPoint-v0", entry_point=MyPoint, max_episode_steps=50)
gym.register("MyChain-v0", entry_point=MyChain, max_episode_steps=30)
