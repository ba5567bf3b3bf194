"""``--algo bpql``: Belief-Projection-based Q-learning (Kim et al. 2023), AD-SAC's Δτ = 0 case.

Networks: actor π(·|x_t) on the delay-Δ augmented state; critics Q_1, Q_2 on the *undelayed*
state s_t (the replay's view with delay 0, known in hindsight), with Polyak targets; α.
The critic evaluates the delayed policy π on the small, Markov input s_t; there is no π^τ.

    y = Σ_{i<m} γ^i r_{t+i} + γ^m (1 − terminated) · (min_i Q̂_i(s_{t+m}, â) − α log π(â|x_{t+m}))
        with â ~ π(·|x_{t+m})
    π: minimise mean[α log π(â|x_t) − min_i Q_i(s_t, â)],    â ~ π(·|x_t)
    α: minimise mean[−α (log π(â|x_t) − |A|)]                (target entropy −|A|)

Acts with π(x_t) only (the runner passes ``x_aux=None``): a sample while training (uniform
during the warm-up), the mean action at evaluation (a sample with ``eval_sample``).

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
    """BPQL's hyper-parameters: the shared SAC-family defaults (:class:`SacHyperparams`, the
    paper's Appendix A) except where BPQL's authors define their own (docs/sac.md, "Per-algorithm
    defaults"; Kim et al. 2023, NeurIPS, and the authors' code github.com/jangwonkim-cocel/BPQL):

    - ``n_step = 1``: ``bpql.py`` ``train_critic``, y = r + γ (1 − d)(min Q̂(s') − α log π(x')).
      The paper adds multi-step returns to AD-SAC only; ``--set n_step=3`` gives the controlled
      comparison with AD-SAC's target.
    - ``critic_lr = alpha_lr = 3e-4``: ``main.py`` ``--critic-lr`` and ``--temperature-lr``.
    - ``init_alpha = 1.0``: ``bpql.py`` starts tuning at log α = 0 (``torch.zeros(1)``).
    - ``learning_starts = 10_000``: ``main.py`` ``--start-step`` (uniform random actions). The
      authors' first updates come at step 1000 (``--update_after``), on those random rows; here
      updates start with the learned policy, as for every SAC-family agent.
    """

    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    init_alpha: float = 1.0
    learning_starts: int = 10_000
    n_step: int = 1


_SEED_TAG = 0xB9C1
_ACTOR_TAG, _Q1_TAG, _Q2_TAG = 0xB9C10, 0xB9C11, 0xB9C12


class BPQL:
    """Actor on x_t, critic on s_t for a block of K seeds (module docstring).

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
        # x_t → π; the twin critic on the undelayed s_t (the belief projection).
        (self.actor, self.critic, self.critic_target, self.alpha, self.actor_opt,
         self.critic_opt) = sac_networks(hp, self.seeds, obs_dim, spaces.state_dim,
                                         spaces.action_dim, self.low, self.high,
                                         (_ACTOR_TAG, _Q1_TAG, _Q2_TAG), self.device)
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
        # aux_delay=0: the undelayed states s_t, s_{t+m} alongside x_t, x_{t+m}.
        batch = replay.sample(hp.batch_size, delay=self.delay, aux_delay=0, n_step=hp.n_step,
                              gamma=hp.gamma, rngs=self.rngs)
        # x, x2 (K, B, S + Δ·A), s, s2 (K, B, S), a (K, B, A), r / discount / terminated (K, B).
        x, s, a, r, x2, s2, discount, terminated = batch_tensors(*batch, device=self.device)

        # Critics Q_i(s_t, a_t) → y; the next action comes from the delayed actor on x_{t+m}.
        with torch.no_grad():
            a2, logp2 = self.actor.sample(x2, self.gens)
            v = soft_value(self.critic_target.min_q(s2, a2), self.alpha.alpha, logp2)
            y = n_step_target(r, discount, terminated, v)
        q1, q2 = self.critic(s, a)
        loss_q = critic_loss(q1, q2, y)  # (K,)
        adam_step(self.critic_opt, loss_q)
        self._metrics.update(detached(critic_loss=loss_q, q_mean=q1.mean(dim=-1)))

        # Actor on x_t, judged by the critics on the true state s_t.
        if step % hp.actor_every == 0:
            for _ in range(hp.actor_every):
                with frozen(self.critic):
                    a_new, logp = self.actor.sample(x, self.gens)
                    loss_pi = actor_loss(logp, self.critic.min_q(s, a_new), self.alpha.alpha)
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
          device: torch.device | None = None) -> BPQL:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return BPQL(config, spaces, seeds, device)
