"""Tabular A-QL: the TD target by hand and convergence to the optimal delayed value."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.config import TrialConfig
from adrl.tabular import solver as so
from adrl.tabular.a_ql import AQLAgent
from adrl.tabular.qtable import Hyperparams, Transition
from adrl.tabular.toys import StochasticToy
from adrl.trial import Trial


def test_td_target_by_hand():
    ag = AQLAgent(Hyperparams(lr=0.5, lr_decay=0.0), n_actions=2, delay=1, gamma=0.9,
                  q_init=0.0, seed=0)
    ag.q.rows[b"x'"] = np.array([2.0, 4.0])
    ag.learn(Transition(b"x", None, 1, 1.0, 0.9, b"x'", None))
    assert ag.q.rows[b"x"].tolist() == [0.0, pytest.approx(0.5 * (1.0 + 0.9 * 4.0))]
    ag.learn(Transition(b"y", None, 0, 1.0, 0.0, b"x'", None))  # terminated: no bootstrap
    assert ag.q.rows[b"y"][0] == 0.5


def test_explores_with_epsilon_and_acts_greedily_in_evaluation():
    ag = AQLAgent(Hyperparams(epsilon=0.5), n_actions=2, delay=1, gamma=0.9, q_init=0.0,
                  seed=0)
    x = np.zeros(4, np.float32)
    ag.q.rows[x.tobytes()] = np.array([0.0, 1.0])
    acts = [ag.act(x, None, explore=True) for _ in range(4000)]
    assert abs(np.mean(np.array(acts) == 0) - 0.25) < 0.03
    assert all(ag.act(x, None, explore=False) == 1 for _ in range(10))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_learns_the_optimal_delayed_policy_on_the_stochastic_toy():
    """Δ=3: the learned greedy policy's exact 100-step return within 1% of the optimum (90.1)
    after 12k steps (it needs ~2× the steps AD-QL needs at Δ=4)."""
    delay = 3
    mdp = StochasticToy().tabular()
    best = so.start_value(mdp, [q.max(-1) for q in so.optimal_q(mdp, delay, gamma=1.0,
                                                                   horizon=100)])
    cfg = TrialConfig(algo="a-ql", env="toy-stochastic", delay=delay, seed=0,
                      total_steps=12000, eval_interval=12000, eval_episodes=1)
    trial = Trial(cfg)
    trial.run()
    q = trial.agent.agents[0].q  # the block's only seed (tabular learners: PerSeed)
    pol = so.policy_from_lookup(mdp, delay, lambda x: (
        int(np.argmax(q.rows[x.tobytes()])) if x.tobytes() in q.rows else None))
    got = so.start_value(mdp, so.policy_value(mdp, delay, pol, gamma=1.0, horizon=100))
    assert got >= 0.99 * best


def test_update_by_hand_with_the_step_size_schedule():
    """Q(x, a) += α_n [r + γ max Q(x', ·) − Q(x, a)], α_n = lr / (1 + c(n−1)); x' ≠ x."""
    ag = AQLAgent(Hyperparams(lr=0.8, lr_decay=0.5), n_actions=3, delay=1, gamma=0.9,
                  q_init=0.5, seed=0)
    ag.q.rows = {b"x": np.array([0.2, -0.4, 1.0]), b"x'": np.array([2.0, 4.0, -1.0])}
    ag.q.counts = {b"x": np.array([2, 0, 0]), b"x'": np.array([1, 1, 1])}
    # a = 0: the stored action's Q(x', 0) = 2 is not the max 4; Q(x) (the current view)
    # has max 1. Right target: 1.5 + 0.9·4 = 5.1; n = 3 → α = 0.4: 0.2 + 0.4·4.9 = 2.16.
    ag.learn(Transition(b"x", None, 0, 1.5, 0.9, b"x'", None))
    np.testing.assert_allclose(ag.q.rows[b"x"], [2.16, -0.4, 1.0])
    assert ag.q.counts[b"x"].tolist() == [3, 0, 0]
    assert ag.q.rows[b"x'"].tolist() == [2.0, 4.0, -1.0]
    # Terminated, again: n = 4 → α = 0.32: 2.16 + 0.32·(−2 − 2.16) = 0.8288.
    ag.learn(Transition(b"x", None, 0, -2.0, 0.0, b"x'", None))
    assert ag.q.rows[b"x"][0] == pytest.approx(0.8288)
    # An unvisited x' reads q_init: 1 + 0.9·0.5 = 1.45 from q_init 0.5 with α_1 = 0.8.
    ag.learn(Transition(b"y", None, 2, 1.0, 0.9, b"z", None))
    assert ag.q.rows[b"y"].tolist() == [0.5, 0.5, pytest.approx(0.5 + 0.8 * 0.95)]
    assert ag.updates == 3
