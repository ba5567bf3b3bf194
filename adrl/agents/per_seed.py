"""Per-seed agents side by side, behind the block interface (for learners that do not batch).

The tabular learners keep one dictionary per seed and learn online from the step just taken;
stacking buys them nothing. :class:`PerSeed` gives a block of them the interface the trial
loop calls (K observations in, K actions out), each seed reading its own ring of the block's
replay (:meth:`~adrl.replay.TrajectoryReplay.seed`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from adrl.replay import TrajectoryReplay


class PerSeed:
    """K single-seed agents (each with ``act(x, x_aux, explore)`` on one observation).

    Args:
        agents: one per seed, in block order.
    """

    def __init__(self, agents: Sequence[Any]):
        self.agents = list(agents)

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """x: (K, D), x_aux: (K, Dτ) or None (a NaN row: not arrived) → (K,) or (K, A).

        A seed marked False in ``active`` (evaluation) is not asked at all: it draws nothing
        and its action is a zero of the others' kind."""
        if len(self.agents) == 1 and (active is None or active[0]):  # a lone seed: no stack
            aux = None if x_aux is None or np.isnan(x_aux[0, 0]) else x_aux[0]
            return np.asarray(self.agents[0].act(x[0], aux, explore=explore))[None]
        if active is None:
            out = []
            for k, agent in enumerate(self.agents):
                aux = None if x_aux is None or np.isnan(x_aux[k, 0]) else x_aux[k]
                out.append(agent.act(x[k], aux, explore=explore))
            return np.stack([np.asarray(a) for a in out])
        acted: list[np.ndarray | None] = []
        for k, agent in enumerate(self.agents):
            if not active[k]:
                acted.append(None)
                continue
            aux = None if x_aux is None or np.isnan(x_aux[k, 0]) else x_aux[k]
            acted.append(np.asarray(agent.act(x[k], aux, explore=explore)))
        shown = next((a for a in acted if a is not None), np.zeros((), np.int64))
        return np.stack([shown * 0 if a is None else a for a in acted])

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        for k, agent in enumerate(self.agents):
            agent.update(replay.seed(k), step)

    def cut_episodes(self) -> None:
        """The trial cut every seed's episode (its cut grid): each learner forgets the step it
        had not completed, as a restored one does."""
        for agent in self.agents:
            agent.cut_episode()

    def metrics(self) -> list[dict[str, float]]:
        return [agent.metrics() for agent in self.agents]

    def state_dict(self) -> dict[str, Any]:
        return {"seeds": [agent.state_dict() for agent in self.agents]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for agent, st in zip(self.agents, state["seeds"], strict=True):
            agent.load_state_dict(st)
