"""Helpers for the SAC-family tests: tiny configs, hand-set 1-unit networks, fixed noise, the
SAC math written out by hand, and a replay that replays one batch.

The value tests (``test_*_update_by_hand``) build an agent whose every network has one hidden
unit (``hidden=(1,)``) and weights set here by hand — online and target critics, both actors and
both temperatures all different — replace the agent's Gaussian noise by a fixed pattern, feed one
batch whose x, x', x^τ, x^τ', rewards, discounts and termination flags all differ, and compare
the agent's losses, gradients and parameters after its optimiser steps with what the functions
below compute from the paper's formulas. Nothing here calls the agent's own math
(``adrl.agents.sac_parts`` losses, targets or ``sample``).

The agents are seed-stacked blocks (K seeds on a leading axis; a twin critic is one stack of 2K
members: seed k's Q_1 at k, its Q_2 at K + k). The hand math works on one seed's networks in
``nn.Linear`` layout (weight (out, in), bias (out,)): :func:`seed_params` reads seed k's slice
out of the stacks in that layout, :func:`write_seed_params` writes one back. The value tests run
a block of K = 1; the block tests (``check_block_equals_singles``) compare a K = 3 block with
three single-seed agents, slice by slice.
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

from adrl.agents.sac_parts import TanhGaussianActor, Temperature, TwinCritic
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


def value_batch(state_dim: int, action_dim: int, delay: int, aux_delay: int | None,
                n_seeds: int = 1) -> TransitionBatch:
    """Three transitions whose x, x', x^τ, x^τ', rewards, discounts and flags all differ, for
    each of ``n_seeds`` seeds (fields (K, B, ...)); seed 0's are the hand-checked ones, seed
    k > 0 gets other views, actions and rewards (same discounts and flags)."""
    b = len(REWARD)

    def views(k: int | None, phase: float) -> np.ndarray | None:
        if k is None:
            return None
        return np.stack([_pattern((b, state_dim + k * action_dim), phase + 0.37 * i)
                         for i in range(n_seeds)])

    action = np.array(ACTION, np.float32)[None, :, None] * (1.0 - 0.2 * np.arange(n_seeds))[
        :, None, None]
    reward = np.array(REWARD, np.float32)[None] + 0.5 * np.arange(n_seeds)[:, None]
    return TransitionBatch(
        obs=views(delay, 0.1), aux_obs=views(aux_delay, 0.7),
        action=np.tile(action, (1, 1, action_dim)).astype(np.float32),
        reward=reward.astype(np.float32), next_obs=views(delay, 1.3),
        next_aux_obs=views(aux_delay, 1.9),
        discount=np.tile(np.array(DISCOUNT, np.float32), (n_seeds, 1)),
        terminated=np.tile(np.array(TERMINATED, np.float32), (n_seeds, 1)),
    )


def seed_batch(batch: TransitionBatch, k: int) -> TransitionBatch:
    """Seed k's rows of a block batch, as a batch of a single seed (K = 1)."""
    return TransitionBatch(*(None if v is None else v[k:k + 1] for v in batch))


class FakeReplay:
    """Returns one fixed batch and records what each ``sample`` call asked for (the seeds'
    generators ``rngs`` included)."""

    def __init__(self, batch: TransitionBatch):
        self.batch = batch
        self.calls: list[dict[str, Any]] = []

    def sample(self, batch_size: int, **kwargs: Any) -> TransitionBatch:
        self.calls.append(kwargs)
        return self.batch


