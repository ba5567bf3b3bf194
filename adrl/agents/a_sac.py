"""``--algo a-sac`` and ``--algo sac``: SAC on the augmented state x_t.

``a-sac`` is the augmentation-based baseline. ``sac`` is the same module with Δ forced to 0 by
the runner (the registry marks it delay-free, ``config.effective_delay`` = 0), so x_t = s_t and
it is plain SAC — the upper reference of normalised scores.

Networks: actor π(·|x_t), critics Q_1, Q_2 on (x_t, a) with Polyak targets, temperature α.
x_t = concat(s_{t−Δ}, a_{t−Δ}, …, a_{t−1}) makes the delayed task an MDP again, at the price
of an input that grows with Δ (the sample inefficiency AD-RL addresses).

    y = Σ_{i<m} γ^i r_{t+i} + γ^m (1 − terminated) · (min_i Q̂_i(x_{t+m}, â) − α log π(â|x_{t+m}))
    π: minimise mean[α log π(â|x_t) − min_i Q_i(x_t, â)],    â ~ π(·|x_t)
    α: minimise mean[−α (log π(â|x_t) − |A|)]                (target entropy −|A|)

Acts with a sample of π(x_t) while training (uniform during the warm-up) and with its mean
action at evaluation (a sample with ``eval_sample``). ``behavior`` makes no difference here.

A block of K seeds trains as one agent (networks stacked on a leading seed axis; every tensor
below is (K, B, ...)); each seed samples its replay rows, warm-up actions and Gaussian noise
from its own generators (``rngs[k]``, ``gens[k]``), so a seed trains exactly as it would alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from adrl.agents.nets import per_seed, seed_rngs, soft_update
from adrl.agents.sac_parts import (
    SacHyperparams,
    act_with,
    actor_loss,
    adam_step,
    agent_state,
    batch_tensors,
    critic_loss,
    detached,
    frozen,
    learns_at,
    load_agent_state,
    metrics_arrays,
    n_step_target,
    noise_generators,
    sac_networks,
    soft_value,
    temperature_loss,
)
from adrl.agents.sac_parts import work_schedule as work_schedule  # the plan's counts
from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces


@dataclass(frozen=True)
class Hyperparams(SacHyperparams):
    """SAC's hyper-parameters: the shared SAC-family defaults (:class:`SacHyperparams`, the
    paper's Appendix A) except ``n_step = 1``.

    SAC is a 1-step method in its source (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms
    and Applications", arXiv:1812.05905: y = r + γ (min Q̂ − α log π)); the paper adds
    multi-step returns to AD-SAC only ("we further improve AD-SAC with multi-step value
    estimation"). ``--set n_step=3`` gives the controlled comparison with AD-SAC's target.
    """

    n_step: int = 1


_SEED_TAG = 0xA5AC
_ACTOR_TAG, _Q1_TAG, _Q2_TAG = 0xA5AC0, 0xA5AC1, 0xA5AC2


class ASAC:
    """SAC on x_t for a block of K seeds (module docstring).

    Args:
        config: the validated trial config.
        spaces: the env's spaces (continuous actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        hp: SacHyperparams = config.hparams
        self.hp = hp
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.device = device if device is not None else torch.device("cpu")
        self.delay = config.effective_delay
        self.eval_sample = config.eval_sample
        self.low, self.high = spaces.action_low, spaces.action_high
        self.target_entropy = -float(spaces.action_dim)
        self.rngs = seed_rngs(self.seeds, _SEED_TAG)  # per seed: replay rows, warm-up
        self.gens = noise_generators(self.seeds, _SEED_TAG)  # per seed: action noise
        obs_dim = spaces.obs_dim(self.delay)
        # x_t → π; the twin critic on x_t.
        (self.actor, self.critic, self.critic_target, self.alpha, self.actor_opt,
         self.critic_opt) = sac_networks(hp, self.seeds, obs_dim, obs_dim, spaces.action_dim,
                                         self.low, self.high, (_ACTOR_TAG, _Q1_TAG, _Q2_TAG),
                                         self.device)
        self.step = 0
        self._metrics: dict[str, torch.Tensor | np.ndarray] = {}  # name → (K,)

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions in the Box bounds, (K, A) float32, from π(x_t), x: (K, S + Δ·A)
        (:func:`~adrl.agents.sac_parts.act_with`); ``x_aux`` is unused."""
        return act_with(self, x, explore=explore, active=active)

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """One critic step every env step after the warm-up; actor steps every ``actor_every``."""
        self.step = step
        hp = self.hp
        if not learns_at(step, hp):
            return
        batch = replay.sample(hp.batch_size, delay=self.delay, n_step=hp.n_step,
                              gamma=hp.gamma, rngs=self.rngs)
        # x, x2 (K, B, S + Δ·A), a (K, B, A), r / discount / terminated (K, B).
        x, a, r, x2, discount, terminated = batch_tensors(
            batch.obs, batch.action, batch.reward, batch.next_obs, batch.discount,
            batch.terminated, device=self.device)

        # Critics Q_i(x_t, a_t) → y (clipped double-Q soft value at x_{t+m}).
        with torch.no_grad():
            a2, logp2 = self.actor.sample(x2, self.gens)
            v = soft_value(self.critic_target.min_q(x2, a2), self.alpha.alpha, logp2)
            y = n_step_target(r, discount, terminated, v)
        q1, q2 = self.critic(x, a)
        loss_q = critic_loss(q1, q2, y)  # (K,)
        adam_step(self.critic_opt, loss_q)
        self._metrics.update(detached(critic_loss=loss_q, q_mean=q1.mean(dim=-1)))

        # Actor and temperature.
        if step % hp.actor_every == 0:
            for _ in range(hp.actor_every):
                with frozen(self.critic):
                    a_new, logp = self.actor.sample(x, self.gens)
                    loss_pi = actor_loss(logp, self.critic.min_q(x, a_new), self.alpha.alpha)
                    loss_alpha = temperature_loss(self.alpha, logp, self.target_entropy)
                    adam_step(self.actor_opt, loss_pi + loss_alpha if hp.autotune else loss_pi)
            self._metrics.update(detached(actor_loss=loss_pi, alpha=self.alpha.alpha))

        soft_update(self.critic_target, self.critic, hp.tau)

    def metrics(self) -> list[dict[str, float]]:
        """Per seed: the latest critic / actor losses, mean Q(·, a_t) and α."""
        return per_seed(len(self.seeds), dict(metrics_arrays(self._metrics)))

    def state_dict(self) -> dict[str, Any]:
        return agent_state(self, _MODULES, _OPTIMIZERS)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_agent_state(self, state, _MODULES, _OPTIMIZERS)


_MODULES = ("actor", "critic", "critic_target", "alpha")
_OPTIMIZERS = ("actor_opt", "critic_opt")


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> ASAC:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return ASAC(config, spaces, seeds, device)
