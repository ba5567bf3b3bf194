"""``--algo random``: seeded uniform actions within the action space; nothing to learn."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.agents import random_agent
from adrl.config import TrialConfig
from adrl.envs import env_spaces


def _agent(env: str, seed: int) -> random_agent.RandomAgent:
    config = TrialConfig(algo="random", env=env, delay=2, seed=seed, total_steps=100)
    return random_agent.build(config, env_spaces(env))


def test_discrete_actions_cover_every_action_uniformly_and_repeat_per_seed():
    agent = _agent("toy-tradeoff", seed=3)
    x = np.zeros(4, np.float32)
    acts = [agent.act(x, None, explore=True) for _ in range(4000)]
    assert all(isinstance(a, int) for a in acts)
    counts = np.bincount(acts, minlength=4)
    assert len(counts) == 4 and counts.min() > 900  # 1000 expected per action
    again = _agent("toy-tradeoff", seed=3)
    assert [again.act(x, None, explore=False) for _ in range(4000)] == acts
    other = _agent("toy-tradeoff", seed=4)
    assert [other.act(x, None, explore=True) for _ in range(50)] != acts[:50]


def test_continuous_actions_lie_in_the_box_and_fill_it():
    spaces = env_spaces("Pendulum-v1")
    agent = _agent("Pendulum-v1", seed=0)
    acts = np.stack([agent.act(np.zeros(3), None, explore=True) for _ in range(2000)])
    assert acts.dtype == np.float32 and acts.shape == (2000, spaces.action_dim)
    assert (acts >= spaces.action_low).all() and (acts <= spaces.action_high).all()
    assert acts.min() < spaces.action_low[0] + 0.1 and acts.max() > spaces.action_high[0] - 0.1
    assert acts.mean() == pytest.approx(0.0, abs=0.1)


def test_state_dict_restores_the_action_stream():
    agent = _agent("toy-tradeoff", seed=1)
    x = np.zeros(4, np.float32)
    for _ in range(7):
        agent.act(x, None, explore=True)
    state = agent.state_dict()
    ahead = [agent.act(x, None, explore=True) for _ in range(30)]
    fresh = _agent("toy-tradeoff", seed=99)
    fresh.load_state_dict(state)
    assert [fresh.act(x, None, explore=True) for _ in range(30)] == ahead


def test_it_never_learns_and_needs_no_warm_up():
    agent = _agent("toy-tradeoff", seed=0)
    assert agent.update(None, 10) is None  # type: ignore[arg-type]
    assert agent.metrics() == {}
    assert random_agent.Hyperparams().learning_starts == 0
