"""``--algo ad-sac``: Auxiliary-Delayed Soft Actor-Critic (the paper's Algorithm "AD-SAC").

Networks (Δ: the task's delay, Δτ < Δ: the auxiliary delay):

    π(·|x_t)            actor on the delay-Δ augmented state x_t (the policy we deploy)
    π^τ(·|x^τ_t)        auxiliary actor on the delay-Δτ view x^τ_t
    Q^τ_1, Q^τ_2        critics on (x^τ_t, a), with Polyak-averaged targets Q̂^τ_1, Q̂^τ_2
    α, α^τ              one entropy temperature per actor, each tuned towards −|A|

Critic target (n-step, m ≤ n cut at the episode end; truncation keeps the bootstrap):

    y = Σ_{i<m} γ^i r_{t+i} + γ^m (1 − terminated) ·
        min( Q̂^τ_1(x^τ_{t+m}, â^τ) − α^τ log π^τ(â^τ|x^τ_{t+m}),     â^τ ~ π^τ(·|x^τ_{t+m})
             Q̂^τ_2(x^τ_{t+m}, â)   − α   log π(â|x_{t+m}) )            â   ~ π(·|x_{t+m})

Policy step (each actor step is one of the two, with probability ½ each):

    π^τ:  minimise mean[α^τ log π^τ(â|x^τ_t) − min_i Q^τ_i(x^τ_t, â)],  â ~ π^τ(·|x^τ_t)
    π:    minimise mean[α   log π(â|x_t)     − min_i Q^τ_i(x^τ_t, â)],  â ~ π(·|x_t)

Both critics enter the min of the π step (the reference code reads Q^τ_1 twice there).

Behaviour (``config.behavior``): "paper" samples a ~ π(x_t) and a^τ ~ π^τ(x^τ_t) and keeps the
one with the lower min_i Q^τ_i(x^τ_t, ·) (the paper's conservative rule; it reads x^τ_t, which a
truly Δ-delayed agent cannot observe at time t); "delayed" acts with a ~ π(x_t) alone.
Evaluation always uses π alone: its mean action, or a sample with ``eval_sample``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from adrl.agents.nets import as_tensor, net_seed, seeded_init, soft_update
from adrl.agents.sac_parts import (
    SacHyperparams,
    TanhGaussianActor,
    Temperature,
    TwinCritic,
    actor_loss,
    adam_step,
    agent_state,
    batch_tensors,
    critic_loss,
    frozen,
    load_agent_state,
    n_step_target,
    noise_generator,
    temperature_loss,
    to_env_action,
    uniform_action,
)
from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

# The SAC family shares one validated set of hyper-parameters (Appendix A defaults).
Hyperparams = SacHyperparams

_SEED_TAG = 0xAD5AC


class ADSAC:
    """AD-SAC agent (module docstring).

    Args:
        config: the validated trial config (its ``aux_delay`` is Δτ).
        spaces: the env's spaces (continuous actions).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces):
        hp: SacHyperparams = config.hparams
        assert config.aux_delay is not None  # TrialConfig requires it for AD algorithms
        self.hp = hp
        self.delay, self.aux_delay = config.effective_delay, config.aux_delay
        self.behavior, self.eval_sample = config.behavior, config.eval_sample
        self.low, self.high = spaces.action_low, spaces.action_high
        self.target_entropy = -float(spaces.action_dim)
        self.rng = np.random.default_rng([config.seed, _SEED_TAG])  # replay, coin flips, warm-up
        self.gen = noise_generator(config.seed, _SEED_TAG)  # action noise
        obs_dim, aux_dim = spaces.obs_dim(self.delay), spaces.obs_dim(self.aux_delay)
        with seeded_init(net_seed(config.seed, _SEED_TAG)):  # thread-safe, seeded weights
            self.actor = TanhGaussianActor(obs_dim, hp.hidden, self.low, self.high)
            self.aux_actor = TanhGaussianActor(aux_dim, hp.hidden, self.low, self.high)
            self.critic = TwinCritic(aux_dim, spaces.action_dim, hp.hidden)
            self.critic_target = copy.deepcopy(self.critic)
            self.alpha = Temperature(hp.init_alpha)
            self.aux_alpha = Temperature(hp.init_alpha)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=hp.actor_lr)
        self.aux_actor_opt = torch.optim.Adam(self.aux_actor.parameters(), lr=hp.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=hp.critic_lr)
        self.alpha_opt = torch.optim.Adam(self.alpha.parameters(), lr=hp.alpha_lr)
        self.aux_alpha_opt = torch.optim.Adam(self.aux_alpha.parameters(), lr=hp.alpha_lr)
        self.step = 0  # env steps seen by update(); act() reads it for the warm-up
        self._metrics: dict[str, float] = {}

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> np.ndarray:
        """An action in the Box bounds, (A,) float32.

        Args:
            x: (S + Δ·A,) x_t.
            x_aux: (S + Δτ·A,) x^τ_t for the "paper" rule while exploring; None when it has
                not arrived (random delays), then π acts alone.
            explore: training (warm-up, then the behaviour rule) vs evaluation (π alone).
        """
        xt = as_tensor(x).unsqueeze(0)  # (1, S + Δ·A)
        if not explore:
            a = self.actor.sample(xt, self.gen)[0] if self.eval_sample else self.actor.mode(xt)
            return to_env_action(a, self.low, self.high)
        if self.step < self.hp.learning_starts:
            return uniform_action(self.rng, self.low, self.high)
        a, _ = self.actor.sample(xt, self.gen)  # (1, A)
        if self.behavior == "delayed" or x_aux is None:
            # x^τ_t is None when it has not arrived (random delays): π alone, as "delayed".
            return to_env_action(a, self.low, self.high)
        xa = as_tensor(x_aux).unsqueeze(0)  # (1, S + Δτ·A)
        a_aux, _ = self.aux_actor.sample(xa, self.gen)
        q = self.critic.min_q(xa.expand(2, -1), torch.cat([a, a_aux]))  # (2,)
        # The conservative pick: the candidate the auxiliary critics value lower.
        chosen = a if q[0] <= q[1] else a_aux
        return to_env_action(chosen, self.low, self.high)

    # ------------------------------------------------------------------ learning
    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """One critic step every env step after the warm-up; actor steps every ``actor_every``."""
        self.step = step
        hp = self.hp
        if step < hp.learning_starts:
            return
        batch = replay.sample(hp.batch_size, delay=self.delay, aux_delay=self.aux_delay,
                              n_step=hp.n_step, gamma=hp.gamma, rng=self.rng)
        x, xa, a, r, x2, xa2, discount, terminated = batch_tensors(*batch)

        # Critics Q^τ_i(x^τ_t, a_t) → y; the bootstrap mixes both actors' soft values.
        with torch.no_grad():
            a2_aux, logp2_aux = self.aux_actor.sample(xa2, self.gen)
            a2, logp2 = self.actor.sample(x2, self.gen)
            v_aux = self.critic_target.q1_of(xa2, a2_aux) - self.aux_alpha.alpha * logp2_aux
            v = self.critic_target.q2_of(xa2, a2) - self.alpha.alpha * logp2
            y = n_step_target(r, discount, terminated, torch.minimum(v_aux, v))
        q1, q2 = self.critic(xa, a)
        loss_q = critic_loss(q1, q2, y)
        adam_step(self.critic_opt, loss_q)
        self._metrics.update(critic_loss=loss_q.item(), q_mean=q1.detach().mean().item())

        # Actors: a fair coin picks π^τ on x^τ_t or π on x_t; both are judged by min_i Q^τ_i.
        if step % hp.actor_every == 0:
            for _ in range(hp.actor_every):
                with frozen(self.critic):
                    if self.rng.random() < 0.5:
                        a_new, logp = self.aux_actor.sample(xa, self.gen)
                        loss_pi = actor_loss(logp, self.critic.min_q(xa, a_new),
                                             self.aux_alpha.alpha)
                        adam_step(self.aux_actor_opt, loss_pi)
                        if hp.autotune:
                            adam_step(self.aux_alpha_opt,
                                      temperature_loss(self.aux_alpha, logp, self.target_entropy))
                        self._metrics["aux_actor_loss"] = loss_pi.item()
                    else:
                        a_new, logp = self.actor.sample(x, self.gen)
                        loss_pi = actor_loss(logp, self.critic.min_q(xa, a_new),
                                             self.alpha.alpha)
                        adam_step(self.actor_opt, loss_pi)
                        if hp.autotune:
                            adam_step(self.alpha_opt,
                                      temperature_loss(self.alpha, logp, self.target_entropy))
                        self._metrics["actor_loss"] = loss_pi.item()
            self._metrics.update(alpha=float(self.alpha.alpha),
                                 aux_alpha=float(self.aux_alpha.alpha))

        soft_update(self.critic_target, self.critic, hp.tau)

    # ------------------------------------------------------------------ bookkeeping
    def metrics(self) -> dict[str, float]:
        return dict(self._metrics)

    def state_dict(self) -> dict[str, Any]:
        return agent_state(self, _MODULES, _OPTIMIZERS)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_agent_state(self, state, _MODULES, _OPTIMIZERS)


_MODULES = ("actor", "aux_actor", "critic", "critic_target", "alpha", "aux_alpha")
_OPTIMIZERS = ("actor_opt", "aux_actor_opt", "critic_opt", "alpha_opt", "aux_alpha_opt")


def build(config: TrialConfig, spaces: EnvSpaces) -> ADSAC:
    """Construct the agent for a validated trial config."""
    return ADSAC(config, spaces)
