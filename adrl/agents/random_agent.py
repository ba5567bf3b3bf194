"""``--algo random``: uniform random actions, the lower reference of normalised scores."""

from __future__ import annotations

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
    """Acts uniformly at random, from a generator seeded by the trial seed."""

    def __init__(self, spaces: EnvSpaces, seed: int):
        self.spaces = spaces
        self.rng = np.random.default_rng([seed, 0xAC7])

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> Any:
        if self.spaces.discrete:
            return int(self.rng.integers(self.spaces.n_actions))
        return self.rng.uniform(self.spaces.action_low, self.spaces.action_high).astype(
            np.float32
        )

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        return None

    def metrics(self) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]


def build(config: TrialConfig, spaces: EnvSpaces) -> RandomAgent:
    """Construct the agent for a validated trial config."""
    return RandomAgent(spaces, config.seed)
