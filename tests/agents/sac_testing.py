"""Helpers for the SAC-family tests: tiny configs, hand-set 1-unit networks, fixed noise, the
SAC math written out by hand, and a replay that replays one batch.

The value tests (``test_*_update_by_hand``) build an agent whose every network has one hidden
unit (``hidden=(1,)``) and weights set here by hand — online and target critics, both actors and
both temperatures all different — replace the agent's Gaussian noise by a fixed pattern, feed one
batch whose x, x', x^τ, x^τ', rewards, discounts and termination flags all differ, and compare
the agent's losses, gradients and parameters after its optimiser steps with what the functions
below compute from the paper's formulas. Nothing here calls the agent's own math
(``adrl.agents.sac_parts`` losses, targets or ``sample``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
import torch
from torch import nn

from adrl.config import TrialConfig
from adrl.replay import TransitionBatch

TINY = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5, "autotune": False}

# One-update value tests: 1-unit nets, distinct learning rates (a step taken by the wrong
# optimiser shows), a large Polyak factor (the target update shows), γ = 0.9; n stays each
# algorithm's default (the batch's discounts γ^m are what the update must use).
VALUE_HP: dict[str, Any] = {
    "hidden": (1,), "batch_size": 3, "learning_starts": 4, "actor_every": 1, "autotune": True,
    "init_alpha": 0.2, "actor_lr": 0.01, "critic_lr": 0.02, "alpha_lr": 0.03, "tau": 0.25,
    "gamma": 0.9,
}
AUX_ALPHA0 = 0.7  # α^τ's start in AD-SAC, set by hand (α starts at init_alpha = 0.2)
ADAM_EPS = 1e-8

# The hand batch: B = 3 rows. Row 0 looks the full n = 3 steps ahead (γ^3), row 1 terminated
# after 2 steps (γ^2, no bootstrap), row 2 was cut after 1 step by the episode's end without
# termination (γ^1, bootstraps).
REWARD = (1.0, -0.5, 2.0)
DISCOUNT = (0.9**3, 0.9**2, 0.9)
TERMINATED = (0.0, 1.0, 0.0)
ACTION = (-1.3, 0.4, 1.1)  # within Pendulum's [-2, 2]


def tiny_config(algo: str, *, env: str = "Pendulum-v1", delay: int = 3,
                aux_delay: int | None = None, **hp: Any) -> TrialConfig:
    """A config with 8-unit networks, batch 4, 5 warm-up steps and a fixed α = 0.2."""
    return TrialConfig(algo=algo, env=env, delay=delay, aux_delay=aux_delay, seed=0,
                       total_steps=1000, hparams={**TINY, **hp})


def value_config(algo: str, *, delay: int = 3, aux_delay: int | None = None,
                 **hp: Any) -> TrialConfig:
    """The config of the one-update value tests (:data:`VALUE_HP`), on Pendulum-v1."""
    return TrialConfig(algo=algo, env="Pendulum-v1", delay=delay, aux_delay=aux_delay, seed=0,
                       total_steps=1000, hparams={**VALUE_HP, **hp})


def _pattern(shape: tuple[int, ...], phase: float, amp: float = 1.0) -> np.ndarray:
    """Deterministic, non-repeating values in [−amp, amp] (no two entries or rows equal)."""
    k = np.arange(int(np.prod(shape)), dtype=np.float64).reshape(shape)
    return (amp * np.sin(1.37 * k + 2.1 * phase + 0.4 * k * k / (k.size + 1))).astype(
        np.float32)


def value_batch(state_dim: int, action_dim: int, delay: int, aux_delay: int | None
                ) -> TransitionBatch:
    """Three transitions whose x, x', x^τ, x^τ', rewards, discounts and flags all differ."""
    b = len(REWARD)

    def views(k: int | None, phase: float) -> np.ndarray | None:
        if k is None:
            return None
        return _pattern((b, state_dim + k * action_dim), phase)

    return TransitionBatch(
        obs=views(delay, 0.1), aux_obs=views(aux_delay, 0.7),
        action=np.tile(np.array(ACTION, np.float32)[:, None], (1, action_dim)),
        reward=np.array(REWARD, np.float32), next_obs=views(delay, 1.3),
        next_aux_obs=views(aux_delay, 1.9), discount=np.array(DISCOUNT, np.float32),
        terminated=np.array(TERMINATED, np.float32),
    )


class FakeReplay:
    """Returns one fixed batch and records what each ``sample`` call asked for."""

    def __init__(self, batch: TransitionBatch):
        self.batch = batch
        self.calls: list[dict[str, Any]] = []

    def sample(self, batch_size: int, **kwargs: Any) -> TransitionBatch:
        self.calls.append(kwargs)
        return self.batch


class FixedCoin:
    """Stands in for the agent's numpy generator: ``random()`` always returns ``value``."""

    def __init__(self, value: float):
        self.value = value

    def random(self) -> float:
        return self.value


