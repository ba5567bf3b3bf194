"""``--algo ad-ql``: tabular auxiliary-delayed Q-learning (the paper's AD-VI, learned online).

Two tables: Q^τ on the auxiliary view x^τ_t (delay Δτ) and Q on the delayed state x_t (Δ).
After every env step both learn from the newest complete transition
(x, x^τ, a, r, x', x^τ') (each transition once, one step late; keys from the views the agent
acted on, see :class:`~adrl.tabular.qtable.StepTracker`):

    Q^τ(x^τ, a) += α [r + γ(1-term) max_a' Q^τ(x^τ', a') − Q^τ(x^τ, a)]          Q-learning
    Q(x, a)     += α [r + γ(1-term) Q^τ(x^τ', argmax_a' Q(x', a')) − Q(x, a)]    AD-VI target

Q's target evaluates the Δ-policy's next action with the auxiliary table, so Q estimates the
fixed point of the AD-VI operator (``solver.ad_policy(kind="operator")``). Unlike AD-DQN, which
updates one of the two at random, both are updated every step: a table row costs nothing.

Behaviour (``behavior="paper"``, training only): ε-greedy around the paper's rule: take the
greedy actions of Q(x_t) and Q^τ(x^τ_t) and keep the one Q^τ values lower (the Δ-policy's action
on ties). Q^τ never values its own greedy action lower, so the rule always returns the
Δ-policy's greedy action: "paper" and "delayed" (act on Q(x_t) alone) behave the same here, as
they do for AD-DQN's argmin. Evaluation acts greedily on Q(x_t) (``explore=False``); x^τ is not
available to a truly delayed agent.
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

__all__ = ["ADQLAgent", "Hyperparams", "build"]


class ADQLAgent:
    """Tabular AD-QL; see the module docstring.

    Args:
        hp: hyper-parameters.
        n_actions: number of discrete actions.
        delay: Δ. aux_delay: Δτ < Δ.
        gamma: the discount in use (resolved from the toy if ``hp.gamma`` is None).
        q_init: the initial table value in use (resolved likewise).
        behavior: "paper" or "delayed".
        seed: seeds the agent's generator (exploration, tie-breaking).
    """

    def __init__(self, hp: Hyperparams, n_actions: int, delay: int, aux_delay: int,
                 gamma: float, q_init: float, behavior: str, seed: int):
        self.hp = hp
        self.n_actions = n_actions
        self.delay = delay
        self.aux_delay = aux_delay
        self.gamma = gamma
        self.q_init = q_init
        self.behavior = behavior
        self.q = QTable(n_actions, q_init)
        self.q_aux = QTable(n_actions, q_init)
        self.rng = np.random.default_rng([seed, 0xAD91])
        # Evaluation breaks ties at random too (a fixed first-index choice would hand
        # toy-deterministic's rewarded action A to every unvisited state), from its own
        # stream so evaluations do not perturb training.
        self.eval_rng = np.random.default_rng([seed, 0xAD91, 0xE7A1])
        self.tracker = StepTracker(delay, aux_delay, gamma)
        self.updates = 0
        self._td_sum = 0.0
        self._td_aux_sum = 0.0
        self._td_count = 0

    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool) -> int:
        if not explore:
            return argmax_random(self.q.get(x), self.eval_rng)
        a_delayed = argmax_random(self.q.get(x), self.rng)
        action = a_delayed
        if self.behavior == "paper" and x_aux is not None:
            q_aux = self.q_aux.get(x_aux)
            a_aux = argmax_random(q_aux, self.rng)
            if q_aux[a_aux] < q_aux[a_delayed]:  # keep the one Q^τ values lower
                action = a_aux
        action = epsilon_greedy(action, self.n_actions, self.hp.epsilon, self.rng)
        self.tracker.observe(x, x_aux, action)
        return action

    def update(self, replay: TrajectoryReplay, step: int) -> None:
        for tr in self.tracker.collect(replay):
            if learns_at(step, self.hp):
                self.learn(tr)

    def learn(self, tr: Transition) -> None:
        """One AD-QL update of both tables from a transition (module docstring)."""
        assert tr.x_aux is not None and tr.x_aux_next is not None
        a = tr.action
        q_aux_next = self.q_aux.rows.get(tr.x_aux_next, self.q_aux.blank)
        # Δ-table: the Δ-policy picks a', the auxiliary table values it (read before Q^τ moves).
        a_next = int(np.argmax(self.q.rows.get(tr.x_next, self.q.blank)))
        target = tr.reward + tr.cont * float(q_aux_next[a_next])
        target_aux = tr.reward + tr.cont * float(q_aux_next.max())
        hp = self.hp
        td = self.q.td_update(tr.x, a, target, hp.lr, hp.lr_decay)
        td_aux = self.q_aux.td_update(tr.x_aux, a, target_aux, hp.lr, hp.lr_decay)
        self.updates += 1
        self._td_sum += abs(td)
        self._td_aux_sum += abs(td_aux)
        self._td_count += 1

    def cut_episode(self) -> None:
        """The trial cut the episode in progress: its unfinished step is not learnt (as after
        a restore)."""
        self.tracker.reset()

    def metrics(self) -> dict[str, float]:
        n = max(self._td_count, 1)
        out = {
            "td_abs": self._td_sum / n,
            "td_abs_aux": self._td_aux_sum / n,
            "q_states": float(len(self.q)),
            "q_aux_states": float(len(self.q_aux)),
            "updates": float(self.updates),
            "epsilon": float(self.hp.epsilon),
        }
        self._td_sum = self._td_aux_sum = 0.0
        self._td_count = 0
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"q": self.q.state_dict(), "q_aux": self.q_aux.state_dict(),
                "rng": self.rng.bit_generator.state,
                "eval_rng": self.eval_rng.bit_generator.state, "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.q_aux.load_state_dict(state["q_aux"])
        self.rng.bit_generator.state = state["rng"]
        self.eval_rng.bit_generator.state = state["eval_rng"]
        self.updates = int(state["updates"])
        self.tracker.reset()  # a resumed trial starts a new episode


def build(config: TrialConfig, spaces: EnvSpaces) -> ADQLAgent:
    """Construct the agent for a validated trial config (a toy env, 0 ≤ Δτ < Δ)."""
    assert config.aux_delay is not None and config.behavior is not None  # TrialConfig resolved
    gamma, q_init = resolve(config.hparams, config.env)
    return ADQLAgent(config.hparams, spaces.n_actions, config.delay, config.aux_delay, gamma,
                     q_init, config.behavior, config.seed)
