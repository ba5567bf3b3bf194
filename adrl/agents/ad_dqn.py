"""``--algo ad-dqn``: auxiliary-delayed DQN (the paper's Section 4.2 and Appendix A, Alg. 1).

Two Q-networks, each with a hard-copied target network:

    Q_ψ   on x_t   (delay Δ,  (S + Δ·A,))  — the policy that is deployed (evaluation acts on it)
    Q^τ_θ on x^τ_t (delay Δτ, (S + Δτ·A,)) — the auxiliary short-delay task

Every ``train_freq`` env steps one batch trains *one* of them, chosen by a fair coin:

    Q^τ:  y = r + γ(1 − terminated)·max_a Q̂^τ(x^τ_{t+1}, a)                 (plain DQN)
    Q:    y = r + γ(1 − terminated)·Q̂^τ(x^τ_{t+1}, argmax_a Q̂(x_{t+1}, a))   (bootstrap on Q^τ)

so Q learns the value of its own greedy policy as judged by the better-informed Q^τ.

Behaviour during training (``config.behavior``):
    "paper":   ε-greedy around the paper's conservative rule — take the greedy actions of
               Q(x_t) and Q^τ(x^τ_t) and keep the one Q^τ values lower;
    "delayed": ε-greedy on Q(x_t) alone (what a truly delayed agent can do).
Evaluation (x_aux=None) is greedy on Q(x_t). Hyper-parameters:
:class:`adrl.agents.dqn_parts.Hyperparams`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from adrl.agents.dqn_parts import (
    Actor,
    Hyperparams,
    RunningMean,
    aux_bootstrap_target,
    conservative_action,
    copy_target,
    epsilon_at,
    epsilon_greedy,
    fit,
    load_qnet_state,
    lr_at,
    make_qnet,
    max_target,
    qnet_state,
    set_lr,
    should_copy_target,
    should_train,
    to_batch,
)
from adrl.agents.dqn_parts import work_schedule as work_schedule  # the plan's counts
from adrl.agents.nets import init_generators, per_seed, schedule_coin, seed_rngs
from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

__all__ = ["ADDQNAgent", "Hyperparams", "build"]

AUX_UPDATE_PROB = 0.5  # the paper's coin: P(train Q^τ) per batch


class ADDQNAgent:
    """AD-DQN with delay Δ = ``config.delay`` and auxiliary delay Δτ = ``config.aux_delay``,
    for a block of K seeds.

    The coin that picks Q or Q^τ is one draw per batch for the whole block, from a schedule
    shared by every seed (:func:`adrl.agents.nets.schedule_coin`): all K seeds train the same
    network at a step, so every stacked tensor's Adam step count stays exact per seed, and a
    seed trains the same alone or in any block. Exploration and replay samples come from each
    seed's own generator.

    Args:
        config: validated trial config (``hparams`` is a :class:`Hyperparams`).
        spaces: the env's spaces (discrete actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        assert config.aux_delay is not None  # TrialConfig requires it for AD algorithms
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.hp: Hyperparams = config.hparams
        self.total_steps = config.total_steps
        self.delay = config.effective_delay
        self.aux_delay = config.aux_delay
        self.behavior = config.behavior
        self.n_actions = spaces.n_actions
        self.device = device
        self.q = make_qnet(spaces.obs_dim(self.delay), self.n_actions, self.hp,
                           init_generators(self.seeds, 0xAD0), device)
        self.q_aux = make_qnet(spaces.obs_dim(self.aux_delay), self.n_actions, self.hp,
                               init_generators(self.seeds, 0xAD1), device)
        self._greedy = Actor(self.q.net)
        self._greedy_aux = Actor(self.q_aux.net)
        self.rngs = seed_rngs(self.seeds, 0xADD)  # per seed: ε and replay samples
        self.coin = schedule_coin(0xC014)  # one schedule for every seed
        self.step = 0  # env steps done (as last told by update)
        k = len(self.seeds)
        self.stats = RunningMean(k)
        # Behaviour-rule counts since the last metrics() read, per seed.
        self._greedy_steps = np.zeros(k)
        self._disagree = np.zeros(k)  # greedy actions of Q and Q^τ differ
        self._aux_taken = np.zeros(k)  # ... and the rule took Q^τ's

    # ------------------------------------------------------------------ acting
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions (K,) int64 for x: (K, S + Δ·A) x_t and x_aux: (K, S + Δτ·A) x^τ_t (None
        at evaluation; a NaN row where that seed's x^τ_t has not arrived).

        With x_aux, behaviour "paper" applies the conservative rule; otherwise (evaluation,
        or behaviour "delayed") the greedy action of Q(x_t). ε-greedy when ``explore``.
        ``active`` is unused: greedy evaluation draws nothing.
        """
        if x_aux is None or self.behavior == "delayed":
            def greedy() -> np.ndarray:
                return self._greedy(x).argmax(axis=-1)
        else:
            def greedy() -> np.ndarray:
                return self._paper_rule(x, x_aux)
        if not explore:
            return greedy()
        return epsilon_greedy(self.rngs, epsilon_at(self.step, self.hp), self.n_actions, greedy)

    def _paper_rule(self, x: np.ndarray, x_aux: np.ndarray) -> np.ndarray:
        # A NaN row: that seed's x^τ_t has not arrived (random delays); it acts on Q(x_t).
        arrived = ~np.isnan(x_aux[:, 0])
        everyone = bool(arrived.all())
        if not everyone:
            x_aux = np.where(arrived[:, None], x_aux, 0.0).astype(np.float32)
        chosen, a_delayed, a_aux = conservative_action(self._greedy(x), self._greedy_aux(x_aux))
        if not everyone:
            chosen = np.where(arrived, chosen, a_delayed)
        differ = arrived & (a_delayed != a_aux)
        self._greedy_steps += arrived
        self._disagree += differ
        self._aux_taken += differ & (chosen == a_aux)
        return chosen

    # ------------------------------------------------------------------ learning
    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """Every ``train_freq`` steps one batch trains Q^τ or Q (fair coin); both targets are
        copied every ``target_update_freq`` steps; nothing before ``learning_starts``."""
        hp = self.hp
        self.step = step
        if should_train(step, hp):
            lr = lr_at(step, self.total_steps, hp)
            set_lr(self.q, lr)
            set_lr(self.q_aux, lr)
            if self.coin.random() < AUX_UPDATE_PROB:
                # Auxiliary task: plain DQN on the short-delay view. Its batch is built at
                # delay Δτ only (obs = x^τ_t, next_obs = x^τ_{t+1}): the Δ views are not needed.
                b = to_batch(replay.sample(hp.batch_size, delay=self.aux_delay, gamma=hp.gamma,
                                           rngs=self.rngs), self.device)
                y = max_target(self.q_aux.target, b.reward, b.bootstrap, b.next_obs)
                loss, q_mean = fit(self.q_aux, b.obs, b.action, y)
                self.stats.add(aux_loss=loss, aux_q_mean=q_mean)
            else:
                # Delayed task: Q̂ picks the next action, Q̂^τ values it.
                b = to_batch(replay.sample(hp.batch_size, delay=self.delay,
                                           aux_delay=self.aux_delay, gamma=hp.gamma,
                                           rngs=self.rngs), self.device)
                assert b.next_aux_obs is not None
                y = aux_bootstrap_target(self.q.target, self.q_aux.target, b.reward,
                                         b.bootstrap, b.next_obs, b.next_aux_obs)
                loss, q_mean = fit(self.q, b.obs, b.action, y)
                self.stats.add(loss=loss, q_mean=q_mean)
        if should_copy_target(step, hp):
            copy_target(self.q)
            copy_target(self.q_aux)

    # ------------------------------------------------------------------ reporting, resume
    def metrics(self) -> list[dict[str, float]]:
        """Per seed: ε, lr, mean losses / Q values of both nets since the last read, and how
        the behaviour rule went: ``disagree`` (fraction of rule steps where the two greedy
        actions differ) and ``aux_taken`` (fraction where the rule took the auxiliary
        action; both 0 where the rule took no step, and present under the "paper" rule alone,
        never by the block mates' steps: a seed's records are its own)."""
        out: dict[str, Any] = {"epsilon": epsilon_at(self.step, self.hp),
                               "lr": lr_at(self.step, self.total_steps, self.hp),
                               **self.stats.read()}
        if self.behavior == "paper":
            out["disagree"] = self._disagree / np.maximum(self._greedy_steps, 1)
            out["aux_taken"] = self._aux_taken / np.maximum(self._greedy_steps, 1)
            for counts in (self._greedy_steps, self._disagree, self._aux_taken):
                counts[:] = 0
        return per_seed(len(self.seeds), out)

    def state_dict(self) -> dict[str, Any]:
        return {"q": qnet_state(self.q), "q_aux": qnet_state(self.q_aux),
                "rngs": [r.bit_generator.state for r in self.rngs],
                "coin": self.coin.bit_generator.state, "step": self.step,
                "stats_last": self.stats.state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_qnet_state(self.q, state["q"])
        load_qnet_state(self.q_aux, state["q_aux"])
        for rng, st in zip(self.rngs, state["rngs"], strict=True):
            rng.bit_generator.state = st
        self.coin.bit_generator.state = state["coin"]
        self.step = int(state["step"])
        self.stats.load(state["stats_last"])


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> ADDQNAgent:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return ADDQNAgent(config, spaces, seeds, device)
