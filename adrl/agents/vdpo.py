"""``--algo vdpo``: Variational Delayed Policy Optimization (Wu et al., NeurIPS 2024).

VDPO splits delayed RL into two problems: learn a delay-free *reference* policy π_R(s_t) by
SAC on the true state (a small, undelayed MDP), and imitate it with a *delayed* policy
π_D(x_t) by minimising KL(π_D ‖ π_R) (behaviour cloning in the variational view of the
paper). π_D reads a transformer *belief* of the states it has not seen yet.

Parts (the authors' code, github.com/QingyuanWuNothing/VDPO, commit 6949511, ``VDPO.py``,
``belief.py``, ``nn.py``):

    reference  π_R, twin Q_R on s_t, α_R: ``--algo sac``'s networks and update
               (:class:`adrl.agents.a_sac.ASAC` with Δ = 0) at VDPO's defaults (n = 3, α₀ = 1)
    belief     a causal transformer over the Δ pending actions. x_t = (s_{t−Δ}, a_{t−Δ} … a_{t−1})
               → one token per action, token i = W_sa [W_s s_{t−Δ}; W_a a_{t−Δ+i}] + e_i,
               then LayerNorm, ``n_layers`` blocks (``n_heads``-head causal self-attention and
               a GELU MLP, dropout ``dropout``), LayerNorm: the embedding h_i, (E,) per token.
               Its decoder reads ŝ_{t−Δ+i+1} = W_dec h_i off token i.
    π_D        a tanh-Gaussian head (two ReLU layers of E, mean, log σ in [−5, 2]) on h_i:
               token i's policy is the policy at s_{t−Δ+i+1}; π_D acts with the last token's
               (i = Δ − 1, the belief of s_t).

Losses, per seed the mean over its B rows and Δ tokens (masked tokens count as zero, as the
authors' ``(mask * loss).mean()``):

    L_belief = mean_{B,Δ} m_i · mean_S (ŝ_{t−Δ+i+1} − s_{t−Δ+i+1})²
    L_KL     = mean_{B,Δ} m_i · mean_A KL(N(μ_D(h_i), σ_D(h_i)) ‖ N(μ_R(s_{t−Δ+i+1}), σ_R(…)))

(:func:`belief_loss`, :func:`kl_loss`; KL of the pre-tanh Gaussians, h detached: the KL step
trains the π_D head only, the belief step the encoder and decoder only). m_i = 0 for the
tokens "before the episode" (below).

Schedule, per env step t (1-based, as the trial's ``step``):

    t < learning_starts   uniform actions (the reference's warm-up draws); no update
    otherwise             act: a_R ~ π_R(s_t), a_D ~ π_D(x_t); execute a_R where
                          min Q_R(s_t, a_R) < min Q_R(s_t, a_D), else a_D (the authors' rule)
                          update: the reference's SAC step (critic; actor and α every
                          ``actor_every``), one belief step, and when t % ``kl_freq`` == 0,
                          ``kl_freq`` KL steps on fresh batches

One Adam (``belief_lr``) holds the belief and π_D, as the authors'. Evaluation acts with π_D's
mode on x_t alone (dropout off).

**Padding.** A row less than Δ steps into its episode has n = ep_step < Δ real pending actions:
x_t's state slot holds s_0 and its Δ − n oldest action slots zeros (the replay's and the
wrappers' rule). The authors' belief puts the n real actions first (tokens 0 … n − 1, time
embeddings 0 … n − 1, the rest masked). :func:`belief_inputs` reorders x_t's slots the same
way, reading n as the number of leading all-zero action slots (a real continuous action is
never exactly zero: docs/envs.md, "Zero padding with Box actions"), so the tokens and their targets
are the authors' and causal attention keeps every real token off the padding. With n = 0 (the
episode's first step) there is no token: π_D's action is uniform (the authors' too), from
the seed's ``rngs``.

**Budget fairness.** One env, one budget: every env step of the trial counts once, and all of
them are steps of the delayed task's environment. The reference acts on s_t there (the trial
passes s_t as ``x_aux`` for a ``true_state`` algorithm, while training only), so VDPO, like
DIDA, uses privileged information during training — the true current state — that a delayed
agent does not have at evaluation; evaluation reads x_t alone. In the authors' code the
training env is undelayed and a separate delayed env is used only for evaluation; the env
steps are the same steps (observation delay does not change the dynamics).

Every network is seed-stacked (:mod:`adrl.agents.nets`): a block of K seeds runs one batched
matmul per layer, attention as one batched matmul over (K, B, heads); each seed draws its rows,
π_D noise, dropout masks and uniform first actions from its own generators. Nothing is shared.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from adrl.agents import a_sac
from adrl.agents.nets import StackedLinear, as_tensor, init_generators, per_seed, seed_rngs
from adrl.agents.sac_parts import (
    LOG_STD_MAX,
    LOG_STD_MIN,
    SacHyperparams,
    adam,
    adam_step,
    gaussian_noise,
    is_real,
    learns_at,
    metrics_arrays,
    noise_generators,
    sac_fields,
    to_env_actions,
)
from adrl.agents.sac_parts import work_schedule as sac_work_schedule
from adrl.config import TrialConfig
from adrl.errors import ConfigError, int_at_least
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces
from adrl.work import KL, Work

INIT_STD = 0.02  # the authors' TransBelief._init_weights: N(0, 0.02) weights, zero biases


@dataclass(frozen=True)
class Hyperparams(SacHyperparams):
    """VDPO's hyper-parameters: the reference's SAC fields, then the belief's and π_D's.

    Defaults are the authors' (``VDPO.py``'s argparse defaults and ``Trainer.__init__``,
    commit 6949511). The SAC fields equal the shared SAC-family defaults except two:

    - ``n_step = 3`` (``--n_steps 3``). The authors store the 1-, 2- and 3-step transitions of
      every window; here the replay's n-step target, cut at episode ends (docs/sac.md).
    - ``init_alpha = 1.0``: ``log_alpha`` starts at zeros.

    The others match: actor 3e-4, critic and α 1e-3, τ = 5e-3, batch 256, ``actor_freq`` 2,
    ``learn_start`` 5000, buffer 1e6, two hidden layers of 256 (``nn.py``).

    Attributes:
        kl_freq: every ``kl_freq`` env steps, ``kl_freq`` KL steps (authors: 1000).
        belief_lr: Adam learning rate of the belief and π_D (authors: 3e-4).
        embedding_dim: E, the transformer's width (authors: 256).
        n_layers: transformer blocks (authors: 3).
        n_heads: attention heads; must divide E (authors: 1).
        dropout: the embedding, attention and residual dropout rate, active while training
            (authors: 0.1 each).
    """

    n_step: int = 3
    init_alpha: float = 1.0
    kl_freq: int = 1000
    belief_lr: float = 3e-4
    embedding_dim: int = 256
    n_layers: int = 3
    n_heads: int = 1
    dropout: float = 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("kl_freq", "embedding_dim", "n_layers", "n_heads"):
            int_at_least(name, getattr(self, name), 1)
        if self.embedding_dim % self.n_heads:
            raise ConfigError(f"n_heads={self.n_heads} must divide "
                              f"embedding_dim={self.embedding_dim}")
        if not is_real(self.belief_lr) or not self.belief_lr > 0:
            raise ConfigError(f"belief_lr={self.belief_lr!r} must be > 0")
        if not is_real(self.dropout) or not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout={self.dropout!r} must be in [0, 1)")

    def reference(self) -> a_sac.Hyperparams:
        """The reference's hyper-parameters: the SAC fields (``--algo sac`` at these values)."""
        return a_sac.Hyperparams(**sac_fields(self))


