"""``EnvSpaces``: what an agent and the replay need to know about an env's spaces (facts only).

Ground floor: no gymnasium import. :func:`adrl.envs.env_spaces` probes an env id for them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class EnvSpaces(NamedTuple):
    """What an agent needs to know about an env, independent of the delay.

    Attributes:
        state_dim: S, flat size of one encoded state.
        action_dim: A, flat size of one encoded action (n for Discrete: one-hot).
        discrete: whether actions are Discrete.
        n_actions: number of actions for Discrete, else 0.
        action_low: (A,) lower bounds of a Box action space (zeros for Discrete).
        action_high: (A,) upper bounds.
    """

    state_dim: int
    action_dim: int
    discrete: bool
    n_actions: int
    action_low: np.ndarray
    action_high: np.ndarray

    def obs_dim(self, delay: int) -> int:
        """Size of the delay-k augmented state: S + k·A."""
        return self.state_dim + delay * self.action_dim
