"""``--algo a-dqn`` and ``--algo dqn``: DQN on x_t = (s_{t-Δ}, a_{t-Δ}, ..., a_{t-1}).

``dqn`` is the same module with Δ forced to 0 by the runner (the registry marks it delay-free),
so it acts on the true current state s_t: the upper reference of normalised scores.

The paper's discrete baseline (A-DQN). One Q-network Q_ψ on x_t with a hard-copied target:

    y = r + γ(1 − terminated)·max_a Q̂(x_{t+1}, a),    loss = mean((Q(x_t, a_t) − y)²)

one batch every ``train_freq`` env steps, ε-greedy on Q(x_t), greedy at evaluation.
Hyper-parameters: :class:`adrl.agents.dqn_parts.Hyperparams` (paper vs reference code there).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from adrl.agents.dqn_parts import (
    Hyperparams,
    RunningMean,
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

__all__ = ["ADQNAgent", "Hyperparams", "build"]


class ADQNAgent:
    """DQN on x_t (delay Δ = ``config.effective_delay``).

    Args:
        config: validated trial config (``hparams`` is a :class:`Hyperparams`).
        spaces: the env's spaces (discrete actions).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces):
        self.hp: Hyperparams = config.hparams
        self.total_steps = config.total_steps
        self.delay = config.effective_delay
        self.n_actions = spaces.n_actions
        self.q = make_qnet(spaces.obs_dim(self.delay), self.n_actions, self.hp,
                           net_seed(config.seed, 0xD0))
        self._q_layers = numpy_layers(self.q.net)  # live views for acting
        self.rng = np.random.default_rng([config.seed, 0xA0D])  # ε draws and replay samples
        self.step = 0  # env steps done (as last told by update)
        self.stats = RunningMean()

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> int:
        """ε-greedy (explore) or greedy action of Q(x_t); x: (S + Δ·A,). x_aux is unused."""
        if not explore:
            return int(q_values(self._q_layers, x).argmax())
        epsilon = epsilon_at(self.step, self.hp)
        return epsilon_greedy(self.rng, epsilon, self.n_actions,
                              lambda: int(q_values(self._q_layers, x).argmax()))

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """A DQN gradient step every ``train_freq`` steps, a target copy every
        ``target_update_freq`` steps, both once ``learning_starts`` steps are done."""
        hp = self.hp
        self.step = step
        if should_train(step, hp):
            set_lr(self.q, lr_at(step, self.total_steps, hp))
            b = to_batch(replay.sample(hp.batch_size, delay=self.delay, gamma=hp.gamma,
                                       rng=self.rng))
            y = max_target(self.q.target, b.reward, b.bootstrap, b.next_obs)  # (B,)
            loss, q_mean = fit(self.q, b.obs, b.action, y)
            self.stats.add(loss=loss, q_mean=q_mean)
        if should_copy_target(step, hp):
            copy_target(self.q)

    def metrics(self) -> dict[str, float]:
        """ε, learning rate, and mean TD loss / Q(x, a) since the last read."""
        return {"epsilon": epsilon_at(self.step, self.hp),
                "lr": lr_at(self.step, self.total_steps, self.hp), **self.stats.read()}

    def state_dict(self) -> dict[str, Any]:
        return {"q": qnet_state(self.q), "rng": self.rng.bit_generator.state,
                "step": self.step, "stats_last": dict(self.stats.last)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_qnet_state(self.q, state["q"])
        self.rng.bit_generator.state = state["rng"]
        self.step = int(state["step"])
        self.stats.last = dict(state["stats_last"])


def build(config: TrialConfig, spaces: EnvSpaces) -> ADQNAgent:
    """Construct the agent for a validated trial config."""
    return ADQNAgent(config, spaces)
