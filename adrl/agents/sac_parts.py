"""Shared Soft Actor-Critic pieces, as functions and small modules (no agent base class).

Used by ``ad_sac``, ``a_sac``, ``bpql`` and ``sac``; each of those modules spells out its own
update top to bottom and calls these for the repeated math:

    TanhGaussianActor       π(·|x): a squashed Gaussian within the Box bounds
    TwinCritic              Q_1, Q_2 on (x, a), stacked as one MLP of 2K members
    Temperature             α per seed
    n_step_target           y = R^(n) + γ^m (1 − terminated) · V(x_{t+m})
    soft_value              Q − α log π
    critic_loss / actor_loss / temperature_loss
    SacHyperparams          the validated defaults of Appendix A (AD-SAC's; a-sac/sac and bpql
                            subclass it with their authors' n_step = 1)

Every agent is a block of K seeds (K = 1 for a single trial). Networks are seed-stacked
(:mod:`adrl.agents.nets`): tensors carry a leading K axis, (K, B, ...), and nothing mixes seeds.
Each loss here is returned per seed, (K,): the mean over that seed's B rows; :func:`adam_step`
sums the seeds' losses, so seed k's gradient is its own loss's gradient, and one Adam over the
stacked tensors (element-wise) is K exact per-seed Adams. Random draws are per seed too: seed
k's Gaussian noise comes from its own torch generator, its replay rows and warm-up actions from
its own numpy generator — the same draws alone or in a block.

Conventions: K seeds, B the batch size, D the input (view) size, A the action size. Actions
live in the env's Box bounds; the tanh squash and the affine map to the bounds are inside the
actor.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from adrl.agents.nets import StackedLinear, as_tensor, init_generators, mlp
from adrl.errors import ConfigError, int_at_least
from adrl.work import Work, split_warmup

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def learns_at(step: int, hp: SacHyperparams) -> bool:
    """Whether env step ``step`` (1-based) gets the SAC family's update: from
    ``learning_starts`` on (before it the agent acts uniformly and learns nothing)."""
    return step >= hp.learning_starts


def work_schedule(hp: SacHyperparams, total_steps: int, steps: int) -> Work:
    """The plan's unit counts (:mod:`adrl.work`) over env steps 1 … ``steps``: the
    ``learning_starts − 1`` warm-up steps :func:`learns_at` skips, then one update per step
    (critic every step, actor every ``actor_every``: the probe's window averages them)."""
    return split_warmup(hp.learning_starts - 1, steps)


@dataclass(frozen=True)
class SacHyperparams:
    """Hyper-parameters of the SAC family (defaults: the paper's Appendix A, MuJoCo column).

    AD-SAC uses these as they are; ``a_sac.Hyperparams`` (a-sac, sac) changes only ``n_step``
    to 1, and ``bpql.Hyperparams`` also takes its authors' learning rates, α₀ and warm-up, as
    in those algorithms' sources (docs/sac.md, "Per-algorithm defaults").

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
            if not is_real(value) or not value > 0:
                raise ConfigError(f"{name}={value!r} must be > 0")
        if not is_real(self.gamma) or not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma={self.gamma!r} must be in (0, 1]")
        if not is_real(self.tau) or not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"tau={self.tau!r} must be in (0, 1]")
        if not isinstance(self.autotune, bool):
            raise ConfigError(f"autotune={self.autotune!r} must be true or false")
        if self.learning_starts < self.n_step + 1:
            raise ConfigError(
                f"learning_starts={self.learning_starts} must be >= n_step+1={self.n_step + 1} "
                "(a first n-step transition must exist before the first update)"
            )


def is_real(value: Any) -> bool:
    """A finite int or float, not a bool: the check every SAC-family hyper-parameter uses."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value
    )


def sac_fields(hp: SacHyperparams) -> dict[str, Any]:
    """The shared SAC fields of a family member's hyper-parameters (for an agent that runs a
    whole ``a_sac.ASAC`` inside it, e.g. DIDA's expert, VDPO's reference)."""
    return {f.name: getattr(hp, f.name) for f in dataclasses.fields(SacHyperparams)}


