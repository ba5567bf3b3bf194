"""The toy MDPs: spaces, episode ends, each env samples its own tabular model, gymnasium ids."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from adrl.envs import LOCAL_ENVS, env_spaces, make_env
from adrl.errors import ConfigError
from adrl.tabular.toys import (
    GYM_IDS,
    TOYS,
    DeterministicToy,
    StochasticToy,
    TradeoffToy,
    make_toy,
    register_toys,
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


# Non-default parameters for each toy, so a registration that dropped its kwargs would differ.
TOY_KWARGS = {
    "toy-deterministic": {"horizon": 6, "gamma": 0.9},
    "toy-stochastic": {"p": 0.3, "horizon": 15},
    "toy-tradeoff": {"q": 0.4, "horizon": 20, "slow_reward": 0.5},
}


def _rollout(env: gym.Env, seed: int, episodes: int = 3) -> list[tuple]:
    """Every (obs, reward, terminated, truncated) of a few episodes under a fixed action cycle."""
    out: list[tuple] = []
    n = int(env.action_space.n)
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        out.append(("reset", int(obs)))
        for t in range(10_000):
            obs, r, term, trunc, _ = env.step((t * 7 + ep) % n)
            out.append((int(obs), float(r), bool(term), bool(trunc)))
            if term or trunc:
                break
    return out


def test_every_toy_has_a_registered_gymnasium_id():
    assert sorted(GYM_IDS) == sorted(TOYS) == sorted(TOY_KWARGS)
    for toy_id, gym_id in GYM_IDS.items():
        assert gym_id == f"adrl/{toy_id}-v0"
        assert gym_id in gym.registry  # registered by importing adrl.tabular (above)


@pytest.mark.parametrize("toy_id", sorted(TOYS))
def test_gymnasium_make_gives_the_constructors_transitions(toy_id):
    kwargs = TOY_KWARGS[toy_id]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium's env checker must find nothing to warn about
        made = gym.make(GYM_IDS[toy_id], **kwargs)
        via_gym = _rollout(made, seed=11)
    assert isinstance(made.unwrapped, TOYS[toy_id])
    direct = _rollout(TOYS[toy_id](**kwargs), seed=11)
    assert via_gym == direct
    # The kwargs reached the toy: the default toy's episodes differ (length or dynamics).
    assert _rollout(TOYS[toy_id](), seed=11) != direct


def test_registering_again_keeps_the_registration_and_does_not_warn():
    spec = gym.spec(GYM_IDS["toy-tradeoff"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_toys()
    assert gym.spec(GYM_IDS["toy-tradeoff"]) is spec
