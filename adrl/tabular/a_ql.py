"""``--algo a-ql``: tabular Q-learning on the augmented state x_t (augmented Q-learning).

After every env step the table learns from the newest complete transition (x, a, r, x')
(each transition once, one step late; see :class:`~adrl.tabular.qtable.StepTracker`):

    Q(x, a) += α [r + γ(1-term) max_a' Q(x', a') − Q(x, a)]

It converges to Q*_Δ (``solver.optimal_q``) but must visit the S·|A|^Δ augmented states, the
sample inefficiency AD-QL addresses. Behaviour: ε-greedy on Q(x_t); evaluation: greedy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from adrl.config import TrialConfig
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces
from adrl.tabular.qtable import (
    Hyperparams,
    QTable,
    StepTracker,
    Transition,
    argmax_random,
    epsilon_greedy,
    learns_at,
    resolve,
)
from adrl.tabular.qtable import work_schedule as work_schedule  # the plan's counts

__all__ = ["AQLAgent", "Hyperparams", "build"]


class AQLAgent:
    """Tabular A-QL; see the module docstring.

    Args:
        hp: hyper-parameters.
        n_actions: number of discrete actions.
        delay: Δ.
        gamma: the discount in use. q_init: the initial table value in use.
        seed: seeds the agent's generator (exploration, tie-breaking).
    """

    def __init__(self, hp: Hyperparams, n_actions: int, delay: int, gamma: float,
                 q_init: float, seed: int):
        self.hp = hp
        self.n_actions = n_actions
        self.delay = delay
        self.gamma = gamma
        self.q_init = q_init
        self.q = QTable(n_actions, q_init)
        self.rng = np.random.default_rng([seed, 0xA91])
        # Evaluation breaks ties at random too (a fixed first-index choice would hand
        # toy-deterministic's rewarded action A to every unvisited state), from its own
        # stream so evaluations do not perturb training.
        self.eval_rng = np.random.default_rng([seed, 0xA91, 0xE7A1])
        self.tracker = StepTracker(delay, None, gamma)
        self.updates = 0
        self._td_sum = 0.0
        self._td_count = 0

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> int:
        if not explore:
            return argmax_random(self.q.get(x), self.eval_rng)
        greedy = argmax_random(self.q.get(x), self.rng)
        action = epsilon_greedy(greedy, self.n_actions, self.hp.epsilon, self.rng)
        self.tracker.observe(x, None, action)
        return action

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        for tr in self.tracker.collect(replay):
            if learns_at(step, self.hp):
                self.learn(tr)

    def learn(self, tr: Transition) -> None:
        """One Q-learning update from a transition (module docstring)."""
        target = tr.reward + tr.cont * float(self.q.rows.get(tr.x_next, self.q.blank).max())
        td = self.q.td_update(tr.x, tr.action, target, self.hp.lr, self.hp.lr_decay)
        self.updates += 1
        self._td_sum += abs(td)
        self._td_count += 1

    def cut_episode(self) -> None:
        """The trial cut the episode in progress: its unfinished step is not learnt (as after
        a restore)."""
        self.tracker.reset()

    def metrics(self) -> dict[str, float]:
        out = {
            "td_abs": self._td_sum / max(self._td_count, 1),
            "q_states": float(len(self.q)),
            "updates": float(self.updates),
            "epsilon": float(self.hp.epsilon),
        }
        self._td_sum = 0.0
        self._td_count = 0
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"q": self.q.state_dict(), "rng": self.rng.bit_generator.state,
                "eval_rng": self.eval_rng.bit_generator.state,
                "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.rng.bit_generator.state = state["rng"]
        self.eval_rng.bit_generator.state = state["eval_rng"]
        self.updates = int(state["updates"])
        self.tracker.reset()  # a resumed trial starts a new episode


def build(config: TrialConfig, spaces: EnvSpaces) -> AQLAgent:
    """Construct the agent for a validated trial config (a toy env)."""
    gamma, q_init = resolve(config.hparams, config.env)
    return AQLAgent(config.hparams, spaces.n_actions, config.delay, gamma, q_init, config.seed)
