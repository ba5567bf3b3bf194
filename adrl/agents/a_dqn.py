"""``--algo a-dqn``, ``a-ddqn`` and ``dqn``: DQN on x_t = (s_{t-Δ}, a_{t-Δ}, ..., a_{t-1}).

``dqn`` is the same module with Δ forced to 0 by the runner (the registry marks it delay-free),
so it acts on the true current state s_t: the upper reference of normalised scores.

The paper's discrete baseline (A-DQN). One Q-network Q_ψ on x_t with a hard-copied target:

    y = r + γ(1 − terminated)·max_a Q̂(x_{t+1}, a),    loss = mean((Q(x_t, a_t) − y)²)

one batch every ``train_freq`` env steps, ε-greedy on Q(x_t), greedy at evaluation.
``a-ddqn`` is the registry's variant with :class:`Options` ``target="double"``, Double DQN
(van Hasselt et al. 2016): the online Q picks the action, the target Q̂ values it,

    y = r + γ(1 − terminated)·Q̂(x_{t+1}, argmax_a Q(x_{t+1}, a)),

which removes max's overestimation of noisy values. Nothing else differs.
Hyper-parameters: :class:`adrl.agents.dqn_parts.Hyperparams` (paper vs reference code there).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from adrl.agents.dqn_parts import (
    Actor,
    Hyperparams,
    RunningMean,
    copy_target,
    double_target,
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
from adrl.agents.nets import init_generators, per_seed, seed_rngs
from adrl.config import TrialConfig
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

__all__ = ["ADQNAgent", "Hyperparams", "Options", "build"]

TARGETS = ("max", "double")


@dataclass(frozen=True)
class Options:
    """What makes a registry entry of this module a variant (``adrl.algos.AlgoSpec.options``).

    Attributes:
        target: the TD target's bootstrap: "max", DQN's max_a Q̂(x', a) (``a-dqn``, ``dqn``),
            or "double", Double DQN's Q̂(x', argmax_a Q(x', a)) (``a-ddqn``).
    """

    target: str = "max"

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ConfigError(f"options.target={self.target!r} must be one of {list(TARGETS)}")


class ADQNAgent:
    """DQN on x_t (delay Δ = ``config.effective_delay``) for a block of K seeds.

    Args:
        config: validated trial config (``hparams`` is a :class:`Hyperparams`).
        spaces: the env's spaces (discrete actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.hp: Hyperparams = config.hparams
        self.target: str = config.options.target
        self.total_steps = config.total_steps
        self.delay = config.effective_delay
        self.n_actions = spaces.n_actions
        self.device = device
        self.q = make_qnet(spaces.obs_dim(self.delay), self.n_actions, self.hp,
                           init_generators(self.seeds, 0xD0), device)
        self._greedy = Actor(self.q.net)
        self.rngs = seed_rngs(self.seeds, 0xA0D)  # per seed: ε draws and replay samples
        self.step = 0  # env steps done (as last told by update)
        self.stats = RunningMean(len(self.seeds))

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """ε-greedy (explore) or greedy actions of Q(x_t), (K,) int64; x: (K, S + Δ·A).
        x_aux is unused; so is ``active`` (greedy evaluation draws nothing)."""
        if not explore:
            return self._greedy(x).argmax(axis=-1)
        epsilon = epsilon_at(self.step, self.hp)
        return epsilon_greedy(self.rngs, epsilon, self.n_actions,
                              lambda: self._greedy(x).argmax(axis=-1))

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """A DQN gradient step every ``train_freq`` steps, a target copy every
        ``target_update_freq`` steps, both once ``learning_starts`` steps are done."""
        hp = self.hp
        self.step = step
        if should_train(step, hp):
            set_lr(self.q, lr_at(step, self.total_steps, hp))
            b = to_batch(replay.sample(hp.batch_size, delay=self.delay, gamma=hp.gamma,
                                       rngs=self.rngs), self.device)
            if self.target == "double":  # (K, B)
                y = double_target(self.q.net, self.q.target, b.reward, b.bootstrap, b.next_obs)
            else:
                y = max_target(self.q.target, b.reward, b.bootstrap, b.next_obs)
            loss, q_mean = fit(self.q, b.obs, b.action, y)
            self.stats.add(loss=loss, q_mean=q_mean)
        if should_copy_target(step, hp):
            copy_target(self.q)

    def metrics(self) -> list[dict[str, float]]:
        """Per seed: ε, learning rate, and mean TD loss / Q(x, a) since the last read."""
        return per_seed(len(self.seeds), {"epsilon": epsilon_at(self.step, self.hp),
                                          "lr": lr_at(self.step, self.total_steps, self.hp),
                                          **self.stats.read()})

    def state_dict(self) -> dict[str, Any]:
        return {"q": qnet_state(self.q), "rngs": [r.bit_generator.state for r in self.rngs],
                "step": self.step, "stats_last": self.stats.state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_qnet_state(self.q, state["q"])
        for rng, st in zip(self.rngs, state["rngs"], strict=True):
            rng.bit_generator.state = st
        self.step = int(state["step"])
        self.stats.load(state["stats_last"])


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> ADQNAgent:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return ADQNAgent(config, spaces, seeds, device)
