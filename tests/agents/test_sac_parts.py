"""Shared SAC pieces: hand-checked losses and targets, the squashed Gaussian, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution
from torch.distributions.transforms import AffineTransform

from adrl.agents import sac_parts
from adrl.agents.sac_parts import (
    SacHyperparams,
    TanhGaussianActor,
    Temperature,
    TwinCritic,
    actor_loss,
    critic_loss,
    frozen,
    n_step_target,
    temperature_loss,
)
from adrl.errors import ConfigError


def t(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


def test_n_step_target_cuts_only_at_termination():
    # r^(n) = (1, 2), γ^m = (0.9, 0.81), V = 10: y = 1 + 9 = 10 ; the terminated one keeps r.
    y = n_step_target(t(1, 2), t(0.9, 0.81), t(0, 1), t(10, 10))
    torch.testing.assert_close(y, t(10, 2))


def test_critic_loss_sums_both_mean_squared_errors():
    # Q_1 − y = (0, 1) → 0.5; Q_2 − y = (−1, −1) → 1.0.
    assert critic_loss(t(1, 2), t(0, 0), t(1, 1)).item() == pytest.approx(1.5)


def test_actor_loss():
    # mean(0.5·1 − 2, 0.5·(−1) − 4) = mean(−1.5, −4.5) = −3
    assert actor_loss(t(1, -1), t(2, 4), torch.tensor(0.5)).item() == pytest.approx(-3.0)


def test_temperature_rises_when_entropy_is_below_target():
    temp = Temperature(0.2)
    assert temp.alpha.item() == pytest.approx(0.2)
    # log π = −0.5 (entropy estimate 0.5) above the target H̄ = −1: α must fall, so the gradient
    # on log α is positive. J = −α (log π + H̄) = −0.2 · (−1.5).
    loss = temperature_loss(temp, t(-0.5, -0.5), target_entropy=-1.0)
    assert loss.item() == pytest.approx(-0.2 * (-1.5))
    loss.backward()
    assert temp.log_alpha.grad is not None and temp.log_alpha.grad.item() > 0
    temp.log_alpha.grad = None
    temperature_loss(temp, t(2.0), target_entropy=-1.0).backward()  # entropy −2 < −1: α rises
    assert temp.log_alpha.grad.item() < 0


def test_squashed_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    low, high = np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32)
    actor = TanhGaussianActor(4, (16, 16), low, high)
    x = torch.randn(64, 4)
    a, logp = actor.sample(x, torch.Generator().manual_seed(1))
    mean, log_std = actor(x)
    dist = TransformedDistribution(
        Normal(mean, log_std.exp()),
        [TanhTransform(), AffineTransform(actor.bias, actor.scale)])
    # Away from saturation (where the 1e-6 stabiliser and atanh round-off are negligible).
    rows = ((a - actor.bias).abs() / actor.scale < 0.99).all(-1)
    assert rows.sum() > 32
    expected = dist.log_prob(a[rows].detach()).sum(-1)
    torch.testing.assert_close(logp[rows].detach(), expected.detach(), rtol=1e-3, atol=1e-3)


def test_actions_stay_in_asymmetric_bounds_and_mode_is_deterministic():
    low, high = np.array([-1.0, 2.0], np.float32), np.array([3.0, 2.5], np.float32)
    actor = TanhGaussianActor(3, (8,), low, high)
    with torch.no_grad():
        actor.mean.bias.fill_(50.0)  # saturate: tanh → 1 → the upper bound
        x = torch.randn(100, 3)
        a, logp = actor.sample(x)
        assert a.shape == (100, 2) and logp.shape == (100,) and torch.isfinite(logp).all()
        assert (a >= torch.as_tensor(low)).all() and (a <= torch.as_tensor(high)).all()
        torch.testing.assert_close(actor.mode(x), torch.as_tensor(high).expand(100, 2))


def test_log_std_is_squashed_into_its_range():
    actor = TanhGaussianActor(2, (4,), np.array([-1.0], np.float32), np.array([1.0], np.float32))
    with torch.no_grad():
        actor.log_std.bias.fill_(1e3)
        _, hi = actor(torch.zeros(1, 2))
        actor.log_std.bias.fill_(-1e3)
        _, lo = actor(torch.zeros(1, 2))
    assert hi.item() == pytest.approx(sac_parts.LOG_STD_MAX)
    assert lo.item() == pytest.approx(sac_parts.LOG_STD_MIN)


def test_twin_critic_shapes_and_heads():
    critic = TwinCritic(5, 2, (8, 8))
    x, a = torch.randn(7, 5), torch.randn(7, 2)
    q1, q2 = critic(x, a)
    assert q1.shape == q2.shape == (7,)
    torch.testing.assert_close(critic.q1_of(x, a), q1)
    torch.testing.assert_close(critic.q2_of(x, a), q2)
    torch.testing.assert_close(critic.min_q(x, a), torch.minimum(q1, q2))


def test_frozen_blocks_weight_gradients_but_not_the_action_gradient():
    critic = TwinCritic(2, 1, (4,))
    a = torch.zeros(3, 1, requires_grad=True)
    with frozen(critic):
        critic.min_q(torch.randn(3, 2), a).sum().backward()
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
