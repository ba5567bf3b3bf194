"""ActionNoise: replacement rate, reproducibility, and that the intended action is kept."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.envs import ActionNoise, ObservationDelay
from adrl.errors import ConfigError
from tests.conftest import CounterEnv


def executed(p: float, seed: int, n: int = 2000, discrete: bool = True) -> list:
    env = ActionNoise(CounterEnv(length=10**6, discrete=discrete), p)
    env.reset(seed=seed)
    action = 1 if discrete else np.array([0.5, 0.5], np.float32)
    return [env.step(action)[4]["executed_action"] for _ in range(n)]


def test_replacement_rate_matches_p() -> None:
    acts = np.array(executed(0.3, seed=0, n=6000))
    # Replaced actions are uniform over {0,1,2}: P(executed != 1) = 0.3 · 2/3 = 0.2.
    assert abs(np.mean(acts != 1) - 0.2) < 0.02


def test_p_zero_is_identity_and_p_one_ignores_the_agent() -> None:
    assert all(a == 1 for a in executed(0.0, seed=1, n=300))
    cont = np.array(executed(1.0, seed=1, n=3000, discrete=False))
    assert cont.min() >= -1 and cont.max() <= 1
    assert abs(cont.mean()) < 0.05  # uniform on [-1, 1], not the intended 0.5


def test_seeded_noise_is_reproducible() -> None:
    assert executed(0.5, seed=7, n=500) == executed(0.5, seed=7, n=500)
    assert executed(0.5, seed=7, n=500) != executed(0.5, seed=8, n=500)


def test_history_holds_the_intended_action() -> None:
    env = ObservationDelay(ActionNoise(CounterEnv(length=100), 1.0), 2)
    env.reset(seed=0)
    env.step(2)
    x, *_ = env.step(2)
    np.testing.assert_array_equal(x[2:], [0, 0, 1, 0, 0, 1])


def test_bad_p_names_the_field() -> None:
    with pytest.raises(ConfigError, match=r"noise=1\.5"):
        ActionNoise(CounterEnv(), 1.5)
