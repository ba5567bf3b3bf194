"""Trajectory replay: raw transitions stored once, delayed and auxiliary views derived on demand.

The paper's "implicit delayed belief" (Remark in Section 4.1): every state is observed
eventually, so from the stored trajectory one can build the augmented state for *any* delay.
The reference implementation stores x_t, x^τ_t, x_{t+1}, x^τ_{t+1} explicitly (≈2.1 GB at
Ant Δ=25 for 1M steps); here each row holds one raw step and views cost nothing to store.

Layout: a ring of rows, one per environment step. Row i holds s_i (float32, (S,)), a_i, r_i,
terminated_i, truncated_i (flags of the transition s_i → s_{i+1}) and ep_step_i, the step index
of s_i within its episode. The state after an episode's last transition gets an extra *end row*
(is_end, no action), so no state is stored twice.

Views follow the padding rule of :mod:`adrl.envs.delay` (state slot s_0 and zero action slots
before the episode start) and never span two episodes: the window of row t starts at
t - min(k, ep_step_t). A sampled transition looks m ≤ n steps ahead, m < n only when the episode
ends first; termination cuts the bootstrap, truncation keeps it.

Rows are addressed by *logical* index (0, 1, 2, ... since creation); the physical slot is
logical % capacity. A row is sampleable only if every row its views and n-step return read is
still in the ring and belongs to the same episode (checked through ep_step, so even an episode
cut short without an end row, e.g. by a resume, can never be bridged).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from adrl.spaces import EnvSpaces


class TransitionBatch(NamedTuple):
    """A batch of B transitions with their delayed views (numpy, float32 unless noted).

    Attributes:
        obs: (B, S + Δ·A) x_t, the delay-Δ augmented state.
        aux_obs: (B, S + Δτ·A) x^τ_t, or None if no auxiliary delay was asked for.
        action: (B, A) float32 for Box actions, (B,) int64 for Discrete actions.
        reward: (B,) n-step return Σ_{i<m} γ^i r_{t+i}.
        next_obs: (B, S + Δ·A) x_{t+m}.
        next_aux_obs: (B, S + Δτ·A) x^τ_{t+m}, or None.
        discount: (B,) γ^m, the factor of the bootstrap term.
        terminated: (B,) 1.0 where the episode terminated within the m steps (no bootstrap).
    """

    obs: np.ndarray
    aux_obs: np.ndarray | None
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    next_aux_obs: np.ndarray | None
    discount: np.ndarray
    terminated: np.ndarray


class TrajectoryReplay:
    """Ring buffer of raw steps with vectorised construction of delayed views.

    Args:
        capacity: number of rows kept (steps plus one end row per finished episode).
        spaces: the env's spaces (state and action sizes, discrete or not).
        max_delay: the largest view delay that will be asked for (views up to this never
            read overwritten rows).
    """

    def __init__(self, capacity: int, spaces: EnvSpaces, max_delay: int):
        if capacity < 2 or capacity <= max_delay:
            raise ValueError(f"capacity={capacity} must be >= 2 and > max_delay={max_delay}")
        self.capacity = int(capacity)
        self.spaces = spaces
        self.max_delay = int(max_delay)
        self.states = np.zeros((capacity, spaces.state_dim), np.float32)
        if spaces.discrete:
            self.actions = np.zeros(capacity, np.int64)
        else:
            self.actions = np.zeros((capacity, spaces.action_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, bool)
        self.truncated = np.zeros(capacity, bool)
        self.is_end = np.zeros(capacity, bool)
        self.ep_step = np.zeros(capacity, np.int32)
        self.total = 0  # logical index of the next row to write
        self._ep_t = 0  # ep_step of the next row

    # ----------------------------------------------------------------------------- writing
    def _write(self, state: np.ndarray, action: Any, reward: float, term: bool, trunc: bool,
               end: bool) -> None:
        i = self.total % self.capacity
        self.states[i] = state
        self.actions[i] = action
        self.rewards[i] = reward
        self.terminated[i] = term
        self.truncated[i] = trunc
        self.is_end[i] = end
        self.ep_step[i] = self._ep_t
        self.total += 1

    def add(self, state: np.ndarray, action: Any, reward: float, terminated: bool,
            truncated: bool, next_state: np.ndarray) -> None:
        """Store one step s_t, a_t → r_t, s_{t+1}.

        ``state`` must be the previous call's ``next_state`` within an episode; ``next_state``
        is only written when the episode ends (as its end row), so each state lives once.

        Args:
            state: (S,) encoded s_t.
            action: (A,) for Box actions, an int for Discrete ones.
            reward: r_t.
            terminated: the episode ended in a terminal state (no bootstrap).
            truncated: the episode was cut by a time limit (bootstrap from s_{t+1}).
            next_state: (S,) encoded s_{t+1}.
        """
        self._write(state, action, reward, terminated, truncated, end=False)
        self._ep_t += 1
        if terminated or truncated:
            self._write(next_state, 0, 0.0, False, False, end=True)
            self._ep_t = 0

    def cut_episode(self) -> None:
        """Forget that an episode is in progress (the next ``add`` starts a new one).

        Its rows stay; the ep_step check keeps any view from bridging into the next episode.
        """
        self._ep_t = 0

    # ----------------------------------------------------------------------------- reading
    @property
    def size(self) -> int:
        """Rows currently held."""
        return min(self.total, self.capacity)

    @property
    def oldest(self) -> int:
        """Logical index of the oldest row held."""
        return self.total - self.size

    def view(self, rows: np.ndarray, delay: int) -> np.ndarray:
        """Delay-k augmented states of the given rows.

        Args:
            rows: (B,) logical row indices; their windows must be in the ring.
            delay: k ≥ 0.

        Returns:
            (B, S + k·A) float32: concat(s_{t-k}, a_{t-k}, ..., a_{t-1}) with the padding rule.
        """
        b = len(rows)
        s_dim, a_dim = self.spaces.state_dim, self.spaces.action_dim
        phys = rows % self.capacity
        back = np.minimum(delay, self.ep_step[phys])  # (B,) steps back to the state slot
        out = np.empty((b, s_dim + delay * a_dim), np.float32)
        out[:, :s_dim] = self.states[(rows - back) % self.capacity]  # (B, S)
        if delay == 0:
            return out
        offsets = np.arange(-delay, 0)  # (k,) a_{t-k} .. a_{t-1}
        act_rows = (rows[:, None] + offsets[None, :]) % self.capacity  # (B, k)
        in_episode = offsets[None, :] >= -back[:, None]  # (B, k); False: "before the episode"
        acts = out[:, s_dim:].reshape(b, delay, a_dim)  # a view into out
        if self.spaces.discrete:
            acts.fill(0.0)
            i, j = np.nonzero(in_episode)
            acts[i, j, self.actions[act_rows[i, j]]] = 1.0  # one-hot, written in place
        else:
            np.multiply(self.actions[act_rows], in_episode[:, :, None], out=acts)
        return out

    def _lookahead(self, rows: np.ndarray, n_step: int) -> tuple[np.ndarray, np.ndarray]:
        """For candidate rows: whether each is a sampleable transition, and its length m.

        Returns:
            valid: (B,) bool. m: (B,) int in [1, n_step].
        """
        phys = rows % self.capacity
        offsets = np.arange(n_step + 1)  # (n+1,)
        seq = rows[:, None] + offsets[None, :]  # (B, n+1) logical rows t .. t+n
        seq_phys = seq % self.capacity
        first = seq_phys[:, :n_step]
        done = self.terminated[first] | self.truncated[first]  # (B, n); gather first, then OR
        any_done = done.any(axis=1)
        m = np.where(any_done, done.argmax(axis=1) + 1, n_step)  # (B,)
        needed = offsets[None, :] <= m[:, None]  # rows t .. t+m are read
        same_episode = (seq < self.total) & (
            self.ep_step[seq_phys] == self.ep_step[phys][:, None] + offsets[None, :]
        )
        window_in_ring = rows - np.minimum(self.max_delay, self.ep_step[phys]) >= self.oldest
        valid = (
            ~self.is_end[phys]
            & (rows >= self.oldest)  # callers may pass any logical rows (latest(), tests)
            & window_in_ring
            & (same_episode | ~needed).all(axis=1)
        )
        return valid, m

    def sample_rows(self, batch_size: int, n_step: int, rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Uniformly sample sampleable rows (rejection sampling, vectorised).

        Returns:
            rows: (B,) logical indices. m: (B,) look-ahead lengths.
        """
        if self.total == 0:
            raise ValueError("cannot sample from an empty replay")
        rows_out: list[np.ndarray] = []
        m_out: list[np.ndarray] = []
        have = 0
        for _ in range(100):
            # Few rows are unsampleable (end rows, the newest n, the oldest windows): a small
            # surplus of candidates almost always fills the batch in one round.
            cand = rng.integers(self.oldest, self.total, size=batch_size + batch_size // 4 + 8)
            valid, m = self._lookahead(cand, n_step)
            rows_out.append(cand[valid])
            m_out.append(m[valid])
            have += int(valid.sum())
            if have >= batch_size:
                rows = np.concatenate(rows_out)[:batch_size]
                return rows, np.concatenate(m_out)[:batch_size]
        raise ValueError("replay holds too few complete transitions to sample from")

    def batch(self, rows: np.ndarray, m: np.ndarray, *, delay: int, aux_delay: int | None,
              gamma: float) -> TransitionBatch:
        """The transitions at ``rows`` with look-ahead ``m`` (from :meth:`sample_rows`)."""
        b = len(rows)
        phys = rows % self.capacity
        n = int(m.max()) if b else 1
        offsets = np.arange(n)
        seq_phys = (rows[:, None] + offsets[None, :]) % self.capacity  # (B, n)
        mask = offsets[None, :] < m[:, None]
        discounts = gamma ** offsets.astype(np.float64)
        reward = (self.rewards[seq_phys] * mask * discounts[None, :]).sum(axis=1)
        last = (rows + m - 1) % self.capacity
        next_rows = rows + m
        terminated = self.terminated[last].astype(np.float32)
        return TransitionBatch(
            obs=self.view(rows, delay),
            aux_obs=None if aux_delay is None else self.view(rows, aux_delay),
            action=self.actions[phys],
            reward=reward.astype(np.float32),
            next_obs=self.view(next_rows, delay),
            next_aux_obs=None if aux_delay is None else self.view(next_rows, aux_delay),
            discount=(gamma ** m.astype(np.float64)).astype(np.float32) * np.ones(b, np.float32),
            terminated=terminated,
        )

    def sample(self, batch_size: int, *, delay: int, aux_delay: int | None = None,
               n_step: int = 1, gamma: float = 0.99, rng: np.random.Generator) -> TransitionBatch:
        """Sample B transitions with their delay-Δ (and auxiliary Δτ) views and n-step returns.

        Args:
            batch_size: B.
            delay: Δ of ``obs``/``next_obs`` (≤ max_delay).
            aux_delay: Δτ of ``aux_obs``/``next_aux_obs``, or None.
            n_step: n ≥ 1.
            gamma: discount γ.
            rng: the generator every draw comes from.
        """
        if delay > self.max_delay or (aux_delay is not None and aux_delay > self.max_delay):
            raise ValueError(f"view delay above max_delay={self.max_delay}")
        if not 1 <= n_step < self.capacity:
            raise ValueError(f"n_step={n_step} must be in [1, capacity={self.capacity})")
        rows, m = self.sample_rows(batch_size, n_step, rng)
        return self.batch(rows, m, delay=delay, aux_delay=aux_delay, gamma=gamma)

    def latest(self, *, delay: int, aux_delay: int | None = None, gamma: float = 0.99
               ) -> TransitionBatch | None:
        """The 1-step transitions completed by the most recent ``add`` (for online learners).

        Within an episode s_{t+1} becomes known only with the next add, so each add completes
        the previous step's transition (B = 1); the add that ends an episode also completes its
        own (B = 2); the first add of an episode completes none (None). Called after every add,
        this visits every transition exactly once, in order.
        """
        newest = self.total - 1
        if newest < self.oldest:
            return None
        start = self.total - (3 if self.is_end[newest % self.capacity] else 2)
        rows = np.arange(max(start, self.oldest), self.total - 1)
        valid, m = self._lookahead(rows, 1)
        rows, m = rows[valid], m[valid]
        if len(rows) == 0:
            return None
        return self.batch(rows, m, delay=delay, aux_delay=aux_delay, gamma=gamma)

    # ----------------------------------------------------------------------------- persistence
    def nbytes(self) -> int:
        """Bytes held by the stored arrays."""
        arrays = (self.states, self.actions, self.rewards, self.terminated, self.truncated,
                  self.is_end, self.ep_step)
        return int(sum(a.nbytes for a in arrays))

    def state_dict(self) -> dict[str, Any]:
        """Arrays and counters, enough to restore the buffer exactly (np.savez-able)."""
        return {
            "states": self.states, "actions": self.actions, "rewards": self.rewards,
            "terminated": self.terminated, "truncated": self.truncated, "is_end": self.is_end,
            "ep_step": self.ep_step, "total": np.int64(self.total), "ep_t": np.int64(self._ep_t),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (shapes must match this buffer's)."""
        for name in ("states", "actions", "rewards", "terminated", "truncated", "is_end",
                     "ep_step"):
            getattr(self, name)[...] = state[name]
        self.total = int(state["total"])
        self._ep_t = int(state["ep_t"])
