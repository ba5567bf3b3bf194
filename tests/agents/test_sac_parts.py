"""Shared SAC pieces: hand-checked losses and targets (per seed), the squashed Gaussian, the
seed-stacked networks (a seed's weights and noise are its own, alone or in a block), validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution
from torch.distributions.transforms import AffineTransform

from adrl.agents import sac_parts
from adrl.agents.nets import init_generators
from adrl.agents.sac_parts import (
    SacHyperparams,
    TanhGaussianActor,
    Temperature,
    TwinCritic,
    actor_loss,
    critic_loss,
    frozen,
    gaussian_noise,
    n_step_target,
    soft_value,
    temperature_loss,
)
from adrl.errors import ConfigError


def t(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


def gens(*seeds: int, tag: int = 1) -> list[torch.Generator]:
    return init_generators(seeds, tag)


def actor(in_dim: int, hidden: tuple[int, ...], low: np.ndarray, high: np.ndarray,
          seeds: tuple[int, ...] = (0,)) -> TanhGaussianActor:
    return TanhGaussianActor(in_dim, hidden, low, high, gens(*seeds))


def noise_gens(*seeds: int) -> list[torch.Generator]:
    return [torch.Generator().manual_seed(s) for s in seeds]


def test_n_step_target_cuts_only_at_termination():
    # Seed 0: r^(n) = (1, 2), γ^m = (0.9, 0.81), V = 10: y = 1 + 9 = 10; the terminated one
    # keeps r. Seed 1: another row pattern, elementwise the same rule.
    y = n_step_target(torch.stack([t(1, 2), t(0, 3)]), torch.stack([t(0.9, 0.81), t(0.5, 0.9)]),
                      torch.stack([t(0, 1), t(1, 0)]), torch.stack([t(10, 10), t(4, 2)]))
    torch.testing.assert_close(y, torch.stack([t(10, 2), t(0, 4.8)]))


def test_soft_value_uses_each_seeds_alpha():
    # Q − α_k log π: seed 0 with α 0.5, seed 1 with α 2.
    v = soft_value(torch.stack([t(1, 2), t(1, 2)]), t(0.5, 2.0), torch.stack([t(2, -2), t(2, -2)]))
    torch.testing.assert_close(v, torch.stack([t(0, 3), t(-3, 6)]))


def test_critic_loss_sums_both_mean_squared_errors_per_seed():
    # Seed 0: Q_1 − y = (0, 1) → 0.5; Q_2 − y = (−1, −1) → 1.0. Seed 1: (2, 0) → 2; (0, 0) → 0.
    loss = critic_loss(torch.stack([t(1, 2), t(3, 1)]), torch.stack([t(0, 0), t(1, 1)]),
                       torch.stack([t(1, 1), t(1, 1)]))
    torch.testing.assert_close(loss, t(1.5, 2.0))


def test_actor_loss_per_seed():
    # Seed 0, α 0.5: mean(0.5·1 − 2, 0.5·(−1) − 4) = −3; seed 1, α 2: mean(2·2 − 1, 0 − 1) = 1.
    loss = actor_loss(torch.stack([t(1, -1), t(2, 0)]), torch.stack([t(2, 4), t(1, 1)]),
                      t(0.5, 2.0))
    torch.testing.assert_close(loss, t(-3.0, 1.0))


def test_temperature_rises_when_entropy_is_below_target_per_seed():
    temp = Temperature(0.2, n_seeds=2)
    assert temp.log_alpha.shape == (2,)
    torch.testing.assert_close(temp.alpha, t(0.2, 0.2))
    # Seed 0: log π = −0.5 (entropy estimate 0.5) above the target H̄ = −1: α must fall, so
    # the gradient on log α is positive; J = −α (log π + H̄) = −0.2 · (−1.5).
    # Seed 1: log π = 2 (entropy −2 below −1): α must rise (negative gradient).
    loss = temperature_loss(temp, torch.stack([t(-0.5, -0.5), t(2.0, 2.0)]), target_entropy=-1.0)
    torch.testing.assert_close(loss, t(-0.2 * (-1.5), -0.2 * 1.0))
    loss.sum().backward()
    assert temp.log_alpha.grad is not None
    assert temp.log_alpha.grad[0] > 0 and temp.log_alpha.grad[1] < 0
    torch.testing.assert_close(temp.log_alpha.grad, loss.detach())  # d(α c)/d log α = α c


def test_squashed_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    low, high = np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32)
    pi = actor(4, (16, 16), low, high, seeds=(0, 1))
    x = torch.randn(2, 64, 4)
    a, logp = pi.sample(x, noise_gens(1, 2))
    assert a.shape == (2, 64, 2) and logp.shape == (2, 64)
    mean, log_std = pi(x)
    dist = TransformedDistribution(
        Normal(mean, log_std.exp()),
        [TanhTransform(), AffineTransform(pi.bias, pi.scale)])
    # Away from saturation (where the 1e-6 stabiliser and atanh round-off are negligible).
    rows = ((a - pi.bias).abs() / pi.scale < 0.99).all(-1)
    assert rows.sum() > 64
    expected = dist.log_prob(a.detach()).sum(-1)[rows]
    torch.testing.assert_close(logp[rows].detach(), expected.detach(), rtol=1e-3, atol=1e-3)


def test_actions_stay_in_asymmetric_bounds_and_mode_is_deterministic():
    low, high = np.array([-1.0, 2.0], np.float32), np.array([3.0, 2.5], np.float32)
    pi = actor(3, (8,), low, high)
    with torch.no_grad():
        pi.mean.bias.fill_(50.0)  # saturate: tanh → 1 → the upper bound
        x = torch.randn(1, 100, 3)
        a, logp = pi.sample(x, noise_gens(0))
        assert a.shape == (1, 100, 2) and logp.shape == (1, 100) and torch.isfinite(logp).all()
        assert (a >= torch.as_tensor(low)).all() and (a <= torch.as_tensor(high)).all()
        torch.testing.assert_close(pi.mode(x), torch.as_tensor(high).expand(1, 100, 2))


def test_log_std_is_squashed_into_its_range():
    pi = actor(2, (4,), np.array([-1.0], np.float32), np.array([1.0], np.float32))
    with torch.no_grad():
        pi.log_std.bias.fill_(1e3)
        _, hi = pi(torch.zeros(1, 1, 2))
        pi.log_std.bias.fill_(-1e3)
        _, lo = pi(torch.zeros(1, 1, 2))
    assert hi.item() == pytest.approx(sac_parts.LOG_STD_MAX)
    assert lo.item() == pytest.approx(sac_parts.LOG_STD_MIN)


def test_a_seeds_actor_weights_and_noise_are_its_own_in_a_block():
    low, high = np.array([-1.0], np.float32), np.array([1.0], np.float32)
    block, alone = actor(3, (8, 8), low, high, (5, 6, 7)), actor(3, (8, 8), low, high, (6,))
    for (name, p), q in zip(block.named_parameters(), alone.parameters(), strict=True):
        assert torch.equal(p[1], q[0]), name
    x = torch.randn(1, 4, 3)
    block_gens, alone_gens = noise_gens(50, 60, 70), noise_gens(60)
    a_block, lp_block = block.sample(x.expand(3, -1, -1), block_gens)
    a_alone, lp_alone = alone.sample(x, alone_gens)
    torch.testing.assert_close(a_block[1:2], a_alone)
    torch.testing.assert_close(lp_block[1:2], lp_alone)
    assert not torch.allclose(a_block[0], a_block[1])  # other seeds: other weights / noise
    assert torch.equal(block_gens[1].get_state(), alone_gens[0].get_state())


def test_gaussian_noise_draws_per_seed_and_skips_undrawn_seeds():
    g = noise_gens(1, 2, 3)
    eps = gaussian_noise(g, (4, 2), draw=np.array([True, False, True]))
    assert eps.shape == (3, 4, 2) and torch.equal(eps[1], torch.zeros(4, 2))
    # Seed 1's generator did not move; seeds 0 and 2 drew what they draw alone.
    assert torch.equal(g[1].get_state(), noise_gens(2)[0].get_state())
    torch.testing.assert_close(eps[2], gaussian_noise(noise_gens(3), (4, 2))[0])
    assert not torch.equal(g[0].get_state(), noise_gens(1)[0].get_state())


def test_twin_critic_stacks_q1_then_q2_of_every_seed():
    critic = TwinCritic(5, 2, (8, 8), gens(1, 2, 3, tag=10), gens(1, 2, 3, tag=20))
    assert critic.net[0].weight.shape == (6, 7, 8)  # 2K members, (D + A, hidden)
    x, a = torch.randn(3, 7, 5), torch.randn(3, 7, 2)
    q1, q2 = critic(x, a)
    assert q1.shape == q2.shape == (3, 7)
    assert not torch.allclose(q1, q2)
    torch.testing.assert_close(critic.q1_of(x, a), q1)
    torch.testing.assert_close(critic.q2_of(x, a), q2)
    torch.testing.assert_close(critic.min_q(x, a), torch.minimum(q1, q2))
    # Member k is seed k's Q_1, member K + k its Q_2: compare with seed 2 built alone.
    alone = TwinCritic(5, 2, (8, 8), gens(2, tag=10), gens(2, tag=20))
    for p, q in zip(critic.parameters(), alone.parameters(), strict=True):
        assert torch.equal(p[1], q[0]) and torch.equal(p[4], q[1])
    q1_alone, q2_alone = alone(x[1:2], a[1:2])
    torch.testing.assert_close(q1[1:2], q1_alone)
    torch.testing.assert_close(q2[1:2], q2_alone)
    # Q_1 and Q_2 on different inputs in one pass.
    x2, a2 = torch.randn(3, 7, 5), torch.randn(3, 7, 2)
    first, second = critic.q1_and_q2_of(x, a, x2, a2)
    torch.testing.assert_close(first, q1)
    torch.testing.assert_close(second, critic.q2_of(x2, a2))


def test_a_seeds_gradient_is_its_own_loss_gradient():
    critic = TwinCritic(2, 1, (4,), gens(1, 2, tag=10), gens(1, 2, tag=20))
    x, a, y = torch.randn(2, 5, 2), torch.randn(2, 5, 1), torch.randn(2, 5)
    loss = critic_loss(*critic(x, a), y)
    loss.sum().backward()
    g_block = [p.grad.clone() for p in critic.parameters()]
    alone = TwinCritic(2, 1, (4,), gens(2, tag=10), gens(2, tag=20))
    critic_loss(*alone(x[1:], a[1:]), y[1:]).sum().backward()
    for gb, ga in zip(g_block, (p.grad for p in alone.parameters()), strict=True):
        torch.testing.assert_close(gb[[1, 3]], ga)


def test_frozen_blocks_weight_gradients_but_not_the_action_gradient():
    critic = TwinCritic(2, 1, (4,), gens(0, tag=10), gens(0, tag=20))
    a = torch.zeros(1, 3, 1, requires_grad=True)
    with frozen(critic):
        critic.min_q(torch.randn(1, 3, 2), a).sum().backward()
    assert a.grad is not None
    assert all(p.grad is None and p.requires_grad for p in critic.parameters())


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actor_lr", -1.0, "actor_lr=-1.0 must be > 0"),
        ("gamma", 1.5, "gamma=1.5 must be in (0, 1]"),
        ("tau", 0.0, "tau=0.0 must be in (0, 1]"),
        ("hidden", (), "hidden=() must be a non-empty tuple"),
        ("batch_size", 0, "batch_size=0 must be an integer >= 1"),
        ("n_step", 1.5, "n_step=1.5 must be an integer >= 1"),
        ("learning_starts", 3, "learning_starts=3 must be >= n_step+1=4"),
        ("init_alpha", math.nan, "init_alpha=nan must be > 0"),
        ("autotune", "yes", "autotune='yes' must be true or false"),
    ],
)
def test_hyperparams_name_the_bad_field(field, value, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]").replace("+", r"\+")):
        SacHyperparams(**{field: value})


def test_defaults_are_the_papers():
    hp = SacHyperparams()
    assert (hp.hidden, hp.batch_size, hp.gamma, hp.actor_lr, hp.critic_lr, hp.alpha_lr,
            hp.init_alpha, hp.tau, hp.n_step, hp.actor_every, hp.buffer_size,
            hp.learning_starts) == ((256, 256), 256, 0.99, 3e-4, 1e-3, 1e-3, 0.2, 5e-3, 3, 2,
                                    1_000_000, 5_000)
    assert SacHyperparams(hidden=[64, 64]).hidden == (64, 64)  # type: ignore[arg-type]