# ------------------------------------------------------------------------------- schedule
def kl_phase_at(step: int, hp: Hyperparams) -> bool:
    """Whether env step ``step`` (1-based) ends with a KL phase (``kl_freq`` KL steps):
    every ``kl_freq`` steps once the warm-up is over."""
    return learns_at(step, hp) and step % hp.kl_freq == 0


def work_schedule(hp: Hyperparams, total_steps: int, steps: int) -> Work:
    """The plan's unit counts (:mod:`adrl.work`) over env steps 1 … ``steps``: the warm-up,
    learning steps (the reference's SAC step and one belief step each) and ``kl_freq`` KL
    steps per :func:`kl_phase_at` step (the multiples of ``kl_freq`` in [learning_starts,
    steps]). A phase is a burst a short probe rarely meets: 1000 steps at once by default."""
    work = sac_work_schedule(hp, total_steps, steps)
    f = hp.kl_freq
    work[KL] = max(0, steps // f - (hp.learning_starts - 1) // f) * f
    return work


def work_probes(agent: VDPO, replay: TrajectoryReplay) -> dict[str, Callable[[], object]]:
    """One unit of each burst kind for the plan's probe: a KL step on the replay as it is (the
    probe's trial is thrown away afterwards)."""
    return {KL: lambda: agent.kl_step(replay)}


# --------------------------------------------------------------------------------- inputs
def belief_inputs(x: np.ndarray, state_dim: int, action_dim: int, delay: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x_t → the belief's inputs, real actions first (module docstring, "Padding").

    Args:
        x: (K, B, S + Δ·A) x_t, action slots oldest first, zeros before the episode.

    Returns:
        anchor (K, B, S) the state slot; actions (K, B, Δ, A), token i holding the i-th real
        pending action (zeros after the n real ones); n (K, B) int, the real ones' count.
    """
    anchor = x[..., :state_dim]
    slots = x[..., state_dim:].reshape(*x.shape[:-1], delay, action_dim)  # (K, B, Δ, A)
    # Padding is a prefix of all-zero slots: n = Δ − (length of that prefix).
    zero = (slots == 0).all(axis=-1)  # (K, B, Δ)
    n_pad = np.cumprod(zero, axis=-1).sum(axis=-1)  # (K, B)
    n = delay - n_pad
    src = np.arange(delay) + n_pad[..., None]  # (K, B, Δ) token i ← slot i + Δ − n
    kk, bb = np.indices(n.shape)
    actions = slots[kk[..., None], bb[..., None], np.minimum(src, delay - 1)]
    actions = actions * (src < delay)[..., None]
    return anchor, actions.astype(np.float32), n


def token_mask(n: np.ndarray, delay: int) -> np.ndarray:
    """m (K, B, Δ) float32: 1 for the n real tokens of each row, 0 for the padding."""
    return (np.arange(delay) < n[..., None]).astype(np.float32)


def target_states(replay: TrajectoryReplay, rows: np.ndarray, n: np.ndarray, delay: int
                  ) -> np.ndarray:
    """s_{t−n+i+1} for the tokens i < n of rows t (the belief's targets; a padded token reads
    s_t, masked anyway).

    Args:
        rows: (K, B) logical rows t. n: (K, B) their real pending actions.

    Returns:
        (K, B, Δ, S) float32.
    """
    k, b = rows.shape
    i = np.arange(delay)
    offsets = np.minimum(i + 1 - n[..., None], 0)  # (K, B, Δ) ≤ 0: rows t − n + i + 1 ≤ t
    target_rows = rows[..., None] + offsets
    return replay.view(target_rows.reshape(k, b * delay), 0).reshape(k, b, delay, -1)


# --------------------------------------------------------------------------------- losses
def gaussian_kl(mean1: torch.Tensor, std1: torch.Tensor, mean2: torch.Tensor,
                std2: torch.Tensor) -> torch.Tensor:
    """KL(N(μ₁, σ₁²) ‖ N(μ₂, σ₂²)) element-wise: log(σ₂/σ₁) + (σ₁² + (μ₁ − μ₂)²)/(2σ₂²) − ½."""
    return (torch.log(std2 / std1) + (std1.pow(2) + (mean1 - mean2).pow(2)) / (2 * std2.pow(2))
            - 0.5)


def belief_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """mean_{B,Δ} m · mean_S (ŝ − s)² per seed: pred, target (K, B, Δ, S), mask (K, B, Δ) →
    (K,)."""
    return (mask * (pred - target).pow(2).mean(dim=-1)).mean(dim=(-2, -1))


def kl_loss(mean: torch.Tensor, std: torch.Tensor, ref_mean: torch.Tensor,
            ref_std: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """mean_{B,Δ} m · mean_A KL(π_D ‖ π_R) per seed: (K, B, Δ, A) each, mask (K, B, Δ) → (K,)."""
    return (mask * gaussian_kl(mean, std, ref_mean, ref_std).mean(dim=-1)).mean(dim=(-2, -1))


# --------------------------------------------------------------------------------- networks
def dropout(x: torch.Tensor, p: float, generators: Sequence[torch.Generator] | None
            ) -> torch.Tensor:
    """Inverted dropout of (K, ...) with seed k's mask from ``generators[k]`` (drawn on the
    CPU, so the same alone or in a block); the identity without generators (evaluation)."""
    if generators is None or p == 0.0:
        return x
    keep = torch.stack([torch.rand(x.shape[1:], generator=g) >= p for g in generators])
    return x * keep.to(x.device) / (1.0 - p)


def _linear(in_dim: int, out_dim: int, generators: Sequence[torch.Generator],
            bound: float | None = None) -> StackedLinear:
    """A stacked linear layer initialised as the authors': N(0, 0.02) weights (uniform in
    ±``bound`` where given: the attention's input projection, Xavier as nn.MultiheadAttention)
    and zero biases; seed k's from ``generators[k]``."""
    layer = StackedLinear(in_dim, out_dim, generators)
    with torch.no_grad():
        for k, g in enumerate(generators):
            if bound is None:
                layer.weight[k].normal_(0.0, INIT_STD, generator=g)
            else:
                layer.weight[k].uniform_(-bound, bound, generator=g)
        layer.bias.zero_()
    return layer


def _apply(layer: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """A stacked layer on (K, ..., in): flattened to (K, N, in) for its batched matmul."""
    out = layer(x.reshape(x.shape[0], -1, x.shape[-1]))
    return out.reshape(*x.shape[:-1], out.shape[-1])


class StackedLayerNorm(nn.Module):
    """LayerNorm over the last axis with a per-seed affine map: weight, bias (K, 1, E)."""

    def __init__(self, dim: int, n_seeds: int):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n_seeds, 1, dim))
        self.bias = nn.Parameter(torch.zeros(n_seeds, 1, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.layer_norm(x.reshape(x.shape[0], -1, x.shape[-1]), x.shape[-1:])
        return (y * self.weight + self.bias).reshape(x.shape)


class Block(nn.Module):
    """One transformer block as the authors' ``TransformerBlock``: h = LN₁(x);
    h = h + drop(attn(h)); out = h + MLP(LN₂(h)), causal, on (K, B, Δ, E)."""

    def __init__(self, dim: int, n_heads: int, p: float, generators: Sequence[torch.Generator]):
        super().__init__()
        k = len(generators)
        self.n_heads, self.p = n_heads, p
        self.norm1, self.norm2 = StackedLayerNorm(dim, k), StackedLayerNorm(dim, k)
        self.qkv = _linear(dim, 3 * dim, generators, bound=math.sqrt(6.0 / (4 * dim)))
        self.out = _linear(dim, dim, generators)
        self.fc1, self.fc2 = _linear(dim, dim, generators), _linear(dim, dim, generators)

    def forward(self, x: torch.Tensor, gens: Sequence[torch.Generator] | None) -> torch.Tensor:
        k, b, t, e = x.shape
        h = self.norm1(x)
        q, key, v = _apply(self.qkv, h).reshape(k, b, t, 3, self.n_heads, e // self.n_heads
                                                ).permute(3, 0, 1, 4, 2, 5)  # (K, B, H, Δ, ·)
        scores = q @ key.transpose(-1, -2) / math.sqrt(e // self.n_heads)  # (K, B, H, Δ, Δ)
        causal = torch.ones(t, t, dtype=torch.bool, device=x.device).triu(1)
        weights = dropout(scores.masked_fill(causal, -math.inf).softmax(dim=-1), self.p, gens)
        att = (weights @ v).permute(0, 1, 3, 2, 4).reshape(k, b, t, e)
        h = h + dropout(_apply(self.out, att), self.p, gens)
        mlp = _apply(self.fc2, F.gelu(_apply(self.fc1, self.norm2(h))))
        return h + dropout(mlp, self.p, gens)


class Belief(nn.Module):
    """The transformer belief and π_D's head, K seeds (module docstring).

    Args:
        state_dim, action_dim: S, A. delay: Δ, the tokens. dim: E. n_layers, n_heads, p: the
        blocks. low, high: (A,) bounds. generators: K torch generators of the initial weights.
    """

    scale: torch.Tensor  # (A,) half-widths of the Box
    bias: torch.Tensor  # (A,) centres

    def __init__(self, state_dim: int, action_dim: int, delay: int, dim: int, n_layers: int,
                 n_heads: int, p: float, low: np.ndarray, high: np.ndarray,
                 generators: Sequence[torch.Generator]):
        super().__init__()
        k = len(generators)
        self.p = p
        self.state_emb = _linear(state_dim, dim, generators)
        self.action_emb = _linear(action_dim, dim, generators)
        self.token = _linear(2 * dim, dim, generators)
        time = torch.empty(k, delay, dim)
        for i, g in enumerate(generators):
            time[i].normal_(0.0, INIT_STD, generator=g)
        self.time_emb = nn.Parameter(time)  # (K, Δ, E)
        self.emb_norm, self.out_norm = StackedLayerNorm(dim, k), StackedLayerNorm(dim, k)
        self.blocks = nn.ModuleList(Block(dim, n_heads, p, generators) for _ in range(n_layers))
        self.decoder = _linear(dim, state_dim, generators)
        self.pi_body = nn.ModuleList([_linear(dim, dim, generators), _linear(dim, dim, generators)])
        self.pi_mean = _linear(dim, action_dim, generators)
        self.pi_log_std = _linear(dim, action_dim, generators)
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2.0)
        self.register_buffer("bias", (high_t + low_t) / 2.0)

    def forward(self, anchor: torch.Tensor, actions: torch.Tensor,
                gens: Sequence[torch.Generator] | None) -> torch.Tensor:
        """anchor (K, B, S), actions (K, B, Δ, A) → embeddings h (K, B, Δ, E); dropout masks
        from ``gens`` (None: evaluation, no dropout)."""
        s = _apply(self.state_emb, anchor)[:, :, None].expand(-1, -1, actions.shape[2], -1)
        tokens = _apply(self.token, torch.cat([s, _apply(self.action_emb, actions)], dim=-1))
        h = dropout(self.emb_norm(tokens + self.time_emb[:, None]), self.p, gens)
        for block in self.blocks:
            h = block(h, gens)
        return self.out_norm(h)

    def decode(self, h: torch.Tensor) -> torch.Tensor:
        """ŝ (K, B, Δ, S): token i's reconstruction of s_{t−Δ+i+1}."""
        return _apply(self.decoder, h)

    def policy(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """π_D's pre-tanh Gaussian on h (K, ..., E): mean and σ (K, ..., A), log σ squashed
        into [−5, 2] as :class:`adrl.agents.sac_parts.TanhGaussianActor`'s."""
        for layer in self.pi_body:
            h = torch.relu(_apply(layer, h))
        log_std = torch.tanh(_apply(self.pi_log_std, h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)
        return _apply(self.pi_mean, h), log_std.exp()

    def squash(self, u: torch.Tensor) -> torch.Tensor:
        """A pre-tanh value → an action in the Box."""
        return torch.tanh(u) * self.scale + self.bias


_SEED_TAG, _DROP_TAG, _BELIEF_TAG = 0x7D90, 0x7D91, 0x7D92


class VDPO:
    """A reference SAC on s_t, a transformer belief and π_D on it, for K seeds (module
    docstring).

    Attributes:
        reference: the block's SAC on s_t (:class:`adrl.agents.a_sac.ASAC`, Δ = 0).
        belief: the belief and π_D (:class:`Belief`).
        rngs: per seed, belief/KL rows and uniform first actions. gens: per seed, π_D's noise.
        drop_gens: per seed, dropout masks.

    Raises:
        ConfigError: Δ = 0 (nothing to believe: use ``--algo sac``).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        hp: Hyperparams = config.hparams
        self.hp = hp
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.device = device if device is not None else torch.device("cpu")
        self.delay = config.effective_delay
        if self.delay < 1:
            raise ConfigError(f"delay={self.delay} must be >= 1 for vdpo (use --algo sac)")
        self.eval_sample = config.eval_sample
        self.low, self.high = spaces.action_low, spaces.action_high
        self.state_dim, self.action_dim = spaces.state_dim, spaces.action_dim
        ref_config = dataclasses.replace(
            config, algo="sac", aux_delay=None, train_delay="constant", eval_delay="constant",
            hparams=hp.reference())
        self.reference = a_sac.ASAC(ref_config, spaces, self.seeds, self.device)
        self.rngs = seed_rngs(self.seeds, _SEED_TAG)
        self.gens = noise_generators(self.seeds, _SEED_TAG)
        self.drop_gens = noise_generators(self.seeds, _DROP_TAG)
        self.belief = Belief(spaces.state_dim, spaces.action_dim, self.delay, hp.embedding_dim,
                             hp.n_layers, hp.n_heads, hp.dropout, self.low, self.high,
                             init_generators(self.seeds, _BELIEF_TAG)).to(self.device)
        self.belief_opt = adam((self.belief, hp.belief_lr))
        self.step = 0
        self._reference_acted = np.zeros(len(self.seeds))  # (K,) since the last KL phase
        self._acted_steps = 0
        self._metrics: dict[str, torch.Tensor | np.ndarray] = {}  # name → (K,)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def delayed_actions(self, x: np.ndarray, *, explore: bool,
                        active: np.ndarray | None = None) -> np.ndarray:
        """π_D(x_t), (K, A) float32, x: (K, S + Δ·A): the last real token's policy (a sample
        while exploring or with ``eval_sample``, else the mode; dropout while exploring);
        uniform from ``rngs[k]`` for a seed with no pending action yet. A seed marked False
        in ``active`` (evaluation only) draws nothing; its action is to be ignored."""
        draw = None if explore else active
        anchor, actions, n = belief_inputs(x[:, None], self.state_dim, self.action_dim,
                                           self.delay)  # (K, 1, ·)
        h = self.belief(as_tensor(anchor, device=self.device),
                        as_tensor(actions, device=self.device),
                        self.drop_gens if explore else None)  # (K, 1, Δ, E)
        last = torch.as_tensor(np.maximum(n - 1, 0), device=self.device)  # (K, 1)
        h_t = h[torch.arange(len(self.seeds)), 0, last[:, 0]][:, None]  # (K, 1, E) belief of s_t
        mean, std = self.belief.policy(h_t)
        if explore or self.eval_sample:
            mean = mean + std * gaussian_noise(self.gens, mean.shape[1:], self.device, draw)
        out = to_env_actions(self.belief.squash(mean), self.low, self.high)
        for k in np.flatnonzero(n[:, 0] == 0):  # the episode's first step: no token
            if draw is None or draw[k]:
                out[k] = self.rngs[k].uniform(self.low, self.high)
        return out

    @torch.no_grad()
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions (K, A) float32. Evaluation: π_D(x_t), ``x_aux`` unread, an inactive seed
        (``active``) drawing nothing. Training: uniform
        in the warm-up, then π_R's on s_t = ``x_aux`` (K, S) or π_D's, whichever min Q_R rates
        lower (the authors' rule).

        Raises:
            ValueError: training without s_t.
        """
        if not explore:
            return self.delayed_actions(x, explore=False, active=active)
        if x_aux is None:
            raise ValueError("vdpo trains with the true state s_t as x_aux (AlgoSpec.true_state)")
        if self.step < self.hp.learning_starts:
            return self.reference.act(x_aux, None, explore=True)
        s = as_tensor(x_aux, device=self.device).unsqueeze(1)  # (K, 1, S)
        a_ref = self.reference.actor.sample(s, self.reference.gens)[0]  # (K, 1, A)
        a_del = as_tensor(self.delayed_actions(x, explore=True), device=self.device)[:, None]
        q = self.reference.critic
        use_ref = (q.min_q(s, a_ref) < q.min_q(s, a_del))[:, 0].cpu().numpy()  # (K,)
        self._reference_acted += use_ref
        self._acted_steps += 1
        chosen = torch.where(torch.as_tensor(use_ref, device=self.device)[:, None, None],
                             a_ref, a_del)
        return to_env_actions(chosen, self.low, self.high)

    # ------------------------------------------------------------------ learning
    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """The reference's SAC step, then after the warm-up one belief step, and every
        ``kl_freq`` steps ``kl_freq`` KL steps."""
        self.step = step
        hp = self.hp
        self.reference.update(replay, step)
        if not learns_at(step, hp):
            return
        self._metrics.update(belief_loss=self.belief_step(replay))
        if kl_phase_at(step, hp):
            total = torch.zeros(len(self.seeds), device=self.device)
            for _ in range(hp.kl_freq):
                total += self.kl_step(replay)
            self._metrics.update(
                kl_loss=total / hp.kl_freq,
                reference_taken=self._reference_acted / max(self._acted_steps, 1))
            self._reference_acted[:] = 0.0
            self._acted_steps = 0

    def _batch(self, replay: TrajectoryReplay) -> tuple[torch.Tensor, ...]:
        """B rows per seed from ``rngs[k]``: anchor (K, B, S), actions (K, B, Δ, A), target
        states (K, B, Δ, S) and token mask (K, B, Δ)."""
        rows, _ = replay.sample_rows(self.hp.batch_size, 1, self.rngs)  # (K, B)
        anchor, actions, n = belief_inputs(replay.view(rows, self.delay), self.state_dim,
                                           self.action_dim, self.delay)
        targets = target_states(replay, rows, n, self.delay)
        return tuple(as_tensor(a, device=self.device)
                     for a in (anchor, actions, targets, token_mask(n, self.delay)))

    def belief_step(self, replay: TrajectoryReplay) -> torch.Tensor:
        """One Adam step of the encoder and decoder on L_belief; returns it, (K,)."""
        anchor, actions, targets, mask = self._batch(replay)
        h = self.belief(anchor, actions, self.drop_gens)
        loss = belief_loss(self.belief.decode(h), targets, mask)  # (K,)
        adam_step(self.belief_opt, loss)
        return loss.detach()

    def kl_step(self, replay: TrajectoryReplay) -> torch.Tensor:
        """One Adam step of π_D's head on L_KL towards the reference at the true states;
        returns it, (K,)."""
        anchor, actions, targets, mask = self._batch(replay)
        with torch.no_grad():
            ref_mean, ref_log_std = self.reference.actor(targets.flatten(1, 2))  # (K, B·Δ, A)
            h = self.belief(anchor, actions, self.drop_gens)  # the authors' no_grad embedding
        mean, std = self.belief.policy(h)  # (K, B, Δ, A)
        loss = kl_loss(mean, std, ref_mean.reshape(mean.shape),
                       ref_log_std.exp().reshape(mean.shape), mask)
        adam_step(self.belief_opt, loss)
        return loss.detach()

    # ------------------------------------------------------------------ reporting, resume
    def metrics(self) -> list[dict[str, float]]:
        """Per seed: the reference's latest SAC metrics (``reference_*``), the latest
        ``belief_loss``, and after a KL phase its mean ``kl_loss`` and ``reference_taken``, the
        share of training steps since the previous phase that executed π_R's action."""
        values: dict[str, Any] = {f"reference_{k}": v for k, v in
                                  metrics_arrays(self.reference._metrics).items()}
        values.update(metrics_arrays(self._metrics))
        return per_seed(len(self.seeds), values)

    def state_dict(self) -> dict[str, Any]:
        return {
            "reference": self.reference.state_dict(),
            "belief": self.belief.state_dict(),
            "belief_opt": self.belief_opt.state_dict(),
            "rngs": [rng.bit_generator.state for rng in self.rngs],
            "gens": [g.get_state() for g in self.gens],
            "drop_gens": [g.get_state() for g in self.drop_gens],
            "step": self.step,
            "reference_acted": self._reference_acted.tolist(),
            "acted_steps": self._acted_steps,
            "metrics": {k: v.tolist() for k, v in metrics_arrays(self._metrics).items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.reference.load_state_dict(state["reference"])
        self.belief.load_state_dict(state["belief"])
        # Adam adopts same-device state tensors as they are: copy, so no two share a buffer.
        self.belief_opt.load_state_dict(copy.deepcopy(state["belief_opt"]))
        for rng, st in zip(self.rngs, state["rngs"], strict=True):
            rng.bit_generator.state = st
        for key in ("gens", "drop_gens"):
            for g, st in zip(getattr(self, key), state[key], strict=True):
                g.set_state(st)
        self.step = int(state["step"])
        self._reference_acted = np.asarray(state["reference_acted"], np.float64)
        self._acted_steps = int(state["acted_steps"])
        self._metrics = {k: np.asarray(v, np.float64) for k, v in state["metrics"].items()}


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> VDPO:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return VDPO(config, spaces, seeds, device)