def fix_sample(actor: nn.Module, action: float, log_prob: float) -> list[int]:
    """Make ``actor.sample`` return constant (action, log π) but keep the graph to its weights
    (the behaviour-rule tests). Returns a list collecting the width of every input sampled on.
    """
    real = actor.sample
    widths: list[int] = []

    def sample(x: torch.Tensor, generator: torch.Generator | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        widths.append(x.shape[-1])
        a, lp = real(x, generator)
        return action + 0.0 * a, log_prob + 0.0 * lp

    actor.sample = sample  # type: ignore[method-assign]
    return widths


def widths_seen(module: torch.nn.Module) -> list[int]:
    """Record the input width of every forward call of ``module`` (a forward pre-hook)."""
    seen: list[int] = []
    module.register_forward_pre_hook(lambda _m, args: seen.append(args[0].shape[-1]))
    return seen


# ------------------------------------------------------------------------- hand-set networks
@torch.no_grad()
def set_critic(critic: nn.Module, phase: float, action_dim: int = 1) -> None:
    """Give Q_1 and Q_2 of a 1-unit ``TwinCritic`` distinct weights.

    Q_1 rises and Q_2 falls with the action (weights ±0.6 on it), so min(Q_1, Q_2) picks
    each head in some row; the hidden bias 3 keeps the ReLU active (every weight learns).
    """
    for i, head in enumerate((critic.q1, critic.q2)):
        w1 = head[0].weight  # (1, D + A)
        w1.copy_(torch.from_numpy(_pattern(tuple(w1.shape), phase + 3.0 * i, amp=0.15)))
        w1[0, -action_dim:] += 0.6 if i == 0 else -0.6
        head[0].bias.fill_(3.0)
        head[2].weight.fill_(0.6 + 0.1 * math.sin(phase + 1.0 + i))
        head[2].bias.fill_(math.cos(2.0 * phase) + 0.05 * i)


@torch.no_grad()
def set_actor(actor: nn.Module, phase: float) -> None:
    """Give a 1-unit ``TanhGaussianActor`` distinct weights: its mean changes sign across the
    batch's inputs; the hidden bias 1.5 keeps the ReLU active."""
    w = actor.body[0].weight
    w.copy_(torch.from_numpy(_pattern(tuple(w.shape), phase, amp=0.2)))
    actor.body[0].bias.fill_(1.5)
    gain = 1.0 + 0.3 * math.sin(phase + 0.5)
    actor.mean.weight.fill_(gain)
    actor.mean.bias.fill_(-1.5 * gain + 0.2 * math.cos(phase))
    actor.log_std.weight.fill_(0.4 * math.cos(phase + 0.2))
    actor.log_std.bias.fill_(-1.0 + 0.2 * math.sin(3.0 * phase))


def params(module: nn.Module) -> dict[str, torch.Tensor]:
    """A detached copy of the module's parameters by name."""
    return {k: v.detach().clone() for k, v in module.named_parameters()}


def grads(module: nn.Module) -> dict[str, torch.Tensor | None]:
    """The ``.grad`` the module's parameters hold (None where none)."""
    return {k: None if v.grad is None else v.grad.clone() for k, v in module.named_parameters()}


def noise(shape: tuple[int, ...]) -> torch.Tensor:
    """The fixed 'standard normal' draw of every reparameterised sample (see fixed_noise)."""
    return torch.from_numpy(_pattern(shape, 0.25, amp=1.2))


@contextmanager
def fixed_noise(monkeypatch: pytest.MonkeyPatch, generator: torch.Generator) -> Iterator[None]:
    """``torch.randn(shape, generator=generator)`` returns :func:`noise` (shape) inside."""
    real = torch.randn

    def randn(*args: Any, generator: torch.Generator | None = None, **kw: Any) -> torch.Tensor:
        if generator is gen:
            shape = tuple(args[0]) if len(args) == 1 else tuple(args)
            return noise(shape).to(kw.get("dtype") or torch.float32)
        return real(*args, generator=generator, **kw)

    gen = generator
    with monkeypatch.context() as m:
        m.setattr(torch, "randn", randn)
        yield


# ------------------------------------------------------------------------- the math by hand
def hand_q(p: dict[str, torch.Tensor], head: str, x: torch.Tensor, a: torch.Tensor
           ) -> torch.Tensor:
    """Q_head(x, a) = w2 · relu(W1 [x; a] + b1) + b2 for a 1-unit critic, (B,)."""
    z = torch.cat([x, a], dim=-1)
    h = torch.relu(z @ p[f"{head}.0.weight"].T + p[f"{head}.0.bias"])
    assert (h > 0).all(), "hand-set weights must keep the ReLU active"
    return (h @ p[f"{head}.2.weight"].T + p[f"{head}.2.bias"]).squeeze(-1)


def hand_sample(p: dict[str, torch.Tensor], x: torch.Tensor, low: float = -2.0,
                high: float = 2.0) -> tuple[torch.Tensor, torch.Tensor]:
    """â = c + s·tanh(μ + σ ε) and log π(â|x) for a 1-unit actor with the fixed noise ε.

    log σ = −5 + 3.5 (tanh(ℓ) + 1) squashes the raw head ℓ into [−5, 2];
    log π = Σ_j [log N(u; μ, σ) − log(s (1 − tanh² u) + 1e-6)].
    """
    h = torch.relu(x @ p["body.0.weight"].T + p["body.0.bias"])
    assert (h > 0).all(), "hand-set weights must keep the ReLU active"
    mu = h @ p["mean.weight"].T + p["mean.bias"]
    log_std = -5.0 + 3.5 * (torch.tanh(h @ p["log_std.weight"].T + p["log_std.bias"]) + 1.0)
    eps = noise(tuple(mu.shape))
    u = mu + log_std.exp() * eps
    s, c = (high - low) / 2.0, (high + low) / 2.0
    log_normal = -0.5 * eps**2 - log_std - 0.5 * math.log(2.0 * math.pi)
    log_prob = (log_normal - torch.log(s * (1.0 - torch.tanh(u) ** 2) + 1e-6)).sum(-1)
    return c + s * torch.tanh(u), log_prob


def loss_and_grads(p: dict[str, torch.Tensor],
                   loss_of: Callable[[dict[str, torch.Tensor]], torch.Tensor]
                   ) -> tuple[float, dict[str, torch.Tensor]]:
    """The loss at ``p`` and its gradient by autograd on the hand-written expression."""
    leaves = {k: v.clone().requires_grad_(True) for k, v in p.items()}
    loss = loss_of(leaves)
    g = torch.autograd.grad(loss, list(leaves.values()))
    return loss.item(), dict(zip(leaves, g, strict=True))


def adam_first_step(p: dict[str, torch.Tensor], g: dict[str, torch.Tensor], lr: float
                    ) -> dict[str, torch.Tensor]:
    """A fresh Adam's first step (bias-corrected m = g, v = g²): θ − lr · g / (|g| + ε)."""
    return {k: p[k] - lr * g[k] / (g[k].abs() + ADAM_EPS) for k in p}


def polyak(target: dict[str, torch.Tensor], online: dict[str, torch.Tensor], tau: float
           ) -> dict[str, torch.Tensor]:
    """θ̂ ← (1 − τ) θ̂ + τ θ."""
    return {k: (1.0 - tau) * target[k] + tau * online[k] for k in target}


def assert_params(actual: dict[str, torch.Tensor], expected: dict[str, torch.Tensor],
                  what: str, atol: float = 2e-6) -> None:
    assert actual.keys() == expected.keys()
    for k in actual:
        torch.testing.assert_close(actual[k], expected[k], rtol=0.0, atol=atol,
                                   msg=lambda m, k=k: f"{what} {k}: {m}")


def assert_grads(actual: dict[str, torch.Tensor | None], expected: dict[str, torch.Tensor],
                 what: str) -> None:
    assert actual.keys() == expected.keys()
    for k, g in actual.items():
        assert g is not None, f"{what} {k}: no gradient"
        torch.testing.assert_close(g, expected[k], rtol=1e-4, atol=1e-6,
                                   msg=lambda m, k=k: f"{what} {k}: {m}")


def batch_tensors_by_hand(batch: TransitionBatch) -> dict[str, torch.Tensor]:
    """The batch's fields as float32 tensors (absent views left out)."""
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in batch._asdict().items()
            if v is not None}



