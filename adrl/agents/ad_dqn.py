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

from typing import Any

import numpy as np

from adrl.agents.dqn_parts import (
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
    numpy_layers,
    q_values,
    qnet_state,
    set_lr,
    should_copy_target,
    should_train,
    to_batch,
)
from adrl.agents.nets import net_seed
from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

__all__ = ["ADDQNAgent", "Hyperparams", "build"]

AUX_UPDATE_PROB = 0.5  # the paper's coin: P(train Q^τ) per batch


class ADDQNAgent:
    """AD-DQN with delay Δ = ``config.delay`` and auxiliary delay Δτ = ``config.aux_delay``.

    Args:
        config: validated trial config (``hparams`` is a :class:`Hyperparams`).
        spaces: the env's spaces (discrete actions).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces):
        assert config.aux_delay is not None  # TrialConfig requires it for AD algorithms
        self.hp: Hyperparams = config.hparams
        self.total_steps = config.total_steps
        self.delay = config.effective_delay
        self.aux_delay = config.aux_delay
        self.behavior = config.behavior
        self.n_actions = spaces.n_actions
        self.q = make_qnet(spaces.obs_dim(self.delay), self.n_actions, self.hp,
                           net_seed(config.seed, 0xAD0))
        self.q_aux = make_qnet(spaces.obs_dim(self.aux_delay), self.n_actions, self.hp,
                               net_seed(config.seed, 0xAD1))
        self._q_layers = numpy_layers(self.q.net)  # live views for acting
        self._aux_layers = numpy_layers(self.q_aux.net)
        self.rng = np.random.default_rng([config.seed, 0xADD])  # ε, coin, replay samples
        self.step = 0  # env steps done (as last told by update)
        self.stats = RunningMean()
        # Behaviour-rule counts since the last metrics() read (plain ints: per-step cost).
        self._greedy_steps = 0
        self._disagree = 0  # greedy actions of Q and Q^τ differ
        self._aux_taken = 0  # ... and the rule took Q^τ's

    # ------------------------------------------------------------------ acting
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> int:
        """Action for x: (S + Δ·A,) x_t and x_aux: (S + Δτ·A,) x^τ_t (None at evaluation).

        With x_aux, behaviour "paper" applies the conservative rule; otherwise (evaluation,
        or behaviour "delayed") the greedy action of Q(x_t). ε-greedy when ``explore``.
        """
        if x_aux is None or self.behavior == "delayed":
            def greedy() -> int:
                return int(q_values(self._q_layers, x).argmax())
        else:
            def greedy() -> int:
                return self._paper_rule(x, x_aux)
        if not explore:
            return greedy()
        return epsilon_greedy(self.rng, epsilon_at(self.step, self.hp), self.n_actions, greedy)

    def _paper_rule(self, x: np.ndarray, x_aux: np.ndarray) -> int:
        chosen, a_delayed, a_aux = conservative_action(q_values(self._q_layers, x),
                                                       q_values(self._aux_layers, x_aux))
        self._greedy_steps += 1
        if a_delayed != a_aux:
            self._disagree += 1
            self._aux_taken += chosen == a_aux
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
            if self.rng.random() < AUX_UPDATE_PROB:
                # Auxiliary task: plain DQN on the short-delay view. Its batch is built at
                # delay Δτ only (obs = x^τ_t, next_obs = x^τ_{t+1}): the Δ views are not needed.
                b = to_batch(replay.sample(hp.batch_size, delay=self.aux_delay, gamma=hp.gamma,
                                           rng=self.rng))
                y = max_target(self.q_aux.target, b.reward, b.bootstrap, b.next_obs)
                loss, q_mean = fit(self.q_aux, b.obs, b.action, y)
                self.stats.add(aux_loss=loss, aux_q_mean=q_mean)
            else:
                # Delayed task: Q̂ picks the next action, Q̂^τ values it.
                b = to_batch(replay.sample(hp.batch_size, delay=self.delay,
                                           aux_delay=self.aux_delay, gamma=hp.gamma,
                                           rng=self.rng))
                assert b.next_aux_obs is not None
                y = aux_bootstrap_target(self.q.target, self.q_aux.target, b.reward,
                                         b.bootstrap, b.next_obs, b.next_aux_obs)
                loss, q_mean = fit(self.q, b.obs, b.action, y)
                self.stats.add(loss=loss, q_mean=q_mean)
        if should_copy_target(step, hp):
            copy_target(self.q)
            copy_target(self.q_aux)

    # ------------------------------------------------------------------ reporting, resume
    def metrics(self) -> dict[str, float]:
        """ε, lr, mean losses / Q values of both nets since the last read, and how the
        behaviour rule went: ``disagree`` (fraction of rule steps where the two greedy actions
        differ) and ``aux_taken`` (fraction where the rule took the auxiliary action)."""
        out = {"epsilon": epsilon_at(self.step, self.hp),
               "lr": lr_at(self.step, self.total_steps, self.hp), **self.stats.read()}
        if self._greedy_steps:
            out["disagree"] = self._disagree / self._greedy_steps
            out["aux_taken"] = self._aux_taken / self._greedy_steps
            self._greedy_steps = self._disagree = self._aux_taken = 0
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"q": qnet_state(self.q), "q_aux": qnet_state(self.q_aux),
                "rng": self.rng.bit_generator.state, "step": self.step,
                "stats_last": dict(self.stats.last)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_qnet_state(self.q, state["q"])
        load_qnet_state(self.q_aux, state["q_aux"])
        self.rng.bit_generator.state = state["rng"]
        self.step = int(state["step"])
        self.stats.last = dict(state["stats_last"])


def build(config: TrialConfig, spaces: EnvSpaces) -> ADDQNAgent:
    """Construct the agent for a validated trial config."""
    return ADDQNAgent(config, spaces)