class FixedCoin:
    """Stands in for AD-SAC's block coin: ``random()`` always returns ``value``."""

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

    def sample(x: torch.Tensor, generators: Any, draw: Any = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        widths.append(x.shape[-1])
        a, lp = real(x, generators, draw)
        return action + 0.0 * a, log_prob + 0.0 * lp

    actor.sample = sample  # type: ignore[method-assign]
    return widths


def widths_seen(module: torch.nn.Module) -> list[int]:
    """Record the input width of every forward call of ``module`` (a forward pre-hook)."""
    seen: list[int] = []
    module.register_forward_pre_hook(lambda _m, args: seen.append(args[0].shape[-1]))
    return seen


# ------------------------------------------------------------------------- one seed's view
def _members(module: nn.Module, k: int) -> list[tuple[str, str, int]]:
    """(our name, the stacked parameter's name, its member index) for seed k's parameters.

    Actor: ``body.i.weight``, ``mean.*``, ``log_std.*`` at member k. Twin critic:
    ``q1.i.*`` at member k and ``q2.i.*`` at member K + k of the stack ``net.i.*``.
    """
    names = [name for name, _ in module.named_parameters()]
    if isinstance(module, TwinCritic):
        n = module.n_seeds
        return [(name.replace("net.", head + "."), name, k + n * j) for j, head in
                enumerate(("q1", "q2")) for name in names]
    assert isinstance(module, TanhGaussianActor), type(module)
    return [(name, name, k) for name in names]


def _linear_layout(stacked: torch.Tensor, name: str, member: int) -> torch.Tensor:
    """Member ``member`` of a stacked weight (M, in, out) / bias (M, 1, out) as nn.Linear's
    (out, in) / (out,)."""
    t = stacked[member]
    return t.T if name.endswith("weight") else t[0]


def seed_params(module: nn.Module, k: int = 0) -> dict[str, torch.Tensor]:
    """A detached copy of seed k's parameters of a stacked actor / twin critic, by our name,
    in nn.Linear layout (weight (out, in), bias (out,))."""
    stacked = dict(module.named_parameters())
    return {ours: _linear_layout(stacked[name].detach(), name, m).clone()
            for ours, name, m in _members(module, k)}


def seed_grads(module: nn.Module, k: int = 0) -> dict[str, torch.Tensor | None]:
    """Seed k's slice of the ``.grad`` the stacked parameters hold (None where none)."""
    stacked = dict(module.named_parameters())
    out: dict[str, torch.Tensor | None] = {}
    for ours, name, m in _members(module, k):
        g = stacked[name].grad
        out[ours] = None if g is None else _linear_layout(g, name, m).clone()
    return out


@torch.no_grad()
def write_seed_params(module: nn.Module, p: dict[str, torch.Tensor], k: int = 0) -> None:
    """Write seed k's parameters (nn.Linear layout, by our name) into the stacks, in place."""
    stacked = dict(module.named_parameters())
    for ours, name, m in _members(module, k):
        target = stacked[name][m]
        target.copy_(p[ours].T if name.endswith("weight") else p[ours][None])


params, grads = seed_params, seed_grads


# ------------------------------------------------------------------------- hand-set networks
def set_critic(critic: nn.Module, phase: float, action_dim: int = 1, k: int = 0) -> None:
    """Give Q_1 and Q_2 of seed k of a 1-unit ``TwinCritic`` distinct weights.

    Q_1 rises and Q_2 falls with the action (weights ±0.6 on it), so min(Q_1, Q_2) picks
    each head in some row; the hidden bias 3 keeps the ReLU active (every weight learns).
    """
    p = seed_params(critic, k)
    for i, head in enumerate(("q1", "q2")):
        w1 = p[f"{head}.0.weight"]  # (1, D + A)
        w1.copy_(torch.from_numpy(_pattern(tuple(w1.shape), phase + 3.0 * i, amp=0.15)))
        w1[0, -action_dim:] += 0.6 if i == 0 else -0.6
        p[f"{head}.0.bias"].fill_(3.0)
        p[f"{head}.2.weight"].fill_(0.6 + 0.1 * math.sin(phase + 1.0 + i))
        p[f"{head}.2.bias"].fill_(math.cos(2.0 * phase) + 0.05 * i)
    write_seed_params(critic, p, k)


def set_actor(actor: nn.Module, phase: float, k: int = 0) -> None:
    """Give seed k of a 1-unit ``TanhGaussianActor`` distinct weights: its mean changes sign
    across the batch's inputs; the hidden bias 1.5 keeps the ReLU active."""
    p = seed_params(actor, k)
    w = p["body.0.weight"]
    w.copy_(torch.from_numpy(_pattern(tuple(w.shape), phase, amp=0.2)))
    p["body.0.bias"].fill_(1.5)
    gain = 1.0 + 0.3 * math.sin(phase + 0.5)
    p["mean.weight"].fill_(gain)
    p["mean.bias"].fill_(-1.5 * gain + 0.2 * math.cos(phase))
    p["log_std.weight"].fill_(0.4 * math.cos(phase + 0.2))
    p["log_std.bias"].fill_(-1.0 + 0.2 * math.sin(3.0 * phase))
    write_seed_params(actor, p, k)


def noise(shape: tuple[int, ...]) -> torch.Tensor:
    """The fixed 'standard normal' draw of every reparameterised sample (see fixed_noise)."""
    return torch.from_numpy(_pattern(shape, 0.25, amp=1.2))


@contextmanager
def fixed_noise(monkeypatch: pytest.MonkeyPatch, generators: list[torch.Generator]
                ) -> Iterator[None]:
    """``torch.randn(shape, generator=g)`` returns :func:`noise` (shape) inside, for every g of
    ``generators`` (an agent's per-seed noise generators)."""
    real = torch.randn
    gens = list(generators)

    def randn(*args: Any, generator: torch.Generator | None = None, **kw: Any) -> torch.Tensor:
        if any(generator is g for g in gens):
            shape = tuple(args[0]) if len(args) == 1 else tuple(args)
            return noise(shape).to(kw.get("dtype") or torch.float32)
        return real(*args, generator=generator, **kw)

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


def batch_tensors_by_hand(batch: TransitionBatch, k: int = 0) -> dict[str, torch.Tensor]:
    """Seed k's rows of the batch as float32 tensors, (B, ...) (absent views left out)."""
    return {name: torch.as_tensor(v[k], dtype=torch.float32)
            for name, v in batch._asdict().items() if v is not None}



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
    assert len(agent.seeds) == 1, "the value tests run a block of one seed"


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
    assert agent.metrics()[0]["critic_loss"] == pytest.approx(loss_q, rel=1e-5)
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
    assert agent.metrics()[0]["actor_loss"] == pytest.approx(loss_pi, rel=1e-5)
    assert_grads(grads(agent.actor), g_pi, "actor")
    assert_params(params(agent.actor), adam_first_step(p0["actor"], g_pi, hp.actor_lr), "actor")

    # Temperature: d J / d log α = −α · mean(log π + H̄) with H̄ = −|A|, one Adam step.
    _, logp = hand_sample(p0["actor"], x)
    g_alpha = -alpha * (logp - action_dim).mean()
    log_alpha1 = log_alpha0 - hp.alpha_lr * g_alpha / (g_alpha.abs() + adam_eps)
    assert agent.alpha.log_alpha.grad.item() == pytest.approx(g_alpha.item(), rel=1e-5)
    assert agent.alpha.log_alpha.item() == pytest.approx(log_alpha1.item(), abs=1e-6)
    assert agent.metrics()[0]["alpha"] == pytest.approx(math.exp(log_alpha1.item()), rel=1e-5)

    # Targets move a fraction τ towards the *updated* online critics.
    assert_params(params(agent.critic_target), polyak(p0["critic_target"], q_after, hp.tau),
                  "critic_target")


# ------------------------------------------------------------------------- blocks of seeds
def seed_slices(agent: Any, k: int) -> dict[str, torch.Tensor]:
    """Everything of seed k that a block agent stacks: every module's parameters (a twin
    critic's members k and K + k, a temperature's entry k) and, for every parameter an
    optimiser holds, its Adam moments and step count, by name."""
    n = len(agent.seeds)
    out: dict[str, torch.Tensor] = {}
    where: dict[int, tuple[str, list[int]]] = {}  # id(parameter) → (its name, seed k's rows)
    for name, module in vars(agent).items():
        if not isinstance(module, (TanhGaussianActor, TwinCritic, Temperature)):
            continue
        members = [k, n + k] if isinstance(module, TwinCritic) else [k]
        for pname, p in module.named_parameters():
            out[f"{name}.{pname}"] = p.detach()[members].clone()
            where[id(p)] = (f"{name}.{pname}", members)
    for opt_name, opt in vars(agent).items():
        if not isinstance(opt, torch.optim.Optimizer):
            continue
        for group in opt.param_groups:
            for p in group["params"]:
                name, members = where[id(p)]
                for key, value in opt.state.get(p, {}).items():
                    out[f"{opt_name}[{name}].{key}"] = (
                        value[members].clone() if key != "step" else value.clone())
    return out


def assert_same_seed(block: dict[str, torch.Tensor], single: dict[str, torch.Tensor],
                     what: str, exact: bool = False) -> None:
    assert block.keys() == single.keys(), what
    for name, value in block.items():
        if exact:
            assert torch.equal(value, single[name]), f"{what}: {name}"
        else:
            torch.testing.assert_close(value, single[name], rtol=1e-5, atol=1e-6,
                                       msg=lambda m, n=name: f"{what}: {n}: {m}")


def check_block_equals_singles(module: Any, config: TrialConfig, aux_delay: int | None,
                               seeds: tuple[int, ...] = (5, 6, 7),
                               steps: tuple[int, ...] = (4, 5, 6, 7, 8)) -> tuple[Any, list]:
    """A block of ``seeds`` against one single-seed agent per seed, all built from their
    seeds: equal at the start (exactly), and after the same ``update``s on the same per-seed
    batches (seed k's rows of a K = 3 batch) equal again — parameters, Adam moments and step
    counts, temperatures, metrics and each seed's noise generator. Returns (block, singles).

    An agent with a block ``coin`` (AD-SAC) gets the same coin sequence in every agent here, so
    block and singles choose the same actor at each step.
    """
    from adrl.envs import env_spaces

    spaces = env_spaces(config.env)
    block = module.build(config, spaces, seeds)
    singles = [module.build(config, spaces, (s,)) for s in seeds]
    assert block.seeds == seeds and len(block.gens) == len(block.rngs) == len(seeds)
    for k, single in enumerate(singles):
        assert_same_seed(seed_slices(block, k), seed_slices(single, 0),
                         f"seed {seeds[k]} at init", exact=True)
    if hasattr(block, "coin"):
        for agent in (block, *singles):
            agent.coin = np.random.default_rng(11)
    batch = value_batch(spaces.state_dim, spaces.action_dim, block.delay, aux_delay,
                        n_seeds=len(seeds))
    for step in steps:
        block.update(FakeReplay(batch), step)
        for k, single in enumerate(singles):
            single.update(FakeReplay(seed_batch(batch, k)), step)
    metrics = block.metrics()
    assert len(metrics) == len(seeds)
    for k, single in enumerate(singles):
        assert_same_seed(seed_slices(block, k), seed_slices(single, 0),
                         f"seed {seeds[k]} after {len(steps)} updates")
        (alone,) = single.metrics()
        assert metrics[k].keys() == alone.keys()
        for name, value in alone.items():
            assert metrics[k][name] == pytest.approx(value, rel=1e-5, abs=1e-6), name
        assert torch.equal(block.gens[k].get_state(), single.gens[0].get_state())
    # The seeds really differ (their batches and weights do): not a trivial pass.
    assert metrics[0]["critic_loss"] != metrics[1]["critic_loss"]
    return block, singles


def check_block_trial_matches_alone(algo: str, **hparams: Any) -> None:
    """Through the trial loop (envs, replay, acting, updates): seed 6 of the block [5, 6, 7]
    gets the evaluations and metrics of seed 6 run alone; its block mates differ.
    ``hparams``: the algorithm's own small sizes (e.g. VDPO's transformer)."""
    from adrl.trial import run_trial

    config = TrialConfig(algo=algo, env="Pendulum-v1", delay=2, seed=0, total_steps=120,
                         eval_interval=60, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 20,
                                  **hparams})
    block, (alone,) = run_trial(config, seeds=(5, 6, 7)), run_trial(config, seeds=(6,))
    for got, want in zip(block[1], alone, strict=True):
        assert got.return_mean == pytest.approx(want.return_mean, rel=1e-4)
        assert got.metrics == pytest.approx(want.metrics, rel=1e-4)
    assert block[0][-1].return_mean != block[1][-1].return_mean