def assert_both_sides_win(first: torch.Tensor, second: torch.Tensor, what: str) -> None:
    """The hand-set weights must make a min(first, second) pick each side in some row, so a
    copy that reads one side only (or takes the max) changes the numbers."""
    assert (first < second).any() and (first > second).any(), f"{what}: {first} vs {second}"


# Weight phases of the value tests, chosen (and checked in each test by assert_both_sides_win)
# so that every min in the targets and policy losses picks each side in some row.
PHASES = {"actor": 1.7, "critic": 0.9, "critic_target": 2.3, "aux_actor": 5.7}


def hand_set(agent: Any) -> None:
    """Set every network of a SAC-family agent by hand (online ≠ target critic, π ≠ π^τ)."""
    for name, phase in PHASES.items():
        module = getattr(agent, name, None)
        if module is None:
            continue
        (set_actor if "actor" in name else set_critic)(module, phase)
    if hasattr(agent, "aux_alpha"):
        with torch.no_grad():
            agent.aux_alpha.log_alpha.fill_(math.log(AUX_ALPHA0))


def check_sac_update(agent: Any, p0: dict[str, dict[str, torch.Tensor]], b: dict[str, Any],
                     log_alpha0: float, critic_in: torch.Tensor, next_critic_in: torch.Tensor,
                     action_dim: int, adam_eps: float = 1e-8) -> None:
    """One SAC-style ``update`` (one critic, one actor, one α step, Polyak) checked by hand.

    Shared by A-SAC / SAC and BPQL, which differ only in what the critics read: the actor always
    samples on x_t / x_{t+m} (``b["obs"]`` / ``b["next_obs"]``); the critics read ``critic_in``
    at t and ``next_critic_in`` at t + m (x for A-SAC, the true state s for BPQL)::

        y = r^(n) + γ^m (1 − term) · (min_i Q̂_i(c_{t+m}, â') − α log π(â'|x_{t+m})),
        L_Q = Σ_i mean (Q_i(c_t, a_t) − y)²,  L_π = mean[α log π(â|x_t) − min_i Q_i(c_t, â)]
        (Q after its step),  J(log α) = mean[−α (log π(â|x_t) − |A|)]
    """
    import math

    hp = agent.hp
    x, a, r, x2 = b["obs"], b["action"], b["reward"], b["next_obs"]
    alpha = hp.init_alpha

    # Critic target from the *target* critics, the next action sampled on x_{t+m}.
    a2, logp2 = hand_sample(p0["actor"], x2)
    qt1, qt2 = (hand_q(p0["critic_target"], h, next_critic_in, a2) for h in ("q1", "q2"))
    assert_both_sides_win(qt1, qt2, "target min")
    y = r + b["discount"] * (1.0 - b["terminated"]) * (torch.minimum(qt1, qt2) - alpha * logp2)

    def critic_loss(p: dict[str, torch.Tensor]) -> torch.Tensor:
        return sum(((hand_q(p, h, critic_in, a) - y) ** 2).mean()  # type: ignore[return-value]
                   for h in ("q1", "q2"))

    loss_q, g_q = loss_and_grads(p0["critic"], critic_loss)
    assert agent.metrics()["critic_loss"] == pytest.approx(loss_q, rel=1e-5)
    assert_grads(grads(agent.critic), g_q, "critic")
    q_after = adam_first_step(p0["critic"], g_q, hp.critic_lr)
    assert_params(params(agent.critic), q_after, "critic")

    # Actor step against the updated online critics.
    a_new, _ = hand_sample(p0["actor"], x)
    assert_both_sides_win(hand_q(q_after, "q1", critic_in, a_new),
                          hand_q(q_after, "q2", critic_in, a_new), "actor min")

    def actor_loss(p: dict[str, torch.Tensor]) -> torch.Tensor:
        a_hat, logp = hand_sample(p, x)
        q = torch.minimum(hand_q(q_after, "q1", critic_in, a_hat),
                          hand_q(q_after, "q2", critic_in, a_hat))
        return (alpha * logp - q).mean()

    loss_pi, g_pi = loss_and_grads(p0["actor"], actor_loss)
    assert agent.metrics()["actor_loss"] == pytest.approx(loss_pi, rel=1e-5)
    assert_grads(grads(agent.actor), g_pi, "actor")
    assert_params(params(agent.actor), adam_first_step(p0["actor"], g_pi, hp.actor_lr), "actor")

    # Temperature: d J / d log α = −α · mean(log π + H̄) with H̄ = −|A|, one Adam step.
    _, logp = hand_sample(p0["actor"], x)
    g_alpha = -alpha * (logp - action_dim).mean()
    log_alpha1 = log_alpha0 - hp.alpha_lr * g_alpha / (g_alpha.abs() + adam_eps)
    assert agent.alpha.log_alpha.grad.item() == pytest.approx(g_alpha.item(), rel=1e-5)
    assert agent.alpha.log_alpha.item() == pytest.approx(log_alpha1.item(), abs=1e-6)
    assert agent.metrics()["alpha"] == pytest.approx(math.exp(log_alpha1.item()), rel=1e-5)

    # Targets move a fraction τ towards the *updated* online critics.
    assert_params(params(agent.critic_target), polyak(p0["critic_target"], q_after, hp.tau),
                  "critic_target")
