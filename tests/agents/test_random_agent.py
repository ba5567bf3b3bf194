"""``--algo random``: seeded uniform actions within the action space; nothing to learn.

The agent is batched: a block of K seeds acts with (K, D) observations in and (K,) (or (K, A))
actions out, each seed drawing from its own generator.
"""

from __future__ import annotations

import numpy as np
import pytest

from adrl.agents import random_agent
from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.envs import env_spaces


def _agent(env: str, seed: int, seeds: tuple[int, ...] | None = None
           ) -> random_agent.RandomAgent:
    config = TrialConfig(algo="random", env=env, delay=2, seed=seed, total_steps=100)
    return random_agent.build(config, env_spaces(env), seeds)


def test_discrete_actions_cover_every_action_uniformly_and_repeat_per_seed():
    agent = _agent("toy-tradeoff", seed=3)
    x = np.zeros((1, 4), np.float32)
    out = [agent.act(x, None, explore=True) for _ in range(4000)]
    assert all(a.dtype == np.int64 and a.shape == (1,) for a in out)
    acts = [int(a[0]) for a in out]
    counts = np.bincount(acts, minlength=4)
    assert len(counts) == 4 and counts.min() > 900  # 1000 expected per action
    again = _agent("toy-tradeoff", seed=3)
    assert [int(again.act(x, None, explore=False)[0]) for _ in range(4000)] == acts
    other = _agent("toy-tradeoff", seed=4)
    assert [int(other.act(x, None, explore=True)[0]) for _ in range(50)] != acts[:50]


def test_a_block_draws_each_seeds_own_stream():
    """Seed s's actions in a block [4, 3] are its actions alone, whatever the block."""
    block = _agent("toy-tradeoff", seed=0, seeds=(4, 3))
    x = np.zeros((2, 4), np.float32)
    got = np.stack([block.act(x, None, explore=True) for _ in range(200)])  # (200, 2)
    assert got.shape == (200, 2) and got.dtype == np.int64
    for k, seed in enumerate((4, 3)):
        solo = _agent("toy-tradeoff", seed=seed)
        alone = [int(solo.act(x[:1], None, explore=True)[0]) for _ in range(200)]
        assert got[:, k].tolist() == alone
    assert block.metrics() == [{}, {}]
    cont = _agent("Pendulum-v1", seed=0, seeds=(4, 3))
    a = cont.act(np.zeros((2, 3)), None, explore=True)
    assert a.shape == (2, 1) and a.dtype == np.float32
    assert a[1].tolist() == _agent("Pendulum-v1", seed=3).act(np.zeros((1, 3)), None,
                                                              explore=True)[0].tolist()


def test_continuous_actions_lie_in_the_box_and_fill_it():
    spaces = env_spaces("Pendulum-v1")
    agent = _agent("Pendulum-v1", seed=0)
    out = [agent.act(np.zeros((1, 3)), None, explore=True) for _ in range(2000)]
    assert all(a.shape == (1, spaces.action_dim) for a in out)
    acts = np.concatenate(out)
    assert acts.dtype == np.float32 and acts.shape == (2000, spaces.action_dim)
    assert (acts >= spaces.action_low).all() and (acts <= spaces.action_high).all()
    assert acts.min() < spaces.action_low[0] + 0.1 and acts.max() > spaces.action_high[0] - 0.1
    assert acts.mean() == pytest.approx(0.0, abs=0.1)


def test_state_dict_restores_the_action_stream():
    agent = _agent("toy-tradeoff", seed=1, seeds=(1, 2))
    x = np.zeros((2, 4), np.float32)
    for _ in range(7):
        agent.act(x, None, explore=True)
    state = agent.state_dict()
    ahead = [agent.act(x, None, explore=True).tolist() for _ in range(30)]
    fresh = _agent("toy-tradeoff", seed=99, seeds=(98, 99))
    fresh.load_state_dict(state)
    assert [fresh.act(x, None, explore=True).tolist() for _ in range(30)] == ahead


def test_it_never_learns_and_needs_no_warm_up():
    agent = _agent("toy-tradeoff", seed=0)
    assert agent.update(None, 10) is None  # type: ignore[arg-type]
    assert agent.metrics() == [{}]  # one (empty) dict per seed
    assert ALGOS["random"].batched  # one agent serves the block
    assert random_agent.Hyperparams().learning_starts == 0
