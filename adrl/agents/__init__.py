"""Agents: one module per algorithm, found by its ``--algo`` name in :data:`adrl.algos.ALGOS`.

Agents share functions (``adrl.agents.nets`` and friends), never a base class. Each agent module
exposes:

    Hyperparams                 frozen dataclass of the algorithm's hyper-parameters, with
                                defaults and validation in ``__post_init__`` (ConfigError naming
                                the field); may define ``learning_starts``.
    build(config, spaces) -> Agent

and the returned agent object provides (duck-typed, see :class:`Agent`):

    act(x, x_aux, *, explore) -> action      x: (S + Δ·A,) x_t; x_aux: (S + Δτ·A,) x^τ_t or None
    update(replay, step) -> None             called after every env step; the agent keeps
                                             its own schedule (learning starts, train frequency)
    metrics() -> dict[str, float]            latest losses etc., read at evaluation time
    state_dict() / load_state_dict(d)        everything needed to resume (nets, optimisers, RNGs)
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from adrl.replay import TrajectoryReplay


class Agent(Protocol):
    """What the trial runner calls; see the module docstring."""

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> Any: ...

    def update(self, replay: TrajectoryReplay, step: int) -> None: ...

    def metrics(self) -> dict[str, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...
