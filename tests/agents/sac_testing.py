"""Helpers for the SAC-family tests: tiny configs, constant networks, a replay that replays."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from adrl.agents.sac_parts import TanhGaussianActor, TwinCritic
from adrl.config import TrialConfig
from adrl.replay import TransitionBatch

TINY = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5, "autotune": False}


def tiny_config(algo: str, *, env: str = "Pendulum-v1", delay: int = 3,
                aux_delay: int | None = None, **hp: Any) -> TrialConfig:
    """A config with 8-unit networks, batch 4, 5 warm-up steps and a fixed α = 0.2."""
    return TrialConfig(algo=algo, env=env, delay=delay, aux_delay=aux_delay, seed=0,
                       total_steps=1000, hparams={**TINY, **hp})


@torch.no_grad()
def make_constant(critic: TwinCritic, q1: float, q2: float) -> None:
    """Make Q_1 ≡ q1 and Q_2 ≡ q2 (all weights zero, output biases set)."""
    for p in critic.parameters():
        p.zero_()
    critic.q1[-1].bias.fill_(q1)
    critic.q2[-1].bias.fill_(q2)


def fix_sample(actor: TanhGaussianActor, action: float, log_prob: float) -> list[int]:
    """Make ``actor.sample`` return constant (action, log π) but keep the graph to its weights.

    Returns a list that collects the width of every input the actor samples on.
    """
    real = actor.sample
    widths: list[int] = []

    def sample(x: torch.Tensor, generator: torch.Generator | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        widths.append(x.shape[-1])
        a, lp = real(x, generator)
        return action + 0.0 * a, log_prob + 0.0 * lp

    actor.sample = sample  # type: ignore[method-assign]
    return widths


def hand_batch(state_dim: int, action_dim: int, delay: int, aux_delay: int | None
               ) -> TransitionBatch:
    """Two transitions: r = (1, 2), γ^m = (0.9, 0.81), the second one terminated."""
    def views(k: int | None) -> np.ndarray | None:
        if k is None:
            return None
        return np.full((2, state_dim + k * action_dim), 0.5, np.float32)

    return TransitionBatch(
        obs=views(delay), aux_obs=views(aux_delay), action=np.zeros((2, action_dim), np.float32),
        reward=np.array([1.0, 2.0], np.float32), next_obs=views(delay),
        next_aux_obs=views(aux_delay), discount=np.array([0.9, 0.81], np.float32),
        terminated=np.array([0.0, 1.0], np.float32),
    )


class FakeReplay:
    """Returns one fixed batch and records what each ``sample`` call asked for."""

    def __init__(self, batch: TransitionBatch):
        self.batch = batch
        self.calls: list[dict[str, Any]] = []

    def sample(self, batch_size: int, **kwargs: Any) -> TransitionBatch:
        self.calls.append(kwargs)
        return self.batch


def widths_seen(module: torch.nn.Module) -> list[int]:
    """Record the input width of every forward call of ``module`` (a forward pre-hook)."""
    seen: list[int] = []
    module.register_forward_pre_hook(lambda _m, args: seen.append(args[0].shape[-1]))
    return seen
