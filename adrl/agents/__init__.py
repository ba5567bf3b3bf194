"""Agents: one module per algorithm, found by its ``--algo`` name in :data:`adrl.algos.ALGOS`.

Agents share functions (``adrl.agents.nets`` and friends), never a base class. An agent is a
*block* of K seeds (K = 1 for a single trial): the trial steps K envs in lockstep and the agent
acts, learns and reports for all K at once. Torch agents stack their K networks on a leading
seed axis (``nets.StackedLinear``), so the update math reads as for one seed with a leading K
axis on every tensor. Each agent module exposes:

    Hyperparams                 frozen dataclass of the algorithm's hyper-parameters, with
                                defaults and validation in ``__post_init__`` (ConfigError naming
                                the field); may define ``learning_starts``.
    build(config, spaces, seeds=None, device=None) -> Agent
                                for a ``batched`` algorithm (``adrl.algos.AlgoSpec``): one
                                agent for the block; the others (the tabular learners) have
                                ``build(config, spaces)``, built once per seed and run side by
                                side by :class:`adrl.agents.per_seed.PerSeed`

and the returned agent object provides (duck-typed, see :class:`Agent`):

    act(x, x_aux, *, explore, active=None) -> actions
                                             x: (K, S + Δ·A) x_t; x_aux: (K, S + Δτ·A) x^τ_t or
                                             None (a NaN row: that seed's x^τ_t has not
                                             arrived); for a ``true_state`` algorithm
                                             (adrl.algos) x_aux is s_t, (K, S), while
                                             training and None at evaluation; returns (K,)
                                             ints or (K, A) floats.
                                             active: (K,) bool or None (all), read at
                                             evaluation (``explore=False``; training steps
                                             every seed): a seed marked False draws nothing
                                             from any of its generators and its action is
                                             unspecified (the caller ignores it). The trial
                                             passes it while a seed's evaluation episode has
                                             ended and its block mates' have not, so every
                                             seed draws exactly what it would draw alone.
    update(replay, step) -> None             called after every env step; the agent keeps
                                             its own schedule (learning starts, train frequency)
    metrics() -> list[dict[str, float]]      per seed: latest losses etc., read at evaluation
    state_dict() / load_state_dict(d)        everything needed to resume the block (nets,
                                             optimisers, every seed's random streams)
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from adrl.replay import TrajectoryReplay


class Agent(Protocol):
    """What the trial runner calls; see the module docstring."""

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray: ...

    def update(self, replay: TrajectoryReplay, step: int) -> None: ...

    def metrics(self) -> list[dict[str, float]]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...
