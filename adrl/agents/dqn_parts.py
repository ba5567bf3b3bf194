"""Shared DQN pieces, as functions: hyper-parameters, schedules, Q-nets, TD targets, acting.

Used by ``dqn`` (delay-free), ``a_dqn`` (DQN on the augmented state x_t, and Double DQN on it
as the registry's ``a-ddqn``) and ``ad_dqn`` (the paper's auxiliary-delayed DQN). Each agent's
``update`` composes these top to bottom; there is no base class.

Every agent is a block of K seeds (K = 1 for a single trial): networks are seed-stacked
(:mod:`adrl.agents.nets`), tensors carry a leading K axis, and each seed draws its exploration
and replay samples from its own generator. Losses are per-seed means summed over seeds.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from adrl.agents.nets import StackedLinear, as_tensor, mlp
from adrl.errors import ConfigError, int_at_least
from adrl.replay import TransitionBatch
from adrl.work import Work, split_warmup


@dataclass(frozen=True)
class Hyperparams:
    """DQN-family hyper-parameters (shared by ``dqn``, ``a-dqn``, ``a-ddqn`` and ``ad-dqn``).

    Defaults follow the paper's Appendix A table (MLP [128, 64] ReLU, batch 128, γ 0.99,
    lr 2.5e-4, ε 1.0 → 0.05, train every 5 steps, hard target copy every 500 steps) except
    where the paper's table and its reference code disagree; there we take the reference
    code, because that is what produced the paper's curves:

    * ``buffer_size`` 10 000 (table: 1 000). A 1 000-step buffer holds two Acrobot episodes
      early on; the code's 1e4 is the working setting.
    * ``learning_starts`` 10 000 and ``eps_decay_steps`` 200 000 (the table gives neither).
    * ``lr_anneal`` (linear decay of the learning rate to 0 over the trial) and Adam's
      ``adam_eps`` 1e-5, both from the code. The loss is the plain squared TD error, as there.

    Short runs (tests, the 100k-step learning check) override these via ``hparams``.

    Attributes:
        hidden: hidden layer widths of every Q-network.
        batch_size: transitions per gradient step.
        gamma: discount γ ∈ (0, 1].
        lr: Adam learning rate (the start value when ``lr_anneal``).
        lr_anneal: decay the learning rate linearly towards 0 at ``total_steps``.
        adam_eps: Adam's ε.
        eps_start: ε of ε-greedy at step 0.
        eps_end: ε after ``eps_decay_steps`` (linear in between).
        eps_decay_steps: env steps of the linear ε decay.
        buffer_size: replay capacity in env steps.
        learning_starts: env steps before the first gradient step.
        train_freq: env steps between gradient steps (one batch each).
        target_update_freq: env steps between hard target-network copies.
    """

    hidden: tuple[int, ...] = (128, 64)
    batch_size: int = 128
    gamma: float = 0.99
    lr: float = 2.5e-4
    lr_anneal: bool = True
    adam_eps: float = 1e-5
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_steps: int = 200_000
    buffer_size: int = 10_000
    learning_starts: int = 10_000
    train_freq: int = 5
    target_update_freq: int = 500

    def __post_init__(self) -> None:
        hidden = tuple(self.hidden) if isinstance(self.hidden, (list, tuple)) else self.hidden
        if (not isinstance(hidden, tuple) or not hidden
                or not all(isinstance(w, int) and not isinstance(w, bool) and w > 0
                           for w in hidden)):
            raise ConfigError(f"hidden={self.hidden!r} must be a non-empty list of ints > 0")
        object.__setattr__(self, "hidden", hidden)  # JSON round trips give a list
        _positive("lr", self.lr)
        _positive("adam_eps", self.adam_eps)
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma={self.gamma} must be in (0, 1]")
        for name in ("eps_start", "eps_end"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name}={getattr(self, name)} must be in [0, 1]")
        int_at_least("batch_size", self.batch_size, 1)
        int_at_least("eps_decay_steps", self.eps_decay_steps, 0)
        int_at_least("buffer_size", self.buffer_size, 2)
        int_at_least("learning_starts", self.learning_starts, 0)
        int_at_least("train_freq", self.train_freq, 1)
        int_at_least("target_update_freq", self.target_update_freq, 1)
        if not isinstance(self.lr_anneal, bool):
            raise ConfigError(f"lr_anneal={self.lr_anneal!r} must be true or false")


def _positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{name}={value!r} must be > 0")


# ----------------------------------------------------------------------------- schedules
def epsilon_at(step: int, hp: Hyperparams) -> float:
    """Linear ε: ``eps_start`` at step 0 to ``eps_end`` at ``eps_decay_steps``, then flat."""
    if step >= hp.eps_decay_steps:
        return hp.eps_end
    return hp.eps_start + (hp.eps_end - hp.eps_start) * step / hp.eps_decay_steps


def lr_at(step: int, total_steps: int, hp: Hyperparams) -> float:
    """Learning rate at env step ``step``: constant, or linear towards 0 (never reaching it)."""
    if not hp.lr_anneal:
        return hp.lr
    return hp.lr * (1.0 - step / (total_steps + 1))


def should_train(step: int, hp: Hyperparams) -> bool:
    """Whether env step ``step`` (1-based count of steps done) gets a gradient step."""
    return step >= hp.learning_starts and step % hp.train_freq == 0


def work_schedule(hp: Hyperparams, total_steps: int, steps: int) -> Work:
    """The plan's unit counts (:mod:`adrl.work`) over env steps 1 … ``steps``: the
    ``learning_starts − 1`` steps before :func:`should_train` first holds, then learning
    steps (a gradient step every ``train_freq`` of them: the probe's window averages them)."""
    return split_warmup(hp.learning_starts - 1, steps)


def should_copy_target(step: int, hp: Hyperparams) -> bool:
    """Whether env step ``step`` ends with a hard target copy (only once learning started)."""
    return step >= hp.learning_starts and step % hp.target_update_freq == 0


# ----------------------------------------------------------------------------- networks
class QNet(NamedTuple):
    """A seed-stacked Q-network with its target copy and optimiser.

    ``net`` and ``target`` map (K, B, in_dim) → (K, B, n_actions).
    """

    net: nn.Sequential
    target: nn.Sequential
    optimizer: torch.optim.Adam


def make_qnet(in_dim: int, n_actions: int, hp: Hyperparams,
              generators: Sequence[torch.Generator], device: torch.device | None = None) -> QNet:
    """Freshly initialised stacked Q-networks (seed k's from ``generators[k]``), their targets
    (exact copies) and one Adam over the stack (element-wise, so K exact per-seed Adams)."""
    net = mlp(in_dim, hp.hidden, n_actions, generators).to(device)
    target = copy.deepcopy(net)
    target.requires_grad_(False)
    # fused: one kernel for all parameters, ~3x cheaper than the per-tensor loop on CPU.
    optimizer = torch.optim.Adam(net.parameters(), lr=hp.lr, eps=hp.adam_eps, fused=True)
    return QNet(net, target, optimizer)


def copy_target(q: QNet) -> None:
    """Hard target update θ̂ ← θ, in place (no new tensors)."""
    with torch.no_grad():
        for t, s in zip(q.target.parameters(), q.net.parameters(), strict=True):
            t.copy_(s)


def set_lr(q: QNet, lr: float) -> None:
    """Set the optimiser's learning rate (used by the annealing schedule)."""
    for group in q.optimizer.param_groups:
        group["lr"] = lr


# ----------------------------------------------------------------------------- batches
class Batch(NamedTuple):
    """A :class:`~adrl.replay.TransitionBatch` as tensors on the agent's device.

    Attributes:
        obs: (K, B, S + Δ·A) x_t.
        aux_obs: (K, B, S + Δτ·A) x^τ_t, or None.
        action: (K, B) int64.
        reward: (K, B) r_t (n-step return).
        next_obs: (K, B, S + Δ·A) x_{t+1}.
        next_aux_obs: (K, B, S + Δτ·A) x^τ_{t+1}, or None.
        bootstrap: (K, B) γ^m·(1 − terminated), the weight of the bootstrap term.
    """

    obs: torch.Tensor
    aux_obs: torch.Tensor | None
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    next_aux_obs: torch.Tensor | None
    bootstrap: torch.Tensor


def to_batch(b: TransitionBatch, device: torch.device | None = None) -> Batch:
    """Tensors of a sampled replay batch (truncation bootstraps, termination does not)."""
    def t(x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return as_tensor(x, dtype, device)
    return Batch(
        obs=t(b.obs),
        aux_obs=None if b.aux_obs is None else t(b.aux_obs),
        action=t(b.action, torch.int64),
        reward=t(b.reward),
        next_obs=t(b.next_obs),
        next_aux_obs=None if b.next_aux_obs is None else t(b.next_aux_obs),
        bootstrap=t(b.discount * (1.0 - b.terminated)),
    )


# ----------------------------------------------------------------------------- TD targets
@torch.no_grad()
def max_target(target: nn.Module, reward: torch.Tensor, bootstrap: torch.Tensor,
               next_obs: torch.Tensor) -> torch.Tensor:
    """DQN target y = r + γ(1 − terminated)·max_a Q̂(x', a).

    Args:
        target: Q̂, (K, B, D) → (K, B, n).
        reward: (K, B). bootstrap: (K, B) γ^m·(1 − terminated). next_obs: (K, B, D) x'.

    Returns:
        (K, B) targets.
    """
    return reward + bootstrap * target(next_obs).max(dim=-1).values


@torch.no_grad()
def double_target(net: nn.Module, target: nn.Module, reward: torch.Tensor,
                  bootstrap: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
    """Double DQN target y = r + γ(1 − terminated)·Q̂(x', argmax_a Q(x', a)).

    The online net picks the action and the target net values it (van Hasselt et al. 2016),
    so one net's noise in the maximum is not also the value it is judged by.

    Args:
        net: the online Q, (K, B, D) → (K, B, n). target: Q̂, the same shapes.
        reward: (K, B). bootstrap: (K, B) γ^m·(1 − terminated). next_obs: (K, B, D) x'.

    Returns:
        (K, B) targets.
    """
    next_action = net(next_obs).argmax(dim=-1, keepdim=True)  # (K, B, 1)
    return reward + bootstrap * target(next_obs).gather(-1, next_action).squeeze(-1)


@torch.no_grad()
def aux_bootstrap_target(q_target: nn.Module, aux_target: nn.Module, reward: torch.Tensor,
                         bootstrap: torch.Tensor, next_obs: torch.Tensor,
                         next_aux_obs: torch.Tensor) -> torch.Tensor:
    """AD-DQN target for Q: y = r + γ(1 − terminated)·Q̂^τ(x^τ', argmax_a Q̂(x', a)).

    The delayed target net picks the action, the auxiliary target net values it (the paper's
    auxiliary-delayed Bellman operator, Eq. for AD-VI, with target networks as in Alg. 1).

    Args:
        q_target: Q̂, (K, B, S + Δ·A) → (K, B, n). aux_target: Q̂^τ, (K, B, S + Δτ·A) → (K, B, n).
        reward: (K, B). bootstrap: (K, B). next_obs: (K, B, S + Δ·A) x'.
        next_aux_obs: (K, B, S + Δτ·A).

    Returns:
        (K, B) targets.
    """
    next_action = q_target(next_obs).argmax(dim=-1, keepdim=True)  # (K, B, 1)
    value = aux_target(next_aux_obs).gather(-1, next_action).squeeze(-1)  # (K, B)
    return reward + bootstrap * value


def fit(q: QNet, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor
        ) -> tuple[np.ndarray, np.ndarray]:
    """One Adam step on each seed's mean squared TD error mean_B((Q(x, a) − y)²).

    The seeds' losses are summed, so each seed's gradient is that of its own loss.

    Args:
        q: the networks to train. obs: (K, B, D). action: (K, B) int64. target: (K, B) y.

    Returns:
        (loss, mean Q(x, a)), each (K,) numpy.
    """
    q_sa = q.net(obs).gather(-1, action.unsqueeze(-1)).squeeze(-1)  # (K, B)
    losses = (q_sa - target).pow(2).mean(dim=-1)  # (K,)
    q.optimizer.zero_grad(set_to_none=True)
    losses.sum().backward()
    q.optimizer.step()
    return losses.detach().cpu().numpy(), q_sa.detach().mean(dim=-1).cpu().numpy()


# ----------------------------------------------------------------------------- acting
class Actor:
    """Greedy Q-values of one observation per seed, for acting: x (K, D) → (K, n) numpy.

    Acting runs one tiny forward pass per env step; through torch's dispatcher that costs
    several times more than a few numpy matmuls. On the CPU this reads zero-copy numpy views
    (W: (K, in, out), b: (K, 1, out)) of the stacked parameters, so it follows every in-place
    change (optimiser steps, ``load_state_dict``, target copies); on another device it calls
    the network.
    """

    def __init__(self, net: nn.Sequential):
        self.net = net
        first = next(net.parameters())
        self.device = first.device
        self.layers: list[tuple[np.ndarray, np.ndarray]] | None = None
        if first.device.type == "cpu":
            self.layers = [(m.weight.detach().numpy(), m.bias.detach().numpy())
                           for m in net if isinstance(m, StackedLinear)]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.layers is None:
            with torch.no_grad():
                xt = as_tensor(x, device=self.device).unsqueeze(1)  # (K, 1, D)
                return self.net(xt)[:, 0].cpu().numpy()
        if len(x) == 1:  # one seed: plain vector-matrix products (3× cheaper than batched)
            v = x[0]
            for w, b in self.layers[:-1]:
                v = v @ w[0] + b[0, 0]
                np.maximum(v, 0.0, out=v)
            w, b = self.layers[-1]
            return (v @ w[0] + b[0, 0])[None]
        h = x[:, None, :]  # (K, 1, D)
        for w, b in self.layers[:-1]:
            h = np.matmul(h, w) + b
            np.maximum(h, 0.0, out=h)
        w, b = self.layers[-1]
        return (np.matmul(h, w) + b)[:, 0]


def epsilon_greedy(rngs: Sequence[np.random.Generator], epsilon: float, n_actions: int,
                   greedy: Callable[[], np.ndarray]) -> np.ndarray:
    """Per seed: with probability ε a uniform action, else the greedy one.

    Seed k draws only from ``rngs[k]`` (the same draws alone or in a block); ``greedy()``
    (K,) is called once, and only when some seed needs it.
    """
    explore = [rng.random() < epsilon for rng in rngs]
    best = None if all(explore) else greedy()
    out = np.empty(len(rngs), np.int64)
    for k, rng in enumerate(rngs):
        out[k] = rng.integers(n_actions) if explore[k] else best[k]  # type: ignore[index]
    return out


def conservative_action(q_delayed: np.ndarray, q_aux: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's behaviour rule (Alg. 1): of the greedy actions of Q(x_t) and Q^τ(x^τ_t),
    take the one Q^τ values lower (argmin; ties go to the auxiliary action, as in the
    reference code).

    Note: since the auxiliary action maximises Q^τ, the rule picks the delayed action whenever
    the two differ and Q^τ does not tie them; it departs from "act on Q(x_t)" only on ties.

    Args:
        q_delayed: (K, n) Q(x_t, ·). q_aux: (K, n) Q^τ(x^τ_t, ·).

    Returns:
        (chosen, delayed greedy, auxiliary greedy) actions, each (K,) int64.
    """
    a_delayed = q_delayed.argmax(axis=-1)
    a_aux = q_aux.argmax(axis=-1)
    rows = np.arange(len(q_aux))
    chosen = np.where(q_aux[rows, a_delayed] < q_aux[rows, a_aux], a_delayed, a_aux)
    return chosen, a_delayed, a_aux


# ----------------------------------------------------------------------------- persistence
def qnet_state(q: QNet) -> dict[str, object]:
    """Everything of a QNet to resume (net, target, optimiser)."""
    return {"net": q.net.state_dict(), "target": q.target.state_dict(),
            "optimizer": q.optimizer.state_dict()}


def load_qnet_state(q: QNet, state: dict[str, object]) -> None:
    """Inverse of :func:`qnet_state`, in place (parameters are copied into the live tensors,
    so :class:`Actor` views stay valid)."""
    q.net.load_state_dict(state["net"])  # type: ignore[arg-type]
    q.target.load_state_dict(state["target"])  # type: ignore[arg-type]
    # Adam adopts same-device moment tensors as they are; copy so that no two optimisers
    # ever share (and doubly update) one buffer.
    q.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))  # type: ignore[arg-type]


class RunningMean:
    """Per-seed means of scalar metrics since the last read; the last means are kept when
    nothing new arrived, so a read never yields NaN (which the runner would take for
    divergence).

    Args:
        n_seeds: K.
    """

    def __init__(self, n_seeds: int = 1) -> None:
        self.n_seeds = n_seeds
        self.sums: dict[str, np.ndarray] = {}
        self.counts: dict[str, int] = {}
        self.last: dict[str, np.ndarray] = {}

    def add(self, **values: np.ndarray) -> None:
        """Add one (K,) value per metric."""
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + np.asarray(v, np.float64)
            self.counts[k] = self.counts.get(k, 0) + 1

    def read(self) -> dict[str, np.ndarray]:
        """(K,) means per metric."""
        for k, total in self.sums.items():
            self.last[k] = total / self.counts[k]
        self.sums.clear()
        self.counts.clear()
        return dict(self.last)

    def state(self) -> dict[str, list[float]]:
        return {k: v.tolist() for k, v in self.last.items()}

    def load(self, state: dict[str, list[float]]) -> None:
        self.last = {k: np.asarray(v, np.float64) for k, v in state.items()}
