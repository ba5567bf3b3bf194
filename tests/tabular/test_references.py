"""adrl.tabular.references: exact normalization ends of the toys, by hand and by rollouts."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.envs import make_env
from adrl.tabular.references import noisy, optimal_return, random_return, toy_references
from adrl.tabular.toys import StochasticToy, TabularMDP, TradeoffToy


def test_two_state_chain_by_hand():
    # state 0 → 1 whatever the action; action 1 pays 1 in state 0, nothing else pays.
    P = np.zeros((2, 2, 2))
    P[:, :, 1] = 1.0
    R = np.array([[0.0, 1.0], [0.0, 0.0]])
    mdp = TabularMDP(P, R, np.array([1.0, 0.0]), 1.0)
    assert random_return(mdp, 3) == pytest.approx(0.5)  # one paying step, half the time
    assert optimal_return(mdp, 0, 3) == pytest.approx(1.0)
    half = noisy(mdp, 0.5)  # a uniform action half of the time: R' = 0.75, 0.25 in state 0
    np.testing.assert_allclose(half.R[0], [0.25, 0.75])
    assert optimal_return(half, 0, 3) == pytest.approx(0.75)


def test_tradeoff_figures_match_the_docs():
    rand, opt = toy_references("toy-tradeoff", 5)
    assert opt == pytest.approx(80.32) and rand == pytest.approx(45.0)
    assert toy_references("toy-tradeoff", 4)[1] == pytest.approx(80.32)  # delay-independent here
    assert toy_references("toy-stochastic", 3)[1] == pytest.approx(90.1)
    with pytest.raises(KeyError):
        toy_references("CartPole-v1", 3)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_random_return_matches_rollouts_with_action_noise():
    p, env = 0.3, make_env("toy-stochastic", delay=2, noise_p=0.3, seed=0)
    exact = random_return(noisy(StochasticToy().tabular(), p), 100)
    assert toy_references("toy-stochastic", 2, p)[0] == pytest.approx(exact)
    rng = np.random.default_rng(0)
    returns = []
    for ep in range(300):
        env.reset(seed=ep)
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
            total, done = total + float(r), term or trunc
        returns.append(total)
    assert abs(np.mean(returns) - exact) < 4 * np.std(returns) / np.sqrt(len(returns)) + 1e-9


def test_env_kwargs_change_the_model():
    q3 = toy_references("toy-tradeoff", 5, env_kwargs={"q": 0.3})[1]
    assert q3 == pytest.approx(optimal_return(TradeoffToy(q=0.3).tabular(), 5, 100))
    assert q3 == pytest.approx(80.2)  # q = 0.1 gives 80.32
