"""Agent-unaware action noise: the stochastic Acrobot / MuJoCo of the paper."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adrl.errors import ConfigError


class ActionNoise(gym.Wrapper[Any, Any, Any, Any]):
    """With probability p the executed action is replaced by a uniform sample of the action space.

    The agent is not told: the action it intended is what it passes in, what enters the
    augmented-state history (this wrapper sits *inside* :class:`ObservationDelay`) and what the
    replay stores. ``info["executed_action"]`` holds what the env actually ran.

    Randomness: a private generator, re-seeded from the ``seed`` given to ``reset`` (so a seeded
    run is reproducible independently of the env's own generator and of the agent's).

    Args:
        env: env with a Box or Discrete action space.
        p: replacement probability in [0, 1]; 0 makes the wrapper an identity.
    """

    def __init__(self, env: gym.Env[Any, Any], p: float):
        super().__init__(env)
        if not 0.0 <= p <= 1.0:
            raise ConfigError(f"noise={p} must be in [0, 1]")
        if not isinstance(env.action_space, (spaces.Box, spaces.Discrete)):
            raise ConfigError(f"action space {env.action_space} is not Box or Discrete")
        self.p = float(p)
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0x0015E])
        return self.env.reset(seed=seed, options=options)

    def _uniform_action(self) -> Any:
        space = self.env.action_space
        if isinstance(space, spaces.Discrete):
            return space.start + self._rng.integers(int(space.n))
        assert isinstance(space, spaces.Box)
        return self._rng.uniform(space.low, space.high).astype(space.dtype)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        executed = action
        if self._rng.random() < self.p:
            executed = self._uniform_action()
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info = dict(info)
        info["executed_action"] = executed
        return obs, reward, terminated, truncated, info
