"""Shared pieces of the tabular learners: a Q table keyed by augmented states, ε-greedy, config.

Tables are keyed by the bytes of the float32 view the env produces (one-hot state slot and
action slots, zeros for padding), so any delay's view is a key and no index bookkeeping is
needed. Unvisited entries read as ``q_init``; only updates insert rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from adrl.errors import ConfigError, int_at_least
from adrl.replay import TrajectoryReplay
from adrl.work import Work, split_warmup


@dataclass(frozen=True)
class Hyperparams:
    """Hyper-parameters of tabular A-QL and AD-QL.

    Attributes:
        lr: step size of an entry's first update (the paper's toys: 0.2, constant; see
            ``lr_decay`` and docs/tabular.md for why the defaults differ).
        lr_decay: c ≥ 0: the n-th update of an entry (x, a) uses lr / (1 + c·(n−1)). 0 keeps
            α constant (the paper), so the tables hover around the fixed point with noise of
            order √α; c > 0 is a harmonic (Robbins–Monro) schedule, and lr=1, c=1−γ is the
            "rescaled linear" step size known to suit Q-learning with γ near 1. Defaults
            lr=1, c=0.05 (= 1−γ of the toys): measured on toy-tradeoff Δ=5, AD-QL(3) reaches
            the fixed point's ranking in ~100k steps, while the paper's constant 0.2 is still
            far from it after 200k. ``--set lr=0.2 --set lr_decay=0`` gives the paper's.
        epsilon: probability of a uniform random action while training (0.1).
        gamma: discount; None takes the toy's own (``toy.gamma``: 1.0 deterministic, 0.95
            stochastic and trade-off).
        q_init: value of unvisited table entries; None: the toy's optimistic bound
            (``toy.max_return(gamma)``: 1/(1-γ) for the stochastic and trade-off toys, 1 for
            the deterministic one). Optimism makes the greedy policy try every action of a
            state; from 0 it sticks with the first one that paid (measured in docs/tabular.md).
        learning_starts: env steps before the first update (0: learn from the first step).
        buffer_size: replay rows kept; the learners read only the newest transition, so this
            only needs to hold one delay window.
    """

    lr: float = 1.0
    lr_decay: float = 0.05
    epsilon: float = 0.1
    gamma: float | None = None
    q_init: float | None = None
    learning_starts: int = 0
    buffer_size: int = 1024

    def __post_init__(self) -> None:
        if isinstance(self.gamma, str):  # `--set gamma=0.9` arrives as text (default is None)
            try:
                object.__setattr__(self, "gamma", float(self.gamma))
            except ValueError as err:
                raise ConfigError(f"gamma={self.gamma!r} must be a number in [0, 1]") from err
        if not _is_number(self.lr) or not 0.0 < self.lr <= 1.0:
            raise ConfigError(f"lr={self.lr!r} must be in (0, 1]")
        if not _is_number(self.lr_decay) or not 0.0 <= self.lr_decay <= 1.0:
            raise ConfigError(f"lr_decay={self.lr_decay!r} must be in [0, 1]")
        if not _is_number(self.epsilon) or not 0.0 <= self.epsilon <= 1.0:
            raise ConfigError(f"epsilon={self.epsilon!r} must be in [0, 1]")
        if self.gamma is not None and (not _is_number(self.gamma) or not 0.0 <= self.gamma <= 1.0):
            raise ConfigError(f"gamma={self.gamma!r} must be in [0, 1] or None (the toy's)")
        if isinstance(self.q_init, str):  # `--set q_init=...` arrives as text (default None)
            try:
                object.__setattr__(self, "q_init", float(self.q_init))
            except ValueError as err:
                raise ConfigError(f"q_init={self.q_init!r} must be a finite number") from err
        if self.q_init is not None and (not _is_number(self.q_init)
                                        or not math.isfinite(self.q_init)):
            raise ConfigError(f"q_init={self.q_init!r} must be a finite number or None")
        int_at_least("learning_starts", self.learning_starts, 0)
        int_at_least("buffer_size", self.buffer_size, 64)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def resolve(hp: Hyperparams, env_id: str) -> tuple[float, float]:
    """The discount and initial table value a learner uses: ``hp``'s or the toy's own."""
    from adrl.tabular.toys import make_toy

    toy = make_toy(env_id)
    gamma = toy.gamma if hp.gamma is None else float(hp.gamma)
    q_init = toy.max_return(gamma) if hp.q_init is None else float(hp.q_init)
    return gamma, q_init


def learns_at(step: int, hp: Hyperparams) -> bool:
    """Whether env step ``step`` (1-based) learns from the transitions it completes: after
    the first ``learning_starts`` steps."""
    return step > hp.learning_starts


def work_schedule(hp: Hyperparams, total_steps: int, steps: int) -> Work:
    """The plan's unit counts (:mod:`adrl.work`) over env steps 1 … ``steps``: the
    ``learning_starts`` steps :func:`learns_at` skips, then learning steps."""
    return split_warmup(hp.learning_starts, steps)


class QTable:
    """Q(x, ·) rows keyed by ``x.tobytes()``, with per-entry update counts.

    Args:
        n_actions: row length.
        q_init: value of rows never updated.
    """

    def __init__(self, n_actions: int, q_init: float = 0.0):
        self.n_actions = n_actions
        self.q_init = float(q_init)
        self.rows: dict[bytes, np.ndarray] = {}
        self.counts: dict[bytes, np.ndarray] = {}
        self.blank = np.full(n_actions, self.q_init)
        self.blank.setflags(write=False)

    def __len__(self) -> int:
        return len(self.rows)

    def get(self, x: np.ndarray) -> np.ndarray:
        """Q(x, ·), (n,) float64 (read-only blank row if x was never updated)."""
        return self.rows.get(x.tobytes(), self.blank)

    def td_update(self, key: bytes, action: int, target: float, lr: float, lr_decay: float
                  ) -> float:
        """Q(x, a) += α_n (target − Q(x, a)), α_n = lr / (1 + lr_decay·(n−1)); returns the TD error.

        n counts this entry's updates, this one included.
        """
        row = self.rows.get(key)
        if row is None:
            row = self.rows[key] = np.full(self.n_actions, self.q_init)
            self.counts[key] = np.zeros(self.n_actions, np.int64)
        count = self.counts[key]
        count[action] += 1
        step = lr / (1.0 + lr_decay * float(count[action] - 1))
        td = target - float(row[action])
        row[action] += step * td
        return td

    def state_dict(self) -> dict[str, Any]:
        return {"rows": {k: v.copy() for k, v in self.rows.items()},
                "counts": {k: v.copy() for k, v in self.counts.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rows = {k: np.array(v, np.float64) for k, v in state["rows"].items()}
        self.counts = {k: np.array(v, np.int64) for k, v in state["counts"].items()}


def argmax_random(q: np.ndarray, rng: np.random.Generator) -> int:
    """An argmax of q, ties broken uniformly (fresh tables are all ties).

    On Python floats: q has a handful of actions and this runs twice per env step, where
    numpy's per-call overhead was a quarter of a tabular seed's time. The tie draw is the
    same ``rng.choice`` over the same indices, so every draw is as before.
    """
    values = q.tolist()
    top = max(values)
    if top != top:  # NaN (a diverged table): numpy's rule, whatever it makes of it
        best = np.flatnonzero(q == q.max())
        return int(best[0]) if len(best) == 1 else int(rng.choice(best))
    if values.count(top) == 1:
        return values.index(top)
    return int(rng.choice([i for i, v in enumerate(values) if v == top]))


def epsilon_greedy(greedy_action: int, n_actions: int, epsilon: float,
                   rng: np.random.Generator) -> int:
    """``greedy_action`` with probability 1-ε, else a uniform action."""
    if rng.random() < epsilon:
        return int(rng.integers(n_actions))
    return greedy_action


@dataclass(frozen=True)
class Transition:
    """One training transition as table keys (bytes of the env's float32 views).

    Attributes:
        x, x_aux: keys of x_t and x^τ_t (x_aux None without an auxiliary delay).
        action: a_t. reward: r_t.
        cont: γ(1 − terminated): the factor of the bootstrap term (truncation bootstraps).
        x_next, x_aux_next: keys of x_{t+1} and x^τ_{t+1}.
    """

    x: bytes
    x_aux: bytes | None
    action: int
    reward: float
    cont: float
    x_next: bytes
    x_aux_next: bytes | None


class StepTracker:
    """Completes each training step into a :class:`Transition` without rebuilding views.

    The learners see x_t (and x^τ_t) in ``act(..., explore=True)`` and the step's reward and
    flags in the replay's newest row; x_{t+1} arrives with the next ``act``, or, when the
    episode ended, is read once from the replay's end row. So every transition is emitted
    exactly once, one step late within an episode, the episode's last one at once. This is
    ~20× cheaper per step than rebuilding the views from the replay, and uses the very
    arrays the agent acted on as keys. A step the agent did not act on in training (no
    ``observe`` before ``collect``) is skipped, as is the one before it.

    Args:
        delay: Δ. aux_delay: Δτ or None. gamma: discount.
    """

    def __init__(self, delay: int, aux_delay: int | None, gamma: float):
        self.delay = delay
        self.aux_delay = aux_delay
        self.gamma = gamma
        self._seen: tuple[bytes, bytes | None, int] | None = None  # keys of x_t, x^τ_t; a_t
        self._pending: tuple[bytes, bytes | None, int, float, float] | None = None

    def observe(self, x: np.ndarray, x_aux: np.ndarray | None, action: int) -> None:
        """Record the training step's views and action (called from ``act``)."""
        self._seen = (x.tobytes(), None if x_aux is None else x_aux.tobytes(), action)

    def reset(self) -> None:
        """Forget the episode in progress (e.g. after loading a checkpoint)."""
        self._seen = None
        self._pending = None

    def collect(self, replay: TrajectoryReplay) -> list[Transition]:
        """The transitions completed by the step just added to ``replay`` (0, 1 or 2)."""
        seen, self._seen = self._seen, None
        pending, self._pending = self._pending, None
        total = int(replay.total[0])  # a K = 1 replay: this seed's ring
        last = (total - 1) % replay.capacity
        ended = bool(replay.is_end[0, last])
        row = (total - 2) % replay.capacity if ended else last
        if seen is None or int(replay.actions[0, row]) != seen[2]:
            return []  # not a step we acted on: resynchronise at the next one
        x, x_aux, action = seen
        out = [] if pending is None else [Transition(*pending, x, x_aux)]
        reward = float(replay.rewards[0, row])
        cont = 0.0 if replay.terminated[0, row] else self.gamma
        if not ended:
            self._pending = (x, x_aux, action, reward, cont)
            return out
        end = np.array([[total - 1]])
        x_next = replay.view(end, self.delay)[0, 0].tobytes()
        x_aux_next = (None if self.aux_delay is None
                      else replay.view(end, self.aux_delay)[0, 0].tobytes())
        out.append(Transition(x, x_aux, action, reward, cont, x_next, x_aux_next))
        return out
