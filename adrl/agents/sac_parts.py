"""Shared Soft Actor-Critic pieces, as functions and small modules (no agent base class).

Used by ``ad_sac``, ``a_sac``, ``bpql`` and ``sac``; each of those modules spells out its own
update top to bottom and calls these for the repeated math:

    TanhGaussianActor       π(·|x): a squashed Gaussian within the Box bounds
    TwinCritic              Q_1, Q_2 on (x, a)
    n_step_target           y = R^(n) + γ^m (1 − terminated) · V(x_{t+m})
    critic_loss / actor_loss / temperature_loss
    SacHyperparams          the validated defaults of Appendix A (AD-SAC's; a-sac/sac and bpql
                            subclass it with their authors' n_step = 1)

Conventions: B is the batch size, D the input (view) size, A the action size. Actions live in
the env's Box bounds; the tanh squash and the affine map to the bounds are inside the actor.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from adrl.agents.nets import mlp
from adrl.errors import ConfigError, int_at_least

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


@dataclass(frozen=True)
class SacHyperparams:
    """Hyper-parameters of the SAC family (defaults: the paper's Appendix A, MuJoCo column).

    AD-SAC uses these as they are; ``a_sac.Hyperparams`` (a-sac, sac) and ``bpql.Hyperparams``
    change only ``n_step`` to 1, as in those algorithms' sources (docs/sac.md).

    Attributes:
        hidden: hidden layer widths of every actor and critic MLP (ReLU).
        batch_size: transitions per gradient step.
        gamma: discount γ.
        actor_lr: Adam learning rate of the actor(s).
        critic_lr: Adam learning rate of the critics.
        alpha_lr: Adam learning rate of log α (automatic entropy tuning).
        init_alpha: initial entropy temperature α. The paper's table says 0.2, the reference
            code starts at 1.0; we follow the paper.
        autotune: tune α towards the target entropy −|A| (False keeps ``init_alpha``).
        tau: Polyak factor of the target critics, applied after every critic step.
        n_step: n of the n-step TD target (cut at episode ends); 3 here is AD-SAC's (the paper
            adds multi-step returns to AD-SAC only).
        actor_every: actor (and α) steps happen every ``actor_every`` env steps, then
            ``actor_every`` of them in a row, so actor and critic take equally many steps.
        buffer_size: replay capacity in env steps.
        learning_starts: env steps of uniform random actions before any update; must leave
            room for a first n-step transition (≥ n_step + 1).
    """

    hidden: tuple[int, ...] = (256, 256)
    batch_size: int = 256
    gamma: float = 0.99
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    init_alpha: float = 0.2
    autotune: bool = True
    tau: float = 5e-3
    n_step: int = 3
    actor_every: int = 2
    buffer_size: int = 1_000_000
    learning_starts: int = 5_000

    def __post_init__(self) -> None:
        hidden = tuple(self.hidden)
        if not hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1
                                 for h in hidden):
            raise ConfigError(f"hidden={self.hidden!r} must be a non-empty tuple of ints >= 1")
        object.__setattr__(self, "hidden", hidden)
        for name, low in (("batch_size", 1), ("n_step", 1), ("actor_every", 1),
                          ("buffer_size", 2), ("learning_starts", 0)):
            int_at_least(name, getattr(self, name), low)
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
            value = getattr(self, name)
            if not _is_real(value) or not value > 0:
                raise ConfigError(f"{name}={value!r} must be > 0")
        if not _is_real(self.gamma) or not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma={self.gamma!r} must be in (0, 1]")
        if not _is_real(self.tau) or not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"tau={self.tau!r} must be in (0, 1]")
        if not isinstance(self.autotune, bool):
            raise ConfigError(f"autotune={self.autotune!r} must be true or false")
        if self.learning_starts < self.n_step + 1:
            raise ConfigError(
                f"learning_starts={self.learning_starts} must be >= n_step+1={self.n_step + 1} "
                "(a first n-step transition must exist before the first update)"
            )


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value
    )


# --------------------------------------------------------------------------------- networks
class TanhGaussianActor(nn.Module):
    """π(a|x) = affine ∘ tanh of N(μ(x), σ(x)²), mapped into the Box [low, high].

    Args:
        in_dim: D, size of the view the actor reads (x_t or x^τ_t).
        hidden: hidden widths.
        low: (A,) lower action bounds.
        high: (A,) upper action bounds.
    """

    scale: torch.Tensor  # (A,) half-widths of the Box (a buffer: saved, not trained)
    bias: torch.Tensor  # (A,) centres of the Box

    def __init__(self, in_dim: int, hidden: Sequence[int], low: np.ndarray, high: np.ndarray):
        super().__init__()
        self.action_dim = len(low)
        self.body = mlp(in_dim, hidden[:-1], hidden[-1])
        self.mean = nn.Linear(hidden[-1], self.action_dim)
        self.log_std = nn.Linear(hidden[-1], self.action_dim)
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2.0)
        self.register_buffer("bias", (high_t + low_t) / 2.0)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, D) → mean (B, A) and log std (B, A) of the pre-squash Gaussian."""
        h = torch.relu(self.body(x))
        mean = self.mean(h)
        # A smooth squash of log σ into [LOG_STD_MIN, LOG_STD_MAX] (no dead gradient at a clip).
        log_std = torch.tanh(self.log_std(h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)
        return mean, log_std

    def sample(self, x: torch.Tensor, generator: torch.Generator | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised draw â ~ π(·|x) and its log-density.

        Args:
            x: (B, D) views.
            generator: the torch generator of the noise (explicit, for reproducibility).

        Returns:
            action (B, A) within the bounds, log π(â|x) (B,) including the tanh and scale
            Jacobians.
        """
        mean, log_std = self(x)
        std = log_std.exp()
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        u = mean + std * eps
        y = torch.tanh(u)
        log_prob = squashed_log_prob(eps, log_std, y, self.scale)
        return y * self.scale + self.bias, log_prob

    def mode(self, x: torch.Tensor) -> torch.Tensor:
        """The deterministic action tanh(μ(x)) mapped into the bounds, (B, A)."""
        mean, _ = self(x)
        return torch.tanh(mean) * self.scale + self.bias


def squashed_log_prob(eps: torch.Tensor, log_std: torch.Tensor, y: torch.Tensor,
                      scale: torch.Tensor) -> torch.Tensor:
    """log-density of a = scale·tanh(μ + σ·ε) + bias, summed over action dims.

    log N(u; μ, σ) = −ε²/2 − log σ − log √(2π); the change of variables subtracts
    log(scale · (1 − tanh²u)) per dim (1e-6 keeps it finite at saturation).

    Args:
        eps: (B, A) the standard-normal noise. log_std: (B, A). y: (B, A) tanh(u).
        scale: (A,) half-widths of the Box.

    Returns:
        (B,) log π(a|x).
    """
    gauss = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
    jacobian = torch.log(scale * (1.0 - y.pow(2)) + 1e-6)
    return (gauss - jacobian).sum(dim=-1)


class TwinCritic(nn.Module):
    """Two independent Q-networks on (view, action): (B, D), (B, A) → (B,), (B,)."""

    def __init__(self, in_dim: int, action_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.q1 = mlp(in_dim + action_dim, hidden, 1)
        self.q2 = mlp(in_dim + action_dim, hidden, 1)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        xa = torch.cat([x, a], dim=-1)
        return self.q1(xa).squeeze(-1), self.q2(xa).squeeze(-1)

    def min_q(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """min_i Q_i(x, a), (B,)."""
        q1, q2 = self(x, a)
        return torch.minimum(q1, q2)

    def q1_of(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Q_1(x, a) alone, (B,)."""
        return self.q1(torch.cat([x, a], dim=-1)).squeeze(-1)

    def q2_of(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Q_2(x, a) alone, (B,)."""
        return self.q2(torch.cat([x, a], dim=-1)).squeeze(-1)


class Temperature(nn.Module):
    """The entropy temperature α = exp(log α), a single learnable scalar."""

    def __init__(self, init_alpha: float):
        super().__init__()
        self.log_alpha = nn.Parameter(torch.tensor(math.log(init_alpha), dtype=torch.float32))

    @property
    def alpha(self) -> torch.Tensor:
        """α as a detached 0-d tensor (what the actor and critic losses use)."""
        return self.log_alpha.detach().exp()


# --------------------------------------------------------------------------------- losses
def n_step_target(reward: torch.Tensor, discount: torch.Tensor, terminated: torch.Tensor,
                  next_value: torch.Tensor) -> torch.Tensor:
    """y = Σ_{i<m} γ^i r_{t+i} + γ^m · (1 − terminated) · V(x_{t+m}).

    Truncation (a time limit) is not termination: it keeps the bootstrap term.

    Args:
        reward: (B,) the n-step return from the replay. discount: (B,) γ^m.
        terminated: (B,) 1.0 where the episode ended in a terminal state within the m steps.
        next_value: (B,) the soft value estimate at x_{t+m} (already min-ed and α-corrected).

    Returns:
        (B,) TD targets (no gradient is taken through them by callers).
    """
    return reward + discount * (1.0 - terminated) * next_value


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Σ_i mean_B (Q_i − y)²: both critics regress to the same target (scalar)."""
    return (q1 - target).pow(2).mean() + (q2 - target).pow(2).mean()


def actor_loss(log_prob: torch.Tensor, q: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """mean_B [α log π(â|x) − Q(·, â)] for reparameterised â (scalar)."""
    return (alpha * log_prob - q).mean()


def temperature_loss(temperature: Temperature, log_prob: torch.Tensor,
                     target_entropy: float) -> torch.Tensor:
    """J(α) = mean_B[−α (log π(â|x) + H̄)]: α grows when the entropy is below the target H̄."""
    return (-temperature.log_alpha.exp() * (log_prob.detach() + target_entropy)).mean()


@contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """Within the block, ``module``'s parameters take no gradient.

    The actor loss backpropagates through the critic to the action; the critic's own weight
    gradients would be computed for nothing (and left in ``.grad``), so we switch them off.
    """
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def adam_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    """zero_grad → backward → step."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


# --------------------------------------------------------------------------------- plumbing
def noise_generator(seed: int, tag: int) -> torch.Generator:
    """The agent's private generator of action noise (saved with its checkpoint)."""
    generator = torch.Generator()
    generator.manual_seed(int(np.random.SeedSequence([seed, tag, 1]).generate_state(1)[0]))
    return generator


def uniform_action(rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """A uniform action in the Box (the warm-up phase), float32 (A,)."""
    return rng.uniform(low, high).astype(np.float32)


def to_env_action(action: torch.Tensor, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(A,) or (1, A) tensor → float32 numpy (A,), clipped against float round-off."""
    out = action.detach().reshape(-1).numpy().astype(np.float32, copy=True)
    return np.clip(out, low, high)


def batch_tensors(*arrays: np.ndarray | None) -> list[torch.Tensor]:
    """numpy batch fields → float32 tensors (zero-copy where possible); None is not allowed."""
    out = []
    for a in arrays:
        assert a is not None
        out.append(torch.as_tensor(a, dtype=torch.float32))
    return out


def agent_state(agent: Any, modules: tuple[str, ...], optimizers: tuple[str, ...]
                ) -> dict[str, Any]:
    """Everything a SAC-family agent needs to resume: its named modules and optimisers, both
    random streams (``rng``: numpy, ``gen``: torch), its step counter and last metrics."""
    return {
        "modules": {name: getattr(agent, name).state_dict() for name in modules},
        "optimizers": {name: getattr(agent, name).state_dict() for name in optimizers},
        "rng": agent.rng.bit_generator.state,
        "gen": agent.gen.get_state(),
        "step": agent.step,
        "metrics": dict(agent._metrics),
    }


def load_agent_state(agent: Any, state: dict[str, Any], modules: tuple[str, ...],
                     optimizers: tuple[str, ...]) -> None:
    """Inverse of :func:`agent_state`, in place."""
    for name in modules:
        getattr(agent, name).load_state_dict(state["modules"][name])
    for name in optimizers:
        getattr(agent, name).load_state_dict(state["optimizers"][name])
    agent.rng.bit_generator.state = state["rng"]
    agent.gen.set_state(state["gen"])
    agent.step = int(state["step"])
    agent._metrics = dict(state["metrics"])
