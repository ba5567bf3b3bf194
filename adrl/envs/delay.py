"""Observation-delay wrappers: the augmented state of a constant-delay MDP, and random delays.

Augmented state (the paper's Section 3). With observation delay Δ the agent at time t knows
s_{t-Δ} and its own last Δ actions, so it acts on

    x_t = concat(s_{t-Δ}, a_{t-Δ}, a_{t-Δ+1}, ..., a_{t-1})        shape (S + Δ·A,)

actions oldest first. S is the flat state size (a Discrete state is one-hot), A the flat action
size (a Box action is flattened; a Discrete action is one-hot, A = n, by default).

Action encoding (``action_encoding``, Discrete actions only): "onehot" (default) gives each
action n slots; "index" gives it one slot holding float(a - start) ∈ [0, n-1], as the AD-RL
reference code does (docs/dqn.md, "Action encoding"). With "index" a pre-episode zero pad is
indistinguishable from action 0 — the reference has the same ambiguity (its pads are random
actions instead of zeros); with "onehot" a pad is the all-zero slot, which no action encodes.

Padding rule (before Δ steps of the episode have passed, t < Δ): the state slot holds s_0 and
the action slots of "before the episode" (a_{-Δ}, ..., a_{-1}) are zeros. So x_t always
determines s_t in a deterministic env, and no slot ever carries anything from another episode.
The same rule is implemented, vectorised, by :class:`adrl.replay.TrajectoryReplay`; the tests
check that both agree with a brute-force window.

Only observations are delayed (as in the paper): reward, terminated and truncated arrive
undelayed. The true current state s_t (encoded as float32, shape (S,)) is put in
``info["state"]`` so trainers can store raw transitions and build auxiliary views.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adrl.errors import ConfigError
from adrl.spaces import ACTION_ENCODINGS


def _space_size(space: gym.Space[Any], what: str) -> int:
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape))
    raise ConfigError(
        f"{what} space {space} is not supported; use an env with Box or Discrete spaces"
    )


def check_action_encoding(space: gym.Space[Any], action_encoding: str) -> str:
    """``action_encoding`` if valid for an action ``space`` ("index" needs Discrete actions)."""
    if action_encoding not in ACTION_ENCODINGS:
        raise ConfigError(f"action_encoding={action_encoding!r} must be one of "
                          f"{list(ACTION_ENCODINGS)}")
    if action_encoding == "index" and not isinstance(space, spaces.Discrete):
        raise ConfigError(f"action_encoding=index needs Discrete actions; the action space is "
                          f"{space}")
    return action_encoding


def _action_size(space: gym.Space[Any], action_encoding: str) -> int:
    return 1 if action_encoding == "index" else _space_size(space, "action")


def _space_bounds(space: gym.Space[Any], action_encoding: str = "onehot"
                  ) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(space, spaces.Discrete):
        n = int(space.n)
        if action_encoding == "index":
            return np.zeros(1, np.float32), np.full(1, n - 1, np.float32)
        return np.zeros(n, np.float32), np.ones(n, np.float32)
    assert isinstance(space, spaces.Box)
    return (
        space.low.astype(np.float32).reshape(-1),
        space.high.astype(np.float32).reshape(-1),
    )


def encode(space: gym.Space[Any], value: Any, action_encoding: str = "onehot") -> np.ndarray:
    """Flat float32 encoding of a value of ``space``: one-hot (or, with ``action_encoding``
    "index", the 1-slot index value - start) for Discrete, flattened for Box."""
    if isinstance(space, spaces.Discrete):
        if action_encoding == "index":
            return np.array([int(value) - int(space.start)], np.float32)
        out = np.zeros(int(space.n), np.float32)
        out[int(value) - int(space.start)] = 1.0
        return out
    return np.asarray(value, dtype=np.float32).reshape(-1)


class ObservationDelay(gym.Wrapper[np.ndarray, Any, Any, Any]):
    """Constant observation delay Δ ≥ 0; observations are augmented states x_t (module docs).

    Args:
        env: any env with a Box or Discrete observation space and action space.
        delay: Δ ≥ 0. Δ = 0 gives the plain (flattened, float32) observation.
        action_encoding: "onehot" or "index" (Discrete actions only; module docs).

    Attributes:
        delay: Δ.
        state_dim: S, flat size of one encoded state.
        action_dim: A, flat size of one encoded action (1 with "index").
        action_encoding: how a Discrete action fills its slot.
    """

    def __init__(self, env: gym.Env[Any, Any], delay: int, action_encoding: str = "onehot"):
        super().__init__(env)
        if int(delay) != delay or delay < 0:
            raise ConfigError(f"delay={delay} must be an integer >= 0")
        self.delay = int(delay)
        self.state_dim = _space_size(env.observation_space, "observation")
        _space_size(env.action_space, "action")  # refuses unsupported action spaces
        self.action_encoding = check_action_encoding(env.action_space, action_encoding)
        self.action_dim = _action_size(env.action_space, action_encoding)
        self._state_low, self._state_high = _space_bounds(env.observation_space)
        self._action_low, self._action_high = _space_bounds(env.action_space, action_encoding)
        self.observation_space = self.view_space(self.delay)
        # Ring-free history: row -1 is the newest. states[-(k+1)] = s_{t-k}, actions[-k:] =
        # a_{t-k..t-1}. Filled by reset() with the padding rule, shifted by one per step.
        self._states = np.zeros((self.delay + 1, self.state_dim), np.float32)
        self._actions = np.zeros((self.delay, self.action_dim), np.float32)
        self._t = 0

    def view_space(self, k: int) -> spaces.Box:
        """The Box space of the delay-k augmented state (S + k·A,)."""
        low = np.concatenate([self._state_low, np.tile(self._action_low, k)])
        high = np.concatenate([self._state_high, np.tile(self._action_high, k)])
        if k > 0 and isinstance(self.env.action_space, spaces.Box):
            # Zero padding lies outside a Box whose bounds exclude 0; widen so obs ∈ space.
            low = np.minimum(low, 0.0)
            high = np.maximum(high, 0.0)
        return spaces.Box(low, high, dtype=np.float32)

    def view(self, k: int) -> np.ndarray:
        """The augmented state for any delay 0 ≤ k ≤ Δ at the current step, shape (S + k·A,).

        With k < Δ this is the auxiliary view x^τ_t (Δτ = k) that AD agents need.
        """
        if not 0 <= k <= self.delay:
            raise ValueError(f"view delay k={k} must be in [0, {self.delay}]")
        if k == 0:
            return self._states[-1].copy()
        return np.concatenate([self._states[-(k + 1)], self._actions[self.delay - k :].ravel()])

    @property
    def steps_in_episode(self) -> int:
        """Number of actions taken since the last reset (t)."""
        return self._t

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        s0, info = self.env.reset(seed=seed, options=options)
        s0_enc = encode(self.env.observation_space, s0)
        self._states[:] = s0_enc  # padding rule: the state slot holds s_0 until Δ steps passed
        self._actions[:] = 0.0  # actions "before the episode" are zeros
        self._t = 0
        info = dict(info)
        info["state"] = s0_enc
        return self._observation(), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        s, reward, terminated, truncated, info = self.env.step(action)
        if self.delay > 0:
            self._actions[:-1] = self._actions[1:]
            self._actions[-1] = encode(self.env.action_space, action, self.action_encoding)
        self._states[:-1] = self._states[1:]
        self._states[-1] = encode(self.env.observation_space, s)
        self._t += 1
        info = dict(info)
        info["state"] = self._states[-1].copy()
        return self._observation(), reward, terminated, truncated, info

    def _observation(self) -> np.ndarray:
        return self.view(self.delay)


class RandomDelay(ObservationDelay):
    """Stochastic observation delay, for evaluating constant-delay agents (paper, Table 3).

    What is drawn: each state s_j gets its own delay d_j, equal to ``max_delay`` with probability
    ``p_max`` and otherwise uniform in [``min_delay``, ``max_delay``]; s_j reaches the agent at
    time j + d_j. The initial state s_0 is known at reset (d_0 = 0), as in the constant wrapper.

    What the agent sees at time t: the freshest state that has arrived, s_{t-k_t} with
    k_t = min{k : d_{t-k} ≤ k} ≤ max_delay, followed by the actions taken since then, laid out in
    the same (S + max_delay·A,) vector as ``ObservationDelay(env, max_delay)``:

        x_t = concat(s_{t-k_t}, 0, ..., 0, a_{t-k_t}, ..., a_{t-1})   (max_delay - k_t zero slots)

    This is exactly the constant wrapper's padding rule applied to a state of age k_t, so with
    k_t = max_delay it equals the constant-delay observation. ``info["obs_delay"]`` holds k_t.
    Reward and termination arrive undelayed, as in the constant case.

    Args:
        env: base env (Box or Discrete spaces).
        max_delay: the largest delay, ≥ 1.
        p_max: probability that a state has the largest delay.
        min_delay: smallest delay of the uniform part, 0 ≤ min_delay ≤ max_delay.
        action_encoding: "onehot" or "index" (as in :class:`ObservationDelay`).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        max_delay: int,
        p_max: float = 0.9,
        min_delay: int = 1,
        action_encoding: str = "onehot",
    ):
        if max_delay < 1:
            raise ConfigError(f"max_delay={max_delay} must be >= 1")
        if not 0.0 <= p_max <= 1.0:
            raise ConfigError(f"p_max={p_max} must be in [0, 1]")
        if not 0 <= min_delay <= max_delay:
            raise ConfigError(f"min_delay={min_delay} must be in [0, max_delay={max_delay}]")
        super().__init__(env, max_delay, action_encoding)
        self.p_max = float(p_max)
        self.min_delay = int(min_delay)
        # _delays[-(k+1)] is d_{t-k}, aligned with _states.
        self._delays = np.zeros(self.delay + 1, np.int64)
        self._rng = np.random.default_rng()
        self.obs_delay = 0

    def _draw_delay(self) -> int:
        if self._rng.random() < self.p_max:
            return self.delay
        return int(self._rng.integers(self.min_delay, self.delay + 1))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0xDE1A7])
        self._delays[:] = 0  # s_0 (and its padding copies) are known at reset
        obs, info = super().reset(seed=seed, options=options)
        info["obs_delay"] = self.obs_delay
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        self._delays[:-1] = self._delays[1:]
        self._delays[-1] = self._draw_delay()
        obs, reward, terminated, truncated, info = super().step(action)
        info["obs_delay"] = self.obs_delay
        return obs, reward, terminated, truncated, info

    def view(self, k: int) -> np.ndarray | None:  # type: ignore[override]
        """The delay-k view x^τ_t (S + k·A,) if s_{t-k} has arrived by t, else None.

        The constant wrapper's view would read s_{t-k} whether or not it has arrived — a leak
        of information the agent does not have. Here it exists only when d_{t-k} ≤ k; callers
        act without it otherwise (an AD agent then uses the delayed policy π alone).
        """
        if not 0 <= k <= self.delay:
            raise ValueError(f"view delay k={k} must be in [0, {self.delay}]")
        if self._delays[-(k + 1)] > k:
            return None
        return super().view(k)

    def _observation(self) -> np.ndarray:
        ages = np.arange(self.delay + 1)  # age k of _delays[-(k+1)]
        arrived = self._delays[::-1] <= ages
        self.obs_delay = k = int(np.argmax(arrived))  # age max_delay always arrived
        out = np.zeros(self.state_dim + self.delay * self.action_dim, np.float32)
        out[: self.state_dim] = self._states[-(k + 1)]
        if k > 0:
            out[self.state_dim + (self.delay - k) * self.action_dim :] = self._actions[
                self.delay - k :
            ].ravel()
        return out
