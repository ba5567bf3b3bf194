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
truly Δ-delayed agent cannot observe at time t); "delayed" acts with a ~ π(x_t) alone, and is
ad-sac's default (``AlgoSpec.behavior``: the paper's rule biases π in stochastic tasks, most at
Δτ = 0; docs/sac.md). Evaluation always uses π alone: its mean action, or a sample with
``eval_sample``.

A block of K seeds trains as one agent (networks stacked on a leading seed axis; every tensor
below is (K, B, ...)). Each seed samples its replay rows, warm-up actions and Gaussian noise
from its own generators (``rngs[k]``, ``gens[k]``). The coin that picks π^τ or π is one flip per
policy step for the whole block (``coin``): a schedule shared by every seed
(:func:`adrl.agents.nets.schedule_coin`), so all K seeds train the same actor at a step, every
stacked tensor's Adam step count stays exact per seed, and a seed trains the same alone or in
any block.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from adrl.agents.nets import (
    as_tensor,
    init_generators,
    per_seed,
    schedule_coin,
    seed_rngs,
    soft_update,
)
from adrl.agents.sac_parts import (
    SacHyperparams,
    TanhGaussianActor,
    Temperature,
    TwinCritic,
    actor_loss,
    adam,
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
    soft_value,
    temperature_loss,
    to_env_actions,
    uniform_actions,
)
from adrl.agents.sac_parts import work_schedule as work_schedule  # the plan's counts
from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

# The SAC family shares one validated set of hyper-parameters (Appendix A defaults).
Hyperparams = SacHyperparams

_SEED_TAG = 0xAD5AC
_ACTOR_TAG, _AUX_ACTOR_TAG, _Q1_TAG, _Q2_TAG, _COIN_TAG = 0xAD5A0, 0xAD5A1, 0xAD5A2, 0xAD5A3, 0xC014