def check_block_state_dict_round_trip(module: Any, algo: str, aux_delay: int | None) -> None:
    """A block trained a little, its state copied into a fresh block of the same seeds: both
    act alike and take identical updates (same replay, agent RNGs and coin)."""
    import copy

    from adrl.trial import Trial

    config = TrialConfig(algo=algo, env="Pendulum-v1", delay=2, aux_delay=aux_delay, seed=3,
                         total_steps=40, eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    seeds = (3, 4, 9)
    trial = Trial(config, seeds)
    trial.run()
    state = copy.deepcopy(trial.agent.state_dict())  # as a checkpoint file would hold it
    twin = module.build(config, trial.spaces, seeds)
    twin.load_state_dict(state)
    x = np.stack([env.view(2) for env in trial.envs])
    xa = None if aux_delay is None else np.stack([env.view(aux_delay) for env in trial.envs])
    np.testing.assert_array_equal(trial.agent.act(x, xa, explore=True),
                                  twin.act(x, xa, explore=True))
    for _ in range(3):
        trial.agent.update(trial.replay, 42)
        twin.update(trial.replay, 42)
    for k in range(len(seeds)):
        got, want = seed_slices(twin, k), seed_slices(trial.agent, k)
        assert all(torch.equal(got[n], want[n]) for n in want)
    assert twin.metrics() == trial.agent.metrics()
    trial.close()
