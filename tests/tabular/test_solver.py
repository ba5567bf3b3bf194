"""Exact DP over augmented states: hand-checked values, the paper's Remark, the issue's figures."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from adrl.envs import make_env
from adrl.tabular import solver as so
from adrl.tabular.toys import DeterministicToy, StochasticToy, TradeoffToy


def _v(q):
    return [qk.max(axis=-1) for qk in q]


def test_delay_free_tradeoff_q_by_hand():
    """Full information: fast always wins, V* = 1/(1-γ) = 20 in both states."""
    mdp = TradeoffToy().tabular()
    q = so.optimal_q(mdp, 0)
    assert len(q) == 1 and q[0].shape == (2, 1, 4)
    # Q*(s=0, ·): fast right bit 1 + γ·20, fast wrong 0 + 19, slow right 0.8 + 19, slow wrong 19
    np.testing.assert_allclose(q[0][0, 0], [20.0, 19.0, 19.8, 19.0], atol=1e-8)
    np.testing.assert_allclose(q[0][1, 0], [19.0, 20.0, 19.0, 19.8], atol=1e-8)


def test_one_step_delay_rewards_by_hand():
    """Δ=1, x = (s_{t-1}, a_{t-1}): the belief of s_t runs a_{t-1} forward."""
    mdp = TradeoffToy(q=0.1).tabular()
    q1 = so.optimal_q(mdp, 1, horizon=1)  # one step: Q = R_Δ
    # x = (s=0, a=fast b=0): s_t = 0 w.p. 0.9 → fast b=0 pays 0.9, slow b=0 pays 0.72
    np.testing.assert_allclose(q1[0][0, 0], [0.9, 0.1, 0.72, 0.08])
    # x = (s=1, a=slow b=1): s_t = 1 surely
    np.testing.assert_allclose(q1[0][1, 3], [0.0, 1.0, 0.0, 0.8])
    # level 1 = the episode start (s_0, null): s_0 is known
    np.testing.assert_allclose(q1[1][0, 0], [1.0, 0.0, 0.8, 0.0])


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_issue_figures_for_tradeoff_q01_delay5():
    """The issue's figures (uniform weight over S × A^Δ) are the "paper" fixed point."""
    mdp = TradeoffToy().tabular()
    best = so.uniform_value(_v(so.optimal_q(mdp, 5)))
    ratios = {kind: [round(so.uniform_value(so.policy_value(
        mdp, 5, so.ad_policy(mdp, 5, k, kind=kind))) / best, 3) for k in range(5)]
        for kind in so.AD_KINDS}
    assert ratios["paper"] == [0.878, 0.878, 0.928, 1.0, 1.0]
    # The AD-VI operator's own fixed point differs at Δτ=2 (the max inside E_b Q^τ_* is not
    # the Δ-policy's choice); Δτ ≥ 3 is still the best, and exact.
    assert ratios["operator"] == [0.878, 0.878, 0.878, 1.0, 1.0]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_ad_operator_fixed_point_does_not_depend_on_the_start():
    mdp = TradeoffToy().tabular()
    big_g = so.aux_expectation(mdp, 5, so.optimal_q(mdp, 2))
    ref = so.greedy(so.ad_operator_fixed_point(mdp, 5, big_g))
    rng = np.random.default_rng(0)
    for _ in range(3):
        q0 = [rng.normal(scale=20.0, size=gk.shape) for gk in big_g]
        pol = so.greedy(so.ad_operator_fixed_point(mdp, 5, big_g, q0=q0))
        v, v_ref = so.policy_value(mdp, 5, pol), so.policy_value(mdp, 5, ref)
        assert so.uniform_value(v) == pytest.approx(so.uniform_value(v_ref), abs=1e-8)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("delay", [1, 4])
def test_deterministic_remark_ad_fixed_point_is_optimal_for_every_aux_delay(delay):
    """Paper's Remark: in a deterministic MDP E_b Q^τ_* = Q*_Δ, so every Δτ is exact."""
    toy = DeterministicToy()  # horizon 100, γ = 1, terminating
    mdp = toy.tabular()
    v_opt = _v(so.optimal_q(mdp, delay))
    assert so.start_value(mdp, v_opt) == pytest.approx(1.0)
    for aux in range(delay):
        q_aux = so.optimal_q(mdp, aux)
        big_g = so.aux_expectation(mdp, delay, q_aux)
        for kind in so.AD_KINDS:
            v = so.policy_value(mdp, delay, so.ad_policy(mdp, delay, aux, kind=kind))
            for vk, ok in zip(v, v_opt, strict=True):
                np.testing.assert_allclose(vk, ok, atol=1e-9)
        for gk, qk in zip(big_g, so.optimal_q(mdp, delay), strict=True):
            np.testing.assert_allclose(gk, qk, atol=1e-9)  # the Remark itself