# --------------------------------------------------------------------------------- networks
class TanhGaussianActor(nn.Module):
    """π(a|x) = affine ∘ tanh of N(μ(x), σ(x)²), mapped into the Box [low, high]; K seeds.

    Args:
        in_dim: D, size of the view the actor reads (x_t or x^τ_t).
        hidden: hidden widths.
        low: (A,) lower action bounds.
        high: (A,) upper action bounds.
        generators: K torch generators of the initial weights (seed k's from ``generators[k]``:
            the body, then the mean head, then the log-std head).
    """

    scale: torch.Tensor  # (A,) half-widths of the Box (a buffer: saved, not trained)
    bias: torch.Tensor  # (A,) centres of the Box

    def __init__(self, in_dim: int, hidden: Sequence[int], low: np.ndarray, high: np.ndarray,
                 generators: Sequence[torch.Generator]):
        super().__init__()
        self.action_dim = len(low)
        self.body = mlp(in_dim, hidden[:-1], hidden[-1], generators)
        self.mean = StackedLinear(hidden[-1], self.action_dim, generators)
        self.log_std = StackedLinear(hidden[-1], self.action_dim, generators)
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2.0)
        self.register_buffer("bias", (high_t + low_t) / 2.0)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(K, B, D) → mean (K, B, A) and log std (K, B, A) of the pre-squash Gaussian."""
        h = torch.relu(self.body(x))
        mean = self.mean(h)
        # A smooth squash of log σ into [LOG_STD_MIN, LOG_STD_MAX] (no dead gradient at a clip).
        log_std = torch.tanh(self.log_std(h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)
        return mean, log_std

    def sample(self, x: torch.Tensor, generators: Sequence[torch.Generator],
               draw: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised draw â ~ π(·|x) and its log-density.

        Args:
            x: (K, B, D) views.
            generators: the K torch generators of the noise; seed k's ε from ``generators[k]``.
            draw: optional (K,) bool; a seed marked False draws no noise (ε = 0, its generator
                left as it is) — its sample is then meaningless and must not be used.

        Returns:
            action (K, B, A) within the bounds, log π(â|x) (K, B) including the tanh and scale
            Jacobians.
        """
        mean, log_std = self(x)
        std = log_std.exp()
        eps = gaussian_noise(generators, mean.shape[1:], mean.device, draw)
        u = mean + std * eps
        y = torch.tanh(u)
        log_prob = squashed_log_prob(eps, log_std, y, self.scale)
        return y * self.scale + self.bias, log_prob

    def mode(self, x: torch.Tensor) -> torch.Tensor:
        """The deterministic action tanh(μ(x)) mapped into the bounds, (K, B, A)."""
        mean, _ = self(x)
        return torch.tanh(mean) * self.scale + self.bias


def gaussian_noise(generators: Sequence[torch.Generator], shape: Sequence[int],
                   device: torch.device | None = None, draw: np.ndarray | None = None
                   ) -> torch.Tensor:
    """Standard-normal ε of shape (K, *shape), seed k's drawn on the CPU from ``generators[k]``
    (so a seed's noise is the same alone or in a block, on any device); zeros, without a draw,
    where ``draw`` is False."""
    shape = tuple(shape)
    eps = torch.stack([torch.randn(shape, generator=g) if draw is None or draw[k]
                       else torch.zeros(shape) for k, g in enumerate(generators)])
    return eps.to(device)


def squashed_log_prob(eps: torch.Tensor, log_std: torch.Tensor, y: torch.Tensor,
                      scale: torch.Tensor) -> torch.Tensor:
    """log-density of a = scale·tanh(μ + σ·ε) + bias, summed over action dims.

    log N(u; μ, σ) = −ε²/2 − log σ − log √(2π); the change of variables subtracts
    log(scale · (1 − tanh²u)) per dim (1e-6 keeps it finite at saturation).

    Args:
        eps: (K, B, A) the standard-normal noise. log_std: (K, B, A). y: (K, B, A) tanh(u).
        scale: (A,) half-widths of the Box.

    Returns:
        (K, B) log π(a|x).
    """
    gauss = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
    jacobian = torch.log(scale * (1.0 - y.pow(2)) + 1e-6)
    return (gauss - jacobian).sum(dim=-1)


