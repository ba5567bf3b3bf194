"""``--algo dcac``: DC/AC, the Delay-Correcting Actor-Critic (Bouteiller et al., ICLR 2021,
"Reinforcement Learning with Random Delays", arXiv:2010.02966), for adrl's constant Δ ≥ 1.

DC/AC is SAC on the augmented state x_j = concat(s_{j−Δ}, a_{j−Δ}, …, a_{j−1}) of the delayed
MDP whose reward is the *delayed* one, r^d_j = r_{j−Δ} (the reward of the observed state and of
the action applied to it; 0 while j < Δ, before the episode's first transition is observed).
With that reward the Δ actions a_j … a_{j+Δ−1} chosen after x_j change neither the next Δ
rewards nor the next Δ observed states; they only fill the action slots. So, in hindsight, they
may be replaced by fresh draws of the current policy ("partial trajectory resampling") and the
Δ-step soft return along the resampled stretch is an on-policy estimate, without importance
weights. Following the paper and its code (``rlrd/dcac.py``), the critics are *state-value*
functions V_1, V_2 of x (no action input) and the actor is trained by backpropagating that same
Δ-step value through the resampled action slots.

For a sampled raw row t (``replay.sample_rows``, n = 1), we train at x_j, j = t + 1 (so that
x_j may be an episode's end row, the view whose state slot is Δ steps before the final state):

    x*_j     = x_j,    x*_{j+i} = concat(view(j, Δ−i), a*_j, …, a*_{j+i−1}),   i = 1 … Δ,
    a*_{j+i} ~ π(·|x*_{j+i}) (reparameterised, in order i = 0 … Δ−1);
    x*_{j+Δ} = (s_j, a*_j, …, a*_{j+Δ−1}) holds the TRUE state s_j (row j's);
    y  = Σ_{i<Δ} γ^i (r^d_{j+i} − α log π(a*_{j+i}|x*_{j+i}))
         + γ^Δ (1 − terminated_t) · min_k V̂_k(x*_{j+Δ}),       r^d_{j+i} = r_{j−Δ+i} (0 before t0)
    V:  minimise Σ_k mean (V_k(x_j) − y)²
    π:  minimise −mean[Σ_{i<Δ} γ^i (−α log π(a*_{j+i}|x*_{j+i}))
                       + γ^Δ (1 − terminated_t) · min_k V_k(x*_{j+Δ})]   (critics frozen)
    α:  minimise mean[−α (log π(a*_j|x_j) − |A|)]   (only with ``autotune``; off by default)

terminated_t: row t ended in a terminal state, so s_j is terminal and V(x*_{j+Δ}) = 0; the
rewards r_{t−Δ+1..t} still arrive first (the delayed process ends when the terminal state is
observed). A truncated row keeps the bootstrap (s_j is the stored final state). Everything the
target reads lies in rows t+1−Δ … t+1, which ``sample_rows(B, 1, …)`` guarantees are in the ring
and in one episode.

Δ = 0 is refused (ConfigError naming ``delay``): with no delay the action chosen at x_j earns
r_j itself, nothing can be resampled, and a state-value critic cannot be trained off-policy
(the authors' code likewise requires a total delay ≥ 1; ``--algo sac`` is the Δ = 0 method).

The actor's, critics' and α's losses are all formed from one resampled stretch with the
weights as they are, then the actor steps, then the critics (both losses at the pre-step
weights, as the reference's single combined step). Acting: a sample of π(x_t) while training
(uniform during the warm-up), the mean action at evaluation (a sample with ``eval_sample``).

A block of K seeds trains as one agent (networks stacked on a leading seed axis; every tensor
below is (K, B, ...)); each seed samples its replay rows, warm-up actions and Gaussian noise
from its own generators (``rngs[k]``, ``gens[k]``), so a seed trains exactly as it would alone.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch

from adrl.agents.nets import as_tensor, init_generators, per_seed, seed_rngs, soft_update
from adrl.agents.sac_parts import (
    SacHyperparams,
    TanhGaussianActor,
    Temperature,
    TwinCritic,
    act_with,
    adam,
    adam_step,
    agent_state,
    critic_loss,
    detached,
    frozen,
    learns_at,
    load_agent_state,
    metrics_arrays,
    noise_generators,
    temperature_loss,
)
from adrl.agents.sac_parts import work_schedule as work_schedule  # the plan's counts
from adrl.config import TrialConfig
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces


@dataclass(frozen=True)
class Hyperparams(SacHyperparams):
    """DC/AC's hyper-parameters: the SAC-family fields, at the authors' values where theirs
    differ from the shared defaults (:class:`SacHyperparams`).

    Sources: the authors' code, github.com/rmst/rlrd — ``rlrd/sac.py`` (``Agent`` defaults),
    ``rlrd/dcac.py`` (the DC/AC agent), ``rlrd/__init__.py`` (the ``DcacTraining`` spec),
    ``rlrd/dcac_models.py`` (two 256-unit ReLU layers; two state-value critics).

    - ``batch_size = 128``: ``DcacTraining`` (``Agent.batchsize=128``; the class default 256).
    - ``actor_lr = critic_lr = 3e-4``: one Adam at ``lr = 0.0003`` over actor and critics (their
      losses share no parameter, and Adam ignores a loss's constant weight, so the combined
      loss 0.2·L_π + 0.8·L_V is two Adams at 3e-4).
    - ``autotune = False``, ``init_alpha = 0.2``: fixed entropy weight; the code scales rewards
      by 5 with entropy scale 1, the same soft objective as α = 1/5 on unscaled rewards.
    - ``learning_starts = 10_000``: ``start_training = 10000``. (The reference acts with its
      untrained policy until then; here the warm-up acts uniformly, as in every adrl SAC.)
    - ``actor_every = 1``: one actor and one critic step per env step (``training_steps = 1``);
      other values are refused: both steps are made from one resampled stretch.
    - ``n_step = 1`` and must stay 1: DC/AC's backup length is Δ itself (``--delay``); the
      field only tells the replay that rows t, t + 1 must exist.
    - ``gamma = 0.99``, ``tau = 5e-3``, ``hidden = (256, 256)``, ``buffer_size = 1e6``: as the
      shared defaults (``discount``, ``target_update``, ``hidden_units``, ``memory_size``).
      ``alpha_lr`` keeps the shared 1e-3 (the authors tune no α).

    The reference also normalises nothing in DC/AC (its PopArt layers are built, unused).
    """

    batch_size: int = 128
    critic_lr: float = 3e-4
    autotune: bool = False
    n_step: int = 1
    actor_every: int = 1
    learning_starts: int = 10_000

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_step != 1:
            raise ConfigError(f"n_step={self.n_step!r} must be 1: DC/AC's backup length is "
                              "the delay Δ itself (set by --delay)")
        if self.actor_every != 1:
            raise ConfigError(f"actor_every={self.actor_every!r} must be 1: DC/AC steps the "
                              "actor and critics together on one resampled stretch")


_SEED_TAG = 0xDCAC
_ACTOR_TAG, _V1_TAG, _V2_TAG = 0xDCAC0, 0xDCAC1, 0xDCAC2


# --------------------------------------------------------------------------------- the math
class Stretch(NamedTuple):
    """What a batch of rows gives the update, as tensors (j = t + 1 per row).

    Attributes:
        views: Δ + 1 tensors, ``views[i]`` = view(j, Δ − i), (K, B, S + (Δ − i)·A): x*_{j+i}
            without its i resampled slots. ``views[0]`` is x_j, ``views[Δ]`` is s_j.
        rewards: (K, B, Δ) r^d_{j+i} = r_{j−Δ+i}, i = 0 … Δ−1 (0 before the episode).
        terminated: (K, B) 1.0 where row t = j − 1 ended in a terminal state.
    """

    views: list[torch.Tensor]
    rewards: torch.Tensor
    terminated: torch.Tensor


def stretch(replay: TrajectoryReplay, rows: np.ndarray, delay: int,
            device: torch.device | None = None) -> Stretch:
    """The views, delayed rewards and termination flags of sampled rows t, (K, B)."""
    j = rows + 1  # (K, B): x_j follows row t's transition (j may be an end row)
    views = [as_tensor(replay.view(j, delay - i), device=device) for i in range(delay + 1)]
    rewards = as_tensor(replay.past_rewards(j, delay), device=device)  # (K, B, Δ)
    term = np.take_along_axis(replay.terminated, rows % replay.capacity, axis=1)  # (K, B)
    return Stretch(views, rewards, as_tensor(term.astype(np.float32), device=device))


def resample(actor: TanhGaussianActor, views: Sequence[torch.Tensor],
             generators: Sequence[torch.Generator]) -> tuple[torch.Tensor, torch.Tensor]:
    """Partial trajectory resampling: draw a*_{j+i} ~ π(·|x*_{j+i}) for i = 0 … Δ−1 in order,
    each x*_{j+i} = concat(views[i], a*_j, …, a*_{j+i−1}) holding the draws before it.

    The draws are reparameterised and not detached, so a gradient of the result reaches the
    actor through every slot (the "backpropagation through the action buffer").

    Args:
        actor: π. views: Δ + 1 tensors, ``views[i]`` (K, B, S + (Δ − i)·A).
        generators: the K noise generators (seed k's draws, in order i = 0 … Δ−1).

    Returns:
        x*_{j+Δ} (K, B, S + Δ·A) and log π(a*_{j+i}|x*_{j+i}) (K, B, Δ).
    """
    delay = len(views) - 1
    actions: list[torch.Tensor] = []  # a*_j … a*_{j+i−1}, each (K, B, A)
    log_probs = []
    for i in range(delay):
        a, log_prob = actor.sample(torch.cat([views[i], *actions], dim=-1), generators)
        actions.append(a)
        log_probs.append(log_prob)
    return torch.cat([views[delay], *actions], dim=-1), torch.stack(log_probs, dim=-1)


def values(critic: TwinCritic, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """V_1(x), V_2(x), each (K, B): a twin critic with no action input (an empty slot)."""
    return critic(x, x[..., :0])


def discounted(terms: torch.Tensor, gamma: float) -> torch.Tensor:
    """Σ_{i<Δ} γ^i terms_i: (K, B, Δ) → (K, B)."""
    powers = gamma ** torch.arange(terms.shape[-1], dtype=terms.dtype, device=terms.device)
    return (terms * powers).sum(dim=-1)


def soft_return(rewards: torch.Tensor, log_probs: torch.Tensor, alpha: torch.Tensor,
                gamma: float, terminated: torch.Tensor, end_value: torch.Tensor
                ) -> torch.Tensor:
    """v̂ = Σ_{i<Δ} γ^i (r^d_{j+i} − α log π(a*_{j+i}|x*_{j+i})) + γ^Δ (1 − terminated) V(x*_{j+Δ}).

    Args:
        rewards, log_probs: (K, B, Δ). alpha: (K,) per seed. terminated, end_value: (K, B).

    Returns:
        (K, B) the Δ-step soft value estimate of x_j.
    """
    delay = rewards.shape[-1]
    soft = rewards - alpha[:, None, None] * log_probs
    return discounted(soft, gamma) + gamma**delay * (1.0 - terminated) * end_value


# --------------------------------------------------------------------------------- the agent
class DCAC:
    """DC/AC for a block of K seeds (module docstring).

    Args:
        config: the validated trial config (Δ ≥ 1).
        spaces: the env's spaces (continuous actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).

    Raises:
        ConfigError: Δ = 0 (names ``delay``).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        hp: Hyperparams = config.hparams
        self.hp = hp
        self.delay = config.effective_delay
        if self.delay < 1:
            raise ConfigError(f"delay={self.delay}: dcac needs Δ >= 1 (it resamples the Δ "
                              "actions after x_t; with no delay use --algo sac)")
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.device = device if device is not None else torch.device("cpu")
        self.eval_sample = config.eval_sample
        self.low, self.high = spaces.action_low, spaces.action_high
        self.target_entropy = -float(spaces.action_dim)
        self.rngs = seed_rngs(self.seeds, _SEED_TAG)  # per seed: replay rows, warm-up
        self.gens = noise_generators(self.seeds, _SEED_TAG)  # per seed: action noise
        obs_dim = spaces.obs_dim(self.delay)
        self.actor = TanhGaussianActor(obs_dim, hp.hidden, self.low, self.high,
                                       init_generators(self.seeds, _ACTOR_TAG)).to(self.device)
        # State-value critics: the twin critic with an action input of width 0.
        self.critic = TwinCritic(obs_dim, 0, hp.hidden, init_generators(self.seeds, _V1_TAG),
                                 init_generators(self.seeds, _V2_TAG)).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.alpha = Temperature(hp.init_alpha, len(self.seeds)).to(self.device)
        self.actor_opt = adam((self.actor, hp.actor_lr), (self.alpha, hp.alpha_lr))
        self.critic_opt = adam((self.critic, hp.critic_lr))
        self.step = 0
        self._metrics: dict[str, torch.Tensor | np.ndarray] = {}  # name → (K,)

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions in the Box bounds, (K, A) float32, from π(x_t), x: (K, S + Δ·A)
        (:func:`~adrl.agents.sac_parts.act_with`); ``x_aux`` is unused."""
        return act_with(self, x, explore=explore, active=active)

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """One actor step and one critic step every env step after the warm-up."""
        self.step = step
        hp = self.hp
        if not learns_at(step, hp):
            return
        rows, _ = replay.sample_rows(hp.batch_size, 1, self.rngs)  # (K, B) rows t
        seg = stretch(replay, rows, self.delay, self.device)
        alpha = self.alpha.alpha  # (K,), detached

        # One resampled stretch: x*_{j+Δ} (K, B, S + Δ·A), log π of a*_j … a*_{j+Δ−1} (K, B, Δ).
        x_end, log_probs = resample(self.actor, seg.views, self.gens)

        # Critic target: the Δ-step soft return along the stretch, bootstrapped by the targets.
        with torch.no_grad():
            v_hat = torch.minimum(*values(self.critic_target, x_end))  # (K, B)
            y = soft_return(seg.rewards, log_probs, alpha, hp.gamma, seg.terminated, v_hat)
        v1, v2 = values(self.critic, seg.views[0])  # V_k(x_j), (K, B)
        loss_v = critic_loss(v1, v2, y)  # (K,)

        # Actor: maximise the same estimate through the resampled slots (rewards are constants
        # there), against the current critics, whose weights take no gradient from it.
        with frozen(self.critic):
            v_now = torch.minimum(*values(self.critic, x_end))
            objective = soft_return(torch.zeros_like(seg.rewards), log_probs, alpha, hp.gamma,
                                    seg.terminated, v_now)
        loss_pi = -objective.mean(dim=-1)  # (K,)
        loss_alpha = temperature_loss(self.alpha, log_probs[..., 0], self.target_entropy)

        # Actor first: its graph holds the critics' pre-step weights (saved for backward).
        adam_step(self.actor_opt, loss_pi + loss_alpha if hp.autotune else loss_pi)
        adam_step(self.critic_opt, loss_v)
        soft_update(self.critic_target, self.critic, hp.tau)
        self._metrics.update(detached(critic_loss=loss_v, v_mean=v1.mean(dim=-1),
                                      actor_loss=loss_pi, alpha=self.alpha.alpha))

    def metrics(self) -> list[dict[str, float]]:
        """Per seed: the latest critic / actor losses, mean V_1(x_j) and α."""
        return per_seed(len(self.seeds), dict(metrics_arrays(self._metrics)))

    def state_dict(self) -> dict[str, Any]:
        return agent_state(self, _MODULES, _OPTIMIZERS)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_agent_state(self, state, _MODULES, _OPTIMIZERS)


_MODULES = ("actor", "critic", "critic_target", "alpha")
_OPTIMIZERS = ("actor_opt", "critic_opt")


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> DCAC:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return DCAC(config, spaces, seeds, device)
