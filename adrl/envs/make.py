"""``make_env``: the standard delayed stack ObservationDelay ∘ ActionNoise ∘ gymnasium env."""

from __future__ import annotations

import importlib
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adrl.envs.delay import ObservationDelay, RandomDelay
from adrl.envs.noise import ActionNoise
from adrl.errors import ConfigError, EnvUnavailableError
from adrl.spaces import EnvSpaces

# adrl's own envs (the tabular toy MDPs), by id → "module:callable". They need no gymnasium
# registration; make_env resolves them first.
LOCAL_ENVS: dict[str, str] = {
    "toy-deterministic": "adrl.tabular.toys:DeterministicToy",
    "toy-stochastic": "adrl.tabular.toys:StochasticToy",
    "toy-tradeoff": "adrl.tabular.toys:TradeoffToy",
}


def _gym_make(env_id: str, **kwargs: Any) -> gym.Env[Any, Any]:
    if env_id in LOCAL_ENVS:
        module, name = LOCAL_ENVS[env_id].split(":")
        factory = getattr(importlib.import_module(module), name)
        env: gym.Env[Any, Any] = factory(**kwargs)
        return env
    if env_id not in gym.registry:
        raise ConfigError(
            f"env={env_id!r} is not a gymnasium id nor one of adrl's toys {sorted(LOCAL_ENVS)}"
        )
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # v4 ids warn "out of date"; they are the paper's
            return gym.make(env_id, **kwargs)
    except ImportError as err:
        # e.g. Pusher-v4, whose XML needs mujoco<3; name the id that runs here instead.
        base = env_id.rsplit("-v", 1)[0]
        alternative = f"{base}-v5" if f"{base}-v5" in gym.registry else "another version"
        raise EnvUnavailableError(
            f"env={env_id!r} cannot run with this installation ({err}); use {alternative!r}"
        ) from err


def make_env(
    env_id: str,
    *,
    delay: int,
    noise_p: float = 0.0,
    seed: int | None = None,
    random_delay: bool = False,
    action_encoding: str = "onehot",
    **env_kwargs: Any,
) -> ObservationDelay:
    """Build ObservationDelay(ActionNoise(gymnasium env)) and reset it once with ``seed``.

    Args:
        env_id: gymnasium id (MuJoCo ``-v4`` and ``-v5``, classic control, ...) or an adrl toy id.
        delay: observation delay Δ ≥ 0 (the maximum delay when ``random_delay``).
        noise_p: probability that the executed action is replaced by a uniform one.
        seed: seeds the first reset of the env, the noise and the delay draws.
        random_delay: use :class:`RandomDelay` (Δ with prob. 0.9, else uniform in [1, Δ]).
        action_encoding: "onehot" or "index" (Discrete actions; see :mod:`adrl.envs.delay`).
        **env_kwargs: passed to ``gym.make``.

    Returns:
        The outermost wrapper; its observations are augmented states (S + Δ·A,) float32.
    """
    base = _gym_make(env_id, **env_kwargs)
    noisy = ActionNoise(base, noise_p)
    env: ObservationDelay = (
        RandomDelay(noisy, delay, action_encoding=action_encoding) if random_delay
        else ObservationDelay(noisy, delay, action_encoding)
    )
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


@lru_cache(maxsize=64)
def env_spaces(env_id: str, action_encoding: str = "onehot") -> EnvSpaces:
    """Probe an env id once (cached per encoding) for its spaces.

    Raises:
        ConfigError: the id can't be made, or ``action_encoding`` is unknown or "index" for
            an env without Discrete actions.
    """
    base = _gym_make(env_id)
    try:
        env = ObservationDelay(base, 0, action_encoding)
    except ConfigError:
        base.close()
        raise
    try:
        act = env.action_space
        discrete = isinstance(act, spaces.Discrete)
        if isinstance(act, spaces.Discrete):
            low = np.zeros(env.action_dim, np.float32)
            high = (np.full(1, int(act.n) - 1, np.float32) if action_encoding == "index"
                    else np.ones(env.action_dim, np.float32))
        else:
            assert isinstance(act, spaces.Box)
            low, high = act.low.reshape(-1), act.high.reshape(-1)
        return EnvSpaces(
            state_dim=env.state_dim,
            action_dim=env.action_dim,
            discrete=discrete,
            n_actions=int(act.n) if isinstance(act, spaces.Discrete) else 0,
            action_low=low.astype(np.float32),
            action_high=high.astype(np.float32),
            action_encoding=action_encoding,
        )
    finally:
        env.close()
