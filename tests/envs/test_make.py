"""make_env on real ids: classic control, MuJoCo v4 and v5, and ids that can't run here."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.envs import ActionNoise, ObservationDelay, env_spaces, make_env
from adrl.errors import ConfigError, EnvUnavailableError


@pytest.mark.parametrize("env_id", ["Acrobot-v1", "Pendulum-v1", "Hopper-v4", "Hopper-v5"])
def test_stack_and_shapes(env_id: str) -> None:
    env = make_env(env_id, delay=3, noise_p=0.1, seed=0)
    assert isinstance(env, ObservationDelay) and isinstance(env.env, ActionNoise)
    sp = env_spaces(env_id)
    assert env.observation_space.shape == (sp.obs_dim(3),)
    x, info = env.reset(seed=1)
    assert x.dtype == np.float32 and x.shape == (sp.state_dim + 3 * sp.action_dim,)
    assert info["state"].shape == (sp.state_dim,)
    x, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(x)


def test_seeded_reset_is_reproducible() -> None:
    a = make_env("Hopper-v4", delay=2, noise_p=0.5, seed=3)
    b = make_env("Hopper-v4", delay=2, noise_p=0.5, seed=3)
    xa, _ = a.reset(seed=11)
    xb, _ = b.reset(seed=11)
    act = np.full(3, 0.3, np.float32)
    for _ in range(20):
        xa, *_ = a.step(act)
        xb, *_ = b.step(act)
    np.testing.assert_array_equal(xa, xb)


def test_pusher_v4_error_names_the_working_alternative() -> None:
    with pytest.raises(EnvUnavailableError, match="Pusher-v5"):
        make_env("Pusher-v4", delay=1)


def test_unknown_env() -> None:
    with pytest.raises(ConfigError, match="env='Nope-v0'"):
        make_env("Nope-v0", delay=1)


def test_env_spaces_is_cached_per_action_encoding() -> None:
    from adrl.envs import env_spaces
    from adrl.errors import ConfigError

    onehot, index = env_spaces("Acrobot-v1"), env_spaces("Acrobot-v1", "index")
    assert (onehot.action_dim, onehot.n_actions, onehot.action_encoding) == (3, 3, "onehot")
    assert (index.action_dim, index.n_actions, index.action_encoding) == (1, 3, "index")
    assert index.obs_dim(10) == 6 + 10 and onehot.obs_dim(10) == 6 + 30
    np.testing.assert_array_equal(index.action_high, [2.0])
    with pytest.raises(ConfigError, match="action_encoding=index"):
        env_spaces("Pendulum-v1", "index")
