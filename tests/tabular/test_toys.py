"""The toy MDPs: spaces, episode ends, and that each env samples its own tabular model."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.envs import LOCAL_ENVS, env_spaces, make_env
from adrl.errors import ConfigError
from adrl.tabular.toys import (
    TOYS,
    DeterministicToy,
    StochasticToy,
    TradeoffToy,
    make_toy,
)


@pytest.mark.parametrize("env_id", sorted(LOCAL_ENVS))
def test_every_local_env_id_is_a_toy_with_discrete_spaces(env_id):
    assert env_id in TOYS
    spaces = env_spaces(env_id)
    assert spaces.discrete
    toy = make_toy(env_id)
    mdp = toy.tabular()
    assert mdp.P.shape == (toy.observation_space.n, toy.action_space.n, toy.observation_space.n)
    np.testing.assert_allclose(mdp.P.sum(axis=2), 1.0)
    assert mdp.rho.sum() == pytest.approx(1.0)
    assert mdp.gamma == toy.gamma


@pytest.mark.parametrize(
    ("toy", "terminated", "truncated"),
    [(DeterministicToy(), True, False), (StochasticToy(), False, True),
     (TradeoffToy(), False, True)],
)
def test_episodes_end_after_the_horizon(toy, terminated, truncated):
    toy.reset(seed=0)
    for t in range(100):
        _, _, term, trunc, _ = toy.step(t % toy.action_space.n)
        assert (term, trunc) == ((terminated, truncated) if t == 99 else (False, False))


def test_deterministic_toy_pays_only_for_a_final_action_a():
    toy = DeterministicToy(horizon=3)
    for last, paid in ((0, 1.0), (1, 0.0)):
        s, _ = toy.reset(seed=0)
        assert s == 0
        rewards = [float(toy.step(a)[1]) for a in (1, 0, last)]
        assert rewards == [0.0, 0.0, paid]
    # State = 1 + 2(t-1) + last action.
    toy.reset(seed=0)
    assert toy.step(1)[0] == 2 and toy.step(0)[0] == 3


@pytest.mark.parametrize("toy", [StochasticToy(), TradeoffToy(), TradeoffToy(q=0.4)])
def test_env_samples_match_the_tabular_model(toy):
    """Empirical next-state frequencies and mean rewards of every (s, a) vs P and R."""
    mdp = toy.tabular()
    toy.reset(seed=1)
    n = 4000
    for s in range(mdp.n_states):
        for a in range(mdp.n_actions):
            counts = np.zeros(mdp.n_states)
            total = 0.0
            for _ in range(n):
                toy._s = s  # place the env in s (white-box: the toy's private state)
                s2, r, *_ = toy.step(a)
                counts[s2] += 1
                total += float(r)
            np.testing.assert_allclose(counts / n, mdp.P[s, a], atol=0.03)
            assert total / n == pytest.approx(mdp.R[s, a], abs=1e-12)  # rewards are exact


def test_stochastic_toy_next_state_follows_the_last_action():
    """Action A leads to B (and B to A) with probability 0.9, whatever the state."""
    P = StochasticToy().tabular().P
    np.testing.assert_allclose(P[:, 0, 1], 0.9)
    np.testing.assert_allclose(P[:, 1, 0], 0.9)


def test_tradeoff_rewards_and_flips():
    mdp = TradeoffToy(q=0.25).tabular()
    # actions: 0 (b=0, fast), 1 (b=1, fast), 2 (b=0, slow), 3 (b=1, slow)
    np.testing.assert_allclose(mdp.R, [[1.0, 0.0, 0.8, 0.0], [0.0, 1.0, 0.0, 0.8]])
    np.testing.assert_allclose(mdp.P[0, :, 1], [0.25, 0.25, 0.0, 0.0])
    assert mdp.gamma == 0.95


def test_toys_run_under_make_env_with_delay():
    env = make_env("toy-tradeoff", delay=5, seed=3, q=0.2)
    x, _ = env.reset(seed=3)
    assert x.shape == (2 + 5 * 4,)
    assert env.unwrapped.q == 0.2
    x, *_ = env.step(3)
    assert x[2 + 4 * 4 + 3] == 1.0  # the newest action slot holds a one-hot 3


def test_bad_toy_parameters_are_config_errors():
    with pytest.raises(ConfigError, match="q="):
        TradeoffToy(q=1.5)
    with pytest.raises(ConfigError, match="horizon="):
        StochasticToy(horizon=0)
    with pytest.raises(ConfigError, match="toys"):
        make_toy("toy-nope")