def test_stochastic_optimal_delayed_value_decreases_with_delay():
    """Undiscounted 100-step return from the start (the paper's γ=1): 100 with no delay, then
    1 + 0.9·99 = 90.1 for every Δ ≥ 1 (the belief of s_t only depends on a_{t-1})."""
    mdp = StochasticToy().tabular()
    ret = [so.start_value(mdp, _v(so.optimal_q(mdp, d, gamma=1.0, horizon=100)))
           for d in range(6)]
    np.testing.assert_allclose(ret, [100.0] + [90.1] * 5, atol=1e-9)
    disc = [so.uniform_value(_v(so.optimal_q(mdp, d))) for d in range(6)]
    assert disc[0] > disc[1]
    assert all(a >= b - 1e-9 for a, b in itertools.pairwise(disc))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_stochastic_every_aux_delay_has_the_same_fixed_point():
    mdp = StochasticToy().tabular()
    best = _v(so.optimal_q(mdp, 6))
    for aux in range(6):
        for kind in so.AD_KINDS:
            v = so.policy_value(mdp, 6, so.ad_policy(mdp, 6, aux, kind=kind))
            assert so.uniform_value(v) == pytest.approx(so.uniform_value(best), abs=1e-8)
            assert so.start_value(mdp, v) == pytest.approx(so.start_value(mdp, best), abs=1e-8)


def test_level_views_are_exactly_the_env_observations():
    """Every observation ObservationDelay produces is one of the solver's augmented states."""
    delay, env = 3, make_env("toy-tradeoff", delay=3, seed=0)
    views = {v.tobytes() for k in range(delay + 1)
             for v in so.level_views(2, 4, delay, k).reshape(-1, 2 + delay * 4)}
    assert len(views) == sum(2 * 4 ** (delay - k) for k in range(delay + 1))
    rng = np.random.default_rng(0)
    x, _ = env.reset(seed=0)
    for _ in range(300):
        assert x.tobytes() in views
        x, _, _, trunc, _ = env.step(int(rng.integers(4)))
        if trunc:
            x, _ = env.reset()


def test_policy_return_matches_monte_carlo():
    """The exact 100-step return of a fixed-point policy vs rollouts through the real env."""
    delay, toy = 3, TradeoffToy()
    mdp = toy.tabular()
    pol = so.ad_policy(mdp, delay, 0)
    exact = so.start_value(mdp, so.policy_value(mdp, delay, pol, gamma=1.0, horizon=100))
    lookup = {v.tobytes(): int(a) for k in range(delay + 1) for v, a in zip(
        so.level_views(2, 4, delay, k).reshape(-1, 2 + delay * 4), pol[k].reshape(-1),
        strict=True)}
    env = make_env("toy-tradeoff", delay=delay, seed=0)
    returns = []
    for ep in range(200):
        x, _ = env.reset(seed=ep)
        total, done = 0.0, False
        while not done:
            x, r, term, trunc, _ = env.step(lookup[x.tobytes()])
            total += float(r)
            done = term or trunc
        returns.append(total)
    stderr = np.std(returns) / np.sqrt(len(returns))
    assert abs(np.mean(returns) - exact) < 4 * stderr + 1e-9


def test_policy_from_lookup_round_trips_a_policy():
    mdp, delay = TradeoffToy().tabular(), 2
    pol = so.ad_policy(mdp, delay, 1)
    table = {v.tobytes(): int(a) for k in range(delay + 1) for v, a in zip(
        so.level_views(2, 4, delay, k).reshape(-1, 2 + delay * 4), pol[k].reshape(-1),
        strict=True)}
    back = so.policy_from_lookup(mdp, delay, lambda x: table.get(x.tobytes()))
    for a, b in zip(pol, back, strict=True):
        np.testing.assert_array_equal(a, b)