class TwinCritic(nn.Module):
    """Two independent Q-networks on (view, action) for K seeds: (K, B, D), (K, B, A) →
    (K, B), (K, B).

    The 2K networks are one stacked MLP (``net``, (2K, B, D + A) → (2K, B, 1)): member k is
    seed k's Q_1, member K + k its Q_2, so both heads of every seed run in one batched matmul
    per layer.

    Args:
        in_dim: D. action_dim: A. hidden: hidden widths.
        q1_generators, q2_generators: K generators each, of the initial weights of Q_1 and Q_2.
    """

    def __init__(self, in_dim: int, action_dim: int, hidden: Sequence[int],
                 q1_generators: Sequence[torch.Generator],
                 q2_generators: Sequence[torch.Generator]):
        super().__init__()
        if len(q1_generators) != len(q2_generators):
            raise ValueError("Q_1 and Q_2 need one generator per seed each")
        self.n_seeds = len(q1_generators)
        self.net = mlp(in_dim + action_dim, hidden, 1, [*q1_generators, *q2_generators])

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_1(x, a), Q_2(x, a), each (K, B)."""
        return self.q1_and_q2_of(x, a, x, a)

    def q1_and_q2_of(self, x1: torch.Tensor, a1: torch.Tensor, x2: torch.Tensor,
                     a2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_1(x1, a1) and Q_2(x2, a2), each (K, B), in one pass of the stack."""
        xa = torch.cat([torch.cat([x1, a1], dim=-1), torch.cat([x2, a2], dim=-1)])  # (2K, B, ·)
        q = self.net(xa).squeeze(-1)  # (2K, B)
        return q[:self.n_seeds], q[self.n_seeds:]

    def min_q(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """min_i Q_i(x, a), (K, B)."""
        q1, q2 = self(x, a)
        return torch.minimum(q1, q2)

    def q1_of(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Q_1(x, a) alone, (K, B)."""
        return self(x, a)[0]

    def q2_of(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Q_2(x, a) alone, (K, B)."""
        return self(x, a)[1]


class Temperature(nn.Module):
    """The entropy temperatures α = exp(log α) of K seeds, learnable, log α of shape (K,)."""

    def __init__(self, init_alpha: float, n_seeds: int = 1):
        super().__init__()
        self.log_alpha = nn.Parameter(torch.full((n_seeds,), math.log(init_alpha),
                                                 dtype=torch.float32))

    @property
    def alpha(self) -> torch.Tensor:
        """α, (K,), detached (what the actor and critic losses use)."""
        return self.log_alpha.detach().exp()


# --------------------------------------------------------------------------------- losses
def n_step_target(reward: torch.Tensor, discount: torch.Tensor, terminated: torch.Tensor,
                  next_value: torch.Tensor) -> torch.Tensor:
    """y = Σ_{i<m} γ^i r_{t+i} + γ^m · (1 − terminated) · V(x_{t+m}).

    Truncation (a time limit) is not termination: it keeps the bootstrap term.

    Args:
        reward: (K, B) the n-step return from the replay. discount: (K, B) γ^m.
        terminated: (K, B) 1.0 where the episode ended in a terminal state within the m steps.
        next_value: (K, B) the soft value estimate at x_{t+m} (already min-ed, α-corrected).

    Returns:
        (K, B) TD targets (no gradient is taken through them by callers).
    """
    return reward + discount * (1.0 - terminated) * next_value


def soft_value(q: torch.Tensor, alpha: torch.Tensor, log_prob: torch.Tensor) -> torch.Tensor:
    """Q − α log π: q (K, B), alpha (K,) one per seed, log_prob (K, B) → (K, B)."""
    return q - alpha[:, None] * log_prob


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Σ_i mean_B (Q_i − y)² per seed: both critics regress to the same target; (K, B) → (K,)."""
    return (q1 - target).pow(2).mean(dim=-1) + (q2 - target).pow(2).mean(dim=-1)


def actor_loss(log_prob: torch.Tensor, q: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """mean_B [α log π(â|x) − Q(·, â)] per seed for reparameterised â: log_prob, q (K, B),
    alpha (K,) → (K,)."""
    return (alpha[:, None] * log_prob - q).mean(dim=-1)


def temperature_loss(temperature: Temperature, log_prob: torch.Tensor,
                     target_entropy: float) -> torch.Tensor:
    """J(α) = mean_B[−α (log π(â|x) + H̄)] per seed, (K, B) → (K,): α grows when the entropy
    is below the target H̄."""
    alpha = temperature.log_alpha.exp()[:, None]
    return (-alpha * (log_prob.detach() + target_entropy)).mean(dim=-1)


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


def adam(*groups: tuple[nn.Module, float]) -> torch.optim.Adam:
    """One Adam over the stacked parameters of (module, learning rate) groups — element-wise,
    so K exact per-seed Adams; fused: one kernel for all its tensors (several times cheaper
    than the per-tensor loop on a CPU)."""
    return torch.optim.Adam([{"params": list(m.parameters()), "lr": lr} for m, lr in groups],
                            fused=True)


def adam_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    """zero_grad → backward of the seeds' summed losses (K,) → step.

    A policy step passes L_π + J(α) to the one Adam of its actor and temperature: the two
    losses share no parameter (α enters L_π detached, log π enters J(α) detached), so that is
    exactly the two separate steps, with one backward and one optimiser call instead of two
    (a temperature's own step cost ~0.35 ms of dispatch for K numbers). A parameter without a
    gradient (log α when autotune is off) is left alone by Adam."""
    optimizer.zero_grad(set_to_none=True)
    loss.sum().backward()
    optimizer.step()


# --------------------------------------------------------------------------------- plumbing
class SacNetworks(NamedTuple):
    """One SAC learner's networks and optimisers, stacked over a block's seeds."""

    actor: TanhGaussianActor
    critic: TwinCritic
    critic_target: TwinCritic
    alpha: Temperature
    actor_opt: torch.optim.Adam
    critic_opt: torch.optim.Adam


def sac_networks(hp: SacHyperparams, seeds: Sequence[int], actor_in: int, critic_in: int,
                 action_dim: int, low: np.ndarray, high: np.ndarray, tags: tuple[int, int, int],
                 device: torch.device) -> SacNetworks:
    """π(·|actor input), twin Q(critic input, a) and its frozen target copy, α, and their Adam
    optimisers; each seed's weights drawn from its own generator (``tags``: actor, Q1, Q2).

    A-SAC's critic reads x_t (``critic_in`` = ``actor_in``), BPQL's the undelayed s_t; nothing
    else differs, so both build here. π and α step together (:func:`adam_step`), each at its
    own learning rate.
    """
    actor_tag, q1_tag, q2_tag = tags
    actor = TanhGaussianActor(actor_in, hp.hidden, low, high,
                              init_generators(seeds, actor_tag)).to(device)
    critic = TwinCritic(critic_in, action_dim, hp.hidden, init_generators(seeds, q1_tag),
                        init_generators(seeds, q2_tag)).to(device)
    critic_target = copy.deepcopy(critic).requires_grad_(False)
    alpha = Temperature(hp.init_alpha, len(seeds)).to(device)
    return SacNetworks(actor, critic, critic_target, alpha,
                       adam((actor, hp.actor_lr), (alpha, hp.alpha_lr)),
                       adam((critic, hp.critic_lr)))


def noise_generators(seeds: Sequence[int], tag: int) -> list[torch.Generator]:
    """The agent's private generators of action noise, one per seed (saved with its
    checkpoint)."""
    out = []
    for seed in seeds:
        generator = torch.Generator()
        generator.manual_seed(int(np.random.SeedSequence([seed, tag, 1]).generate_state(1)[0]))
        out.append(generator)
    return out


def uniform_actions(rngs: Sequence[np.random.Generator], low: np.ndarray, high: np.ndarray
                    ) -> np.ndarray:
    """Uniform actions in the Box (the warm-up phase), seed k's from ``rngs[k]``; float32 (K, A)."""
    return np.stack([rng.uniform(low, high) for rng in rngs]).astype(np.float32)


@torch.no_grad()
def act_with(agent: Any, x: np.ndarray, *, explore: bool, active: np.ndarray | None = None
             ) -> np.ndarray:
    """The acting rule of the SAC agents whose policy reads x_t alone (a-sac, sac, bpql,
    dcac): uniform during the warm-up, a sample of π(x_t) while training, π's mode at
    evaluation (a sample with ``eval_sample``).

    ``agent`` provides ``actor``, ``rngs``, ``gens``, ``low``, ``high``, ``device``,
    ``eval_sample``, ``step`` and ``hp.learning_starts``, as those agents do.

    Args:
        x: (K, S + Δ·A) the block's x_t.
        active: (K,) bool or None, at evaluation: an inactive seed draws no ``eval_sample``
            noise (its action is then π's mean, to be ignored).

    Returns:
        (K, A) float32 actions in the Box bounds.
    """
    if explore and agent.step < agent.hp.learning_starts:
        return uniform_actions(agent.rngs, agent.low, agent.high)
    xt = as_tensor(x, device=agent.device).unsqueeze(1)  # (K, 1, S + Δ·A)
    if explore or agent.eval_sample:
        draw = None if explore else active
        return to_env_actions(agent.actor.sample(xt, agent.gens, draw=draw)[0], agent.low,
                              agent.high)
    return to_env_actions(agent.actor.mode(xt), agent.low, agent.high)


def to_env_actions(action: torch.Tensor, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(K, 1, A) or (K, A) tensor → float32 numpy (K, A) on the CPU, clipped against float
    round-off."""
    out = action.detach().reshape(action.shape[0], -1).cpu().numpy().astype(np.float32)
    return np.clip(out, low, high)


def batch_tensors(*arrays: np.ndarray | None, device: torch.device | None = None
                  ) -> list[torch.Tensor]:
    """numpy batch fields → float32 tensors on ``device`` (zero-copy on the CPU where
    possible); None is not allowed."""
    out = []
    for a in arrays:
        assert a is not None
        out.append(as_tensor(a, device=device))
    return out


def detached(**values: torch.Tensor) -> dict[str, torch.Tensor]:
    """Metrics as detached (K,) tensors (read, and moved to the CPU, only by ``metrics()``)."""
    return {k: v.detach() for k, v in values.items()}


def metrics_arrays(metrics: dict[str, torch.Tensor | np.ndarray]) -> dict[str, np.ndarray]:
    """{name: (K,) tensor or array} → {name: (K,) float64 numpy}."""
    return {k: (v.cpu().numpy() if isinstance(v, torch.Tensor) else np.asarray(v)
                ).astype(np.float64) for k, v in metrics.items()}


def agent_state(agent: Any, modules: tuple[str, ...], optimizers: tuple[str, ...]
                ) -> dict[str, Any]:
    """Everything a SAC-family block agent needs to resume: its named modules and optimisers,
    every random stream (``rngs``: numpy per seed, ``gens``: torch per seed, ``coin`` where the
    agent has one), its step counter and last metrics (per seed)."""
    state = {
        "modules": {name: getattr(agent, name).state_dict() for name in modules},
        "optimizers": {name: getattr(agent, name).state_dict() for name in optimizers},
        "rngs": [rng.bit_generator.state for rng in agent.rngs],
        "gens": [g.get_state() for g in agent.gens],
        "step": agent.step,
        "metrics": {k: v.tolist() for k, v in metrics_arrays(agent._metrics).items()},
    }
    if hasattr(agent, "coin"):
        state["coin"] = agent.coin.bit_generator.state
    return state


def load_agent_state(agent: Any, state: dict[str, Any], modules: tuple[str, ...],
                     optimizers: tuple[str, ...]) -> None:
    """Inverse of :func:`agent_state`, in place."""
    for name in modules:
        getattr(agent, name).load_state_dict(state["modules"][name])
    for name in optimizers:
        # Adam adopts same-device state tensors as they are; copy so that no two optimisers
        # ever share (and doubly update) one buffer.
        getattr(agent, name).load_state_dict(copy.deepcopy(state["optimizers"][name]))
    for rng, st in zip(agent.rngs, state["rngs"], strict=True):
        rng.bit_generator.state = st
    for g, st in zip(agent.gens, state["gens"], strict=True):
        g.set_state(st)
    if hasattr(agent, "coin"):
        agent.coin.bit_generator.state = state["coin"]
    agent.step = int(state["step"])
    agent._metrics = {k: np.asarray(v, np.float64) for k, v in state["metrics"].items()}
