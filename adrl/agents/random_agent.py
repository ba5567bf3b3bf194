"""``--algo random``: uniform random actions, the lower reference of normalised scores."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces


@dataclass(frozen=True)
class Hyperparams:
    """The random agent has nothing to tune; it never learns, so it needs no warm-up."""

    learning_starts: int = 0


class RandomAgent:
    """Acts uniformly at random, each seed from its own generator seeded by its seed."""

    def __init__(self, spaces: EnvSpaces, seeds: Sequence[int]):
        self.spaces = spaces
        self.rngs = [np.random.default_rng([seed, 0xAC7]) for seed in seeds]

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """(K,) int64 or (K, A) float32 uniform actions; a seed marked False in ``active``
        draws nothing (its action: the lowest one)."""
        on = np.ones(len(self.rngs), bool) if active is None else active
        low, high = self.spaces.action_low, self.spaces.action_high
        if self.spaces.discrete:
            return np.array([rng.integers(self.spaces.n_actions) if on[k] else 0
                             for k, rng in enumerate(self.rngs)], np.int64)
        return np.stack([rng.uniform(low, high) if on[k] else np.asarray(low)
                         for k, rng in enumerate(self.rngs)]).astype(np.float32)

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        return None

    def metrics(self) -> list[dict[str, float]]:
        return [{} for _ in self.rngs]

    def state_dict(self) -> dict[str, Any]:
        return {"rngs": [rng.bit_generator.state for rng in self.rngs]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for rng, st in zip(self.rngs, state["rngs"], strict=True):
            rng.bit_generator.state = st


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: Any = None) -> RandomAgent:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return RandomAgent(spaces, seeds if seeds is not None else (config.seed,))
