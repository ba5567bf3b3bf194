"""User envs that adrl must refuse before any compute (or, for ``OffsetChain``, support).

Each registers under ``badenvs:<Id>``; ``tests/envs/test_user_envs.py`` names what each breaks.
Like ``myrobot.py`` this module imports nothing from adrl.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

_BOX = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


class _Line(gym.Env[np.ndarray, Any]):
    """A 1-D walk: what varies between the subclasses is what each breaks."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = _BOX
        self._x = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._x = float(self.np_random.normal())
        return self._obs(), {}

    def _obs(self) -> Any:
        return np.array([self._x], np.float32)

    def _noise(self) -> float:
        return float(self.np_random.normal())

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self._x += 0.1 * float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        self._x += 0.01 * self._noise()
        return self._obs(), -abs(self._x), False, False, {}


class Unseeded(_Line):
    """Draws its step noise from the global ``np.random``: two seeded runs differ."""

    def _noise(self) -> float:
        return float(np.random.normal())  # noqa: NPY002 (what this env gets wrong)


class Sticky(_Line):
    """Carries state across resets: the start state is the last episode's end, not a draw."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        gym.Env.reset(self, seed=seed)
        return self._obs(), {}


class Endless(_Line):
    """Never ends, and is registered without ``max_episode_steps``."""


class InfiniteAction(_Line):
    """A Box action without finite bounds."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)


class DictObservation(_Line):
    """A Dict observation (FlattenObservation makes it a Box)."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Dict(
            {"x": spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)})

    def _obs(self) -> Any:
        return {"x": np.array([self._x], np.float32)}


class MultiDiscreteAction(_Line):
    """A MultiDiscrete action: no agent of adrl's takes one."""

    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.MultiDiscrete([2, 3])

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        return super().step(np.asarray([float(np.sum(action)) - 1.5]))


class NeedsArgument(_Line):
    """A constructor that requires an argument."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = int(size)


class OffsetChain(gym.Env[int, int]):
    """Discrete(3, start=1) actions: 1 left, 2 stay, 3 right, over cells 0..4."""

    def __init__(self) -> None:
        self.observation_space = spaces.Discrete(5)
        self.action_space = spaces.Discrete(3, start=1)
        self._cell = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._cell = int(self.np_random.integers(0, 5))
        return self._cell, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        self._cell = min(max(self._cell + int(action) - 2, 0), 4)
        return self._cell, float(self._cell == 4), False, False, {}


gym.register("Unseeded-v0", entry_point=Unseeded, max_episode_steps=50)
gym.register("Sticky-v0", entry_point=Sticky, max_episode_steps=50)
gym.register("Endless-v0", entry_point=Endless)
gym.register("InfiniteAction-v0", entry_point=InfiniteAction, max_episode_steps=50)
gym.register("DictObservation-v0", entry_point=DictObservation, max_episode_steps=50)
gym.register("MultiDiscreteAction-v0", entry_point=MultiDiscreteAction, max_episode_steps=50)
gym.register("NeedsArgument-v0", entry_point=NeedsArgument, max_episode_steps=50)
gym.register("OffsetChain-v0", entry_point=OffsetChain, max_episode_steps=20)


class WrongDtype(_Line):
    """Returns float64 observations for a float32 Box: gymnasium's env checker warns."""

    def _obs(self) -> Any:
        return np.array([self._x], np.float64)


gym.register("WrongDtype-v0", entry_point=WrongDtype, max_episode_steps=50)


class Crashing(_Line):
    """Raises in step: a bug of the user's, shown in one line."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        raise RuntimeError("the simulator lost its connection")


gym.register("Crashing-v0", entry_point=Crashing, max_episode_steps=50)
