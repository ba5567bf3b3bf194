"""``EnvSpaces``: what an agent and the replay need to know about an env's spaces (facts only).

Ground floor: no gymnasium import. :func:`adrl.envs.env_spaces` probes an env id for them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# How a Discrete action fills its slots of an augmented state (adrl.envs.delay): one-hot
# (n slots) or its index (1 slot, as the AD-RL reference code does).
ACTION_ENCODINGS = ("onehot", "index")


class EnvSpaces(NamedTuple):
    """What an agent needs to know about an env, independent of the delay.

    Attributes:
        state_dim: S, flat size of one encoded state.
        action_dim: A, flat size of one encoded action: n for a one-hot Discrete action, 1 for
            an index-encoded one, the flat size of a Box action.
        discrete: whether actions are Discrete.
        n_actions: number of actions for Discrete, else 0.
        action_low: (A,) lower bounds of a Box action space (zeros for Discrete).
        action_high: (A,) upper bounds.
        action_encoding: how a Discrete action fills its slot in an augmented state:
            "onehot" (A = n slots) or "index" (one slot holding the action's index 0..n-1).
            Always "onehot" for Box actions (they are flattened).
    """

    state_dim: int
    action_dim: int
    discrete: bool
    n_actions: int
    action_low: np.ndarray
    action_high: np.ndarray
    action_encoding: str = "onehot"

    def obs_dim(self, delay: int) -> int:
        """Size of the delay-k augmented state: S + k·A."""
        return self.state_dim + delay * self.action_dim