class ADSAC:
    """AD-SAC agent for a block of K seeds (module docstring).

    Args:
        config: the validated trial config (its ``aux_delay`` is Δτ).
        spaces: the env's spaces (continuous actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        hp: SacHyperparams = config.hparams
        assert config.aux_delay is not None  # TrialConfig requires it for AD algorithms
        self.hp = hp
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.device = device if device is not None else torch.device("cpu")
        self.delay, self.aux_delay = config.effective_delay, config.aux_delay
        self.behavior, self.eval_sample = config.behavior, config.eval_sample
        self.low, self.high = spaces.action_low, spaces.action_high
        self.target_entropy = -float(spaces.action_dim)
        self.rngs = seed_rngs(self.seeds, _SEED_TAG)  # per seed: replay rows, warm-up
        self.gens = noise_generators(self.seeds, _SEED_TAG)  # per seed: action noise
        self.coin = schedule_coin(_COIN_TAG)  # the actor coin: one schedule for every seed
        k, obs_dim, aux_dim = len(self.seeds), spaces.obs_dim(self.delay), spaces.obs_dim(
            self.aux_delay)
        self.actor = TanhGaussianActor(obs_dim, hp.hidden, self.low, self.high,
                                       init_generators(self.seeds, _ACTOR_TAG)).to(self.device)
        self.aux_actor = TanhGaussianActor(aux_dim, hp.hidden, self.low, self.high,
                                           init_generators(self.seeds, _AUX_ACTOR_TAG)
                                           ).to(self.device)
        self.critic = TwinCritic(aux_dim, spaces.action_dim, hp.hidden,
                                 init_generators(self.seeds, _Q1_TAG),
                                 init_generators(self.seeds, _Q2_TAG)).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.alpha = Temperature(hp.init_alpha, k).to(self.device)
        self.aux_alpha = Temperature(hp.init_alpha, k).to(self.device)
        # Each actor steps together with its temperature (sac_parts.adam_step).
        self.actor_opt = adam((self.actor, hp.actor_lr), (self.alpha, hp.alpha_lr))
        self.aux_actor_opt = adam((self.aux_actor, hp.actor_lr), (self.aux_alpha, hp.alpha_lr))
        self.critic_opt = adam((self.critic, hp.critic_lr))
        self.step = 0  # env steps seen by update(); act() reads it for the warm-up
        self._metrics: dict[str, torch.Tensor | np.ndarray] = {}  # name → (K,)
        # Behaviour-rule counts since the last metrics() read, per seed: steps the rule
        # decided (x^τ_t arrived, past the warm-up) and steps it executed π^τ's action.
        self._rule_steps = np.zeros(k)
        self._aux_taken = np.zeros(k)

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions in the Box bounds, (K, A) float32.

        Args:
            x: (K, S + Δ·A) x_t.
            x_aux: (K, S + Δτ·A) x^τ_t for the "paper" rule while exploring, or None. A row
                of NaNs means that seed's x^τ_t has not arrived (random delays): that seed
                acts with π(x_t) alone (and draws no π^τ noise).
            explore: training (warm-up, then the behaviour rule) vs evaluation (π alone).
            active: (K,) bool or None, at evaluation: an inactive seed draws no
                ``eval_sample`` noise (its action is to be ignored).
        """
        if explore and self.step < self.hp.learning_starts:
            return uniform_actions(self.rngs, self.low, self.high)
        xt = as_tensor(x, device=self.device).unsqueeze(1)  # (K, 1, S + Δ·A)
        if not explore:
            a = (self.actor.sample(xt, self.gens, draw=active)[0] if self.eval_sample
                 else self.actor.mode(xt))
            return to_env_actions(a, self.low, self.high)
        a, _ = self.actor.sample(xt, self.gens)  # (K, 1, A)
        arrived = None if x_aux is None else ~np.isnan(x_aux).all(axis=-1)  # (K,)
        if self.behavior == "delayed" or arrived is None or not arrived.any():
            return to_env_actions(a, self.low, self.high)
        assert x_aux is not None
        xa = as_tensor(np.where(arrived[:, None], x_aux, 0.0),
                       device=self.device).unsqueeze(1)  # (K, 1, S + Δτ·A)
        a_aux, _ = self.aux_actor.sample(xa, self.gens, draw=arrived)
        q = self.critic.min_q(xa.expand(-1, 2, -1), torch.cat([a, a_aux], dim=1))  # (K, 2)
        # The conservative pick: the candidate the auxiliary critics value lower (π where
        # x^τ_t has not arrived).
        take_aux = (q[:, 1] < q[:, 0]) & as_tensor(arrived, torch.bool, self.device)
        self._rule_steps += arrived
        self._aux_taken += take_aux.cpu().numpy()
        return to_env_actions(torch.where(take_aux[:, None, None], a_aux, a),
                              self.low, self.high)

    # ------------------------------------------------------------------ learning
    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """One critic step every env step after the warm-up; actor steps every ``actor_every``."""
        self.step = step
        hp = self.hp
        if not learns_at(step, hp):
            return
        batch = replay.sample(hp.batch_size, delay=self.delay, aux_delay=self.aux_delay,
                              n_step=hp.n_step, gamma=hp.gamma, rngs=self.rngs)
        # x (K, B, S + Δ·A), xa (K, B, S + Δτ·A), a (K, B, A), r / discount / terminated (K, B).
        x, xa, a, r, x2, xa2, discount, terminated = batch_tensors(*batch, device=self.device)

        # Critics Q^τ_i(x^τ_t, a_t) → y; the bootstrap mixes both actors' soft values.
        with torch.no_grad():
            a2_aux, logp2_aux = self.aux_actor.sample(xa2, self.gens)
            a2, logp2 = self.actor.sample(x2, self.gens)
            # Q̂^τ_1 on π^τ's action, Q̂^τ_2 on π's, both at x^τ_{t+m}: one pass of the stack.
            q1_next, q2_next = self.critic_target.q1_and_q2_of(xa2, a2_aux, xa2, a2)
            v_aux = soft_value(q1_next, self.aux_alpha.alpha, logp2_aux)
            v = soft_value(q2_next, self.alpha.alpha, logp2)
            y = n_step_target(r, discount, terminated, torch.minimum(v_aux, v))
        q1, q2 = self.critic(xa, a)
        loss_q = critic_loss(q1, q2, y)  # (K,)
        adam_step(self.critic_opt, loss_q)
        self._metrics.update(detached(critic_loss=loss_q, q_mean=q1.mean(dim=-1)))

        # Actors: a fair coin (one flip for the block, from the shared schedule) picks π^τ on
        # x^τ_t or π on x_t; both are judged by min_i Q^τ_i(x^τ_t, ·).
        if step % hp.actor_every == 0:
            for _ in range(hp.actor_every):
                with frozen(self.critic):
                    if self.coin.random() < 0.5:
                        a_new, logp = self.aux_actor.sample(xa, self.gens)
                        loss_pi = actor_loss(logp, self.critic.min_q(xa, a_new),
                                             self.aux_alpha.alpha)
                        loss_alpha = temperature_loss(self.aux_alpha, logp, self.target_entropy)
                        adam_step(self.aux_actor_opt,
                                  loss_pi + loss_alpha if hp.autotune else loss_pi)
                        self._metrics.update(detached(aux_actor_loss=loss_pi))
                    else:
                        a_new, logp = self.actor.sample(x, self.gens)
                        loss_pi = actor_loss(logp, self.critic.min_q(xa, a_new),
                                             self.alpha.alpha)
                        loss_alpha = temperature_loss(self.alpha, logp, self.target_entropy)
                        adam_step(self.actor_opt,
                                  loss_pi + loss_alpha if hp.autotune else loss_pi)
                        self._metrics.update(detached(actor_loss=loss_pi))
            self._metrics.update(alpha=self.alpha.alpha, aux_alpha=self.aux_alpha.alpha)

        soft_update(self.critic_target, self.critic, hp.tau)

    # ------------------------------------------------------------------ bookkeeping
    def metrics(self) -> list[dict[str, float]]:
        """Per seed: the latest critic / actor losses, mean Q(x^τ_t, a_t), α and α^τ, and,
        under the "paper" rule, ``aux_taken``: the fraction of the rule's steps since the
        last read that executed π^τ's candidate (docs/sac.md, the behaviour rule's bias; 0
        where the rule took no step). Its presence follows the behaviour alone, never the block
        mates' steps: a seed's records are its own."""
        out: dict[str, np.ndarray | float] = dict(metrics_arrays(self._metrics))
        if self.behavior == "paper":
            out["aux_taken"] = self._aux_taken / np.maximum(self._rule_steps, 1)
            self._rule_steps[:] = 0
            self._aux_taken[:] = 0
        return per_seed(len(self.seeds), out)

    def state_dict(self) -> dict[str, Any]:
        return agent_state(self, _MODULES, _OPTIMIZERS)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_agent_state(self, state, _MODULES, _OPTIMIZERS)


_MODULES = ("actor", "aux_actor", "critic", "critic_target", "alpha", "aux_alpha")
_OPTIMIZERS = ("actor_opt", "aux_actor_opt", "critic_opt")


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> ADSAC:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return ADSAC(config, spaces, seeds, device)
