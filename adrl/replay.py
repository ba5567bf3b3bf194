"""Trajectory replay: raw transitions stored once, delayed and auxiliary views derived on demand.

The paper's "implicit delayed belief" (Remark in Section 4.1): every state is observed
eventually, so from the stored trajectory one can build the augmented state for *any* delay.
The reference implementation stores x_t, x^τ_t, x_{t+1}, x^τ_{t+1} explicitly (≈2.1 GB at
Ant Δ=25 for 1M steps); here each row holds one raw step and views cost nothing to store.

Layout: one ring of rows per seed of a block (a leading seed axis K; a block's seeds step in
lockstep), one row per environment step. Row i holds s_i (float32, (S,)), a_i, r_i,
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

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from adrl.spaces import EnvSpaces


class TransitionBatch(NamedTuple):
    """A batch of transitions with their delayed views (numpy, float32 unless noted).

    Every field has the leading axes (K, B): K seeds of a block, B transitions each.

    Attributes:
        obs: (K, B, S + Δ·A) x_t, the delay-Δ augmented state.
        aux_obs: (K, B, S + Δτ·A) x^τ_t, or None if no auxiliary delay was asked for.
        action: (K, B, A) float32 for Box actions, (K, B) int64 for Discrete actions.
        reward: (K, B) n-step return Σ_{i<m} γ^i r_{t+i}.
        next_obs: (K, B, S + Δ·A) x_{t+m}.
        next_aux_obs: (K, B, S + Δτ·A) x^τ_{t+m}, or None.
        discount: (K, B) γ^m, the factor of the bootstrap term.
        terminated: (K, B) 1.0 where the episode terminated within the m steps (no bootstrap).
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
    """Ring buffers of raw steps, one per seed of a block, with vectorised delayed views.

    A block of K seeds steps K environments in lockstep, so every array has a leading seed
    axis: row i of seed k lives at ``[k, i % capacity]``. Seeds count their rows separately
    (an episode's end row shifts that seed's ring), so ``total`` and the episode clocks are
    (K,) arrays. A single-seed trial is the block K = 1.

    Args:
        capacity: rows kept per seed (steps plus one end row per finished episode).
        spaces: the env's spaces (state and action sizes, discrete or not).
        max_delay: the largest view delay that will be asked for (views up to this never
            read overwritten rows).
        n_seeds: K, the seeds of the block.
    """

    def __init__(self, capacity: int, spaces: EnvSpaces, max_delay: int, n_seeds: int = 1):
        if capacity < 2 or capacity <= max_delay:
            raise ValueError(f"capacity={capacity} must be >= 2 and > max_delay={max_delay}")
        if n_seeds < 1:
            raise ValueError(f"n_seeds={n_seeds} must be >= 1")
        k = int(n_seeds)
        self.capacity = int(capacity)
        self.spaces = spaces
        self.max_delay = int(max_delay)
        self.n_seeds = k
        self.states = np.zeros((k, capacity, spaces.state_dim), np.float32)
        if spaces.discrete:
            self.actions = np.zeros((k, capacity), np.int64)
        else:
            self.actions = np.zeros((k, capacity, spaces.action_dim), np.float32)
        self.rewards = np.zeros((k, capacity), np.float32)
        self.terminated = np.zeros((k, capacity), bool)
        self.truncated = np.zeros((k, capacity), bool)
        self.is_end = np.zeros((k, capacity), bool)
        self.ep_step = np.zeros((k, capacity), np.int32)
        # Counters are arrays mutated in place only: seed(k) hands out views of them.
        self.total = np.zeros(k, np.int64)  # (K,) logical index of each seed's next row
        self._ep_t = np.zeros(k, np.int64)  # (K,) ep_step of each seed's next row
        self._kk = np.arange(k)[:, None]  # (K, 1) seed index for fancy indexing
        # Seed-major flat views of the rings (row i of seed k at k·capacity + i % capacity):
        # one 1-D index per array makes the per-step add cheap.
        self._base = np.arange(k, dtype=np.int64) * capacity
        self._flat = {name: getattr(self, name).reshape(k * capacity,
                                                        *getattr(self, name).shape[2:])
                      for name in _ARRAYS}
        self._one_hot = np.eye(max(spaces.action_dim, 1), dtype=np.float32)

    def seed(self, k: int) -> TrajectoryReplay:
        """Seed k's ring as a K = 1 replay sharing this block's memory (for per-seed
        learners such as the tabular ones): it sees every row the block adds.

        Made once per seed and kept: a per-seed learner asks for it at every step, and the
        arrays it views are only ever written in place (:meth:`load_state_dict` included).
        """
        views = self.__dict__.setdefault("_seed_views", {})
        if k not in views:
            views[k] = self._seed_view(k)
        return views[k]

    def _seed_view(self, k: int) -> TrajectoryReplay:
        view = object.__new__(TrajectoryReplay)
        view.capacity, view.spaces, view.max_delay, view.n_seeds = (
            self.capacity, self.spaces, self.max_delay, 1)
        for name in _ARRAYS:
            setattr(view, name, getattr(self, name)[k:k + 1])
        view.total = self.total[k:k + 1]
        view._ep_t = self._ep_t[k:k + 1]
        view._kk = np.zeros((1, 1), np.int64)
        view._base = np.zeros(1, np.int64)
        view._flat = {name: getattr(view, name).reshape(self.capacity,
                                                        *getattr(view, name).shape[2:])
                      for name in _ARRAYS}
        view._one_hot = self._one_hot
        return view

    # ----------------------------------------------------------------------------- writing
    def add(self, state: np.ndarray, action: np.ndarray, reward: np.ndarray,
            terminated: np.ndarray, truncated: np.ndarray, next_state: np.ndarray) -> None:
        """Store one step s_t, a_t → r_t, s_{t+1} of every seed.

        ``state`` must be the previous call's ``next_state`` within an episode; ``next_state``
        is only written where the episode ends (as that seed's end row), so each state lives
        once.

        Args:
            state: (K, S) encoded s_t.
            action: (K, A) for Box actions, (K,) ints for Discrete ones.
            reward: (K,) r_t.
            terminated: (K,) the episode ended in a terminal state (no bootstrap).
            truncated: (K,) the episode was cut by a time limit (bootstrap from s_{t+1}).
            next_state: (K, S) encoded s_{t+1}.
        """
        if np.shape(state) != (self.n_seeds, self.spaces.state_dim) or np.shape(reward) != (
                self.n_seeds,):
            raise ValueError(f"add takes one row per seed: state {np.shape(state)} and reward "
                             f"{np.shape(reward)} for {self.n_seeds} seeds")
        if self.n_seeds == 1:  # a lone seed: scalar writes, several times cheaper at K = 1
            self.add_one(state[0], action[0], reward[0], terminated[0], truncated[0],
                         next_state[0])
            return
        flat = self._flat
        i = self._base + self.total % self.capacity  # (K,) flat slots of the new rows
        _put(flat, i, state, action, reward, terminated, truncated, False, self._ep_t)
        self.total += 1
        self._ep_t += 1
        ended = np.flatnonzero(np.asarray(terminated) | np.asarray(truncated))
        if ended.size:
            j = self._base[ended] + self.total[ended] % self.capacity
            _put(flat, j, np.asarray(next_state)[ended], 0, 0.0, False, False, True,
                 self._ep_t[ended])
            self.total[ended] += 1
            self._ep_t[ended] = 0

    def add_one(self, state: np.ndarray, action: Any, reward: float, terminated: bool,
                truncated: bool, next_state: np.ndarray) -> None:
        """:meth:`add` of a one-seed replay (a lone trial, or a block's :meth:`seed` view)
        with unbatched arguments: the same rows, written through scalar indices.

        Args:
            state: (S,) encoded s_t.
            action: (A,) for Box actions, an int for Discrete ones.
            reward: r_t.
            terminated: the episode ended in a terminal state.
            truncated: the episode was cut by a time limit.
            next_state: (S,) encoded s_{t+1} (written only where the episode ends).
        """
        flat, total, ep_t, cap = self._flat, self.total, self._ep_t, self.capacity
        # Scalar reads and writes of the (1,) counters (in place: a seed view's counters are
        # the block's); a ufunc on them would cost more than the rest of the step.
        n, t = int(total[0]), int(ep_t[0])
        i = n % cap
        _put(flat, i, state, action, reward, terminated, truncated, False, t)
        if terminated or truncated:
            j = (n + 1) % cap
            _put(flat, j, next_state, 0, 0.0, False, False, True, t + 1)
            total[0], ep_t[0] = n + 2, 0
        else:
            total[0], ep_t[0] = n + 1, t + 1

    @property
    def in_episode(self) -> np.ndarray:
        """(K,) bool: whether each seed's episode in progress has a row yet (False right after
        an episode ended or was cut)."""
        return self._ep_t > 0

    def cut_episode(self) -> None:
        """Forget that episodes are in progress (the next ``add`` starts new ones).

        Their rows stay; the ep_step check keeps any view from bridging into the next episode.
        """
        self._ep_t[...] = 0

    # ----------------------------------------------------------------------------- reading
    @property
    def size(self) -> np.ndarray:
        """(K,) rows currently held per seed."""
        return np.minimum(self.total, self.capacity)

    @property
    def oldest(self) -> np.ndarray:
        """(K,) logical index of each seed's oldest row held."""
        return self.total - self.size

    def view(self, rows: np.ndarray, delay: int) -> np.ndarray:
        """Delay-k augmented states of the given rows.

        Args:
            rows: (K, B) logical row indices per seed; their windows must be in the ring.
            delay: k ≥ 0.

        Returns:
            (K, B, S + k·A) float32: concat(s_{t-k}, a_{t-k}, ..., a_{t-1}) with the padding
            rule.
        """
        n_seeds, b = rows.shape
        kk = self._kk
        s_dim, a_dim = self.spaces.state_dim, self.spaces.action_dim
        phys = rows % self.capacity
        back = np.minimum(delay, self.ep_step[kk, phys])  # (K, B) steps back to the state slot
        out = np.empty((n_seeds, b, s_dim + delay * a_dim), np.float32)
        out[..., :s_dim] = self.states[kk, (rows - back) % self.capacity]  # (K, B, S)
        if delay == 0:
            return out
        offsets = np.arange(-delay, 0)  # (k,) a_{t-k} .. a_{t-1}
        act_rows = (rows[..., None] + offsets) % self.capacity  # (K, B, k)
        in_episode = offsets >= -back[..., None]  # (K, B, k); False: "before the episode"
        acts = out[..., s_dim:].reshape(n_seeds, b, delay, a_dim)  # a view into out
        if self.spaces.discrete and self.spaces.action_encoding == "index":
            # One slot per action holding its index (as ObservationDelay's "index" encoding);
            # zero before the episode, like action 0.
            np.multiply(self.actions[kk[..., None], act_rows][..., None],
                        in_episode[..., None], out=acts)
        elif self.spaces.discrete:
            # One-hot rows gathered from a small identity table, zeroed before the episode.
            np.multiply(self._one_hot[self.actions[kk[..., None], act_rows]],
                        in_episode[..., None], out=acts)
        else:
            np.multiply(self.actions[kk[..., None], act_rows], in_episode[..., None], out=acts)
        return out

    def past_rewards(self, rows: np.ndarray, k: int) -> np.ndarray:
        """The k rewards before each row, r_{t-k}, ..., r_{t-1}, zero before the episode start
        (the delayed reward stream of :mod:`adrl.agents.dcac`, padded as the views are).

        Args:
            rows: (K, B) logical row indices per seed; rows t - min(k, ep_step_t) .. t - 1 must
                be in the ring (an end row's are: they are its episode's last steps).
            k: how many rewards, ≥ 0.

        Returns:
            (K, B, k) float32, entry i holding r_{t-k+i} (0.0 where t - k + i is before the
            episode's first step).
        """
        kk = self._kk
        ep = self.ep_step[kk, rows % self.capacity]  # (K, B)
        offsets = np.arange(-k, 0)  # (k,)
        past = self.rewards[kk[..., None], (rows[..., None] + offsets) % self.capacity]
        return (past * (offsets >= -ep[..., None])).astype(np.float32)

    def _lookahead(self, rows: np.ndarray, n_step: int) -> tuple[np.ndarray, np.ndarray]:
        """For candidate rows (K, B): whether each is a sampleable transition, and its length m.

        Returns:
            valid: (K, B) bool. m: (K, B) int in [1, n_step].
        """
        kk = self._kk
        phys = rows % self.capacity
        offsets = np.arange(n_step + 1)  # (n+1,)
        seq = rows[..., None] + offsets  # (K, B, n+1) logical rows t .. t+n
        seq_phys = seq % self.capacity
        first = seq_phys[..., :n_step]
        kk3 = kk[..., None]
        done = self.terminated[kk3, first] | self.truncated[kk3, first]  # (K, B, n)
        any_done = done.any(axis=-1)
        m = np.where(any_done, done.argmax(axis=-1) + 1, n_step)  # (K, B)
        needed = offsets <= m[..., None]  # rows t .. t+m are read
        ep = self.ep_step[kk, phys]  # (K, B)
        same_episode = (seq < self.total[:, None, None]) & (
            self.ep_step[kk3, seq_phys] == ep[..., None] + offsets
        )
        oldest = self.oldest[:, None]
        window_in_ring = rows - np.minimum(self.max_delay, ep) >= oldest
        valid = (
            ~self.is_end[kk, phys]
            & (rows >= oldest)  # callers may pass any logical rows (tests)
            & window_in_ring
            & (same_episode | ~needed).all(axis=-1)
        )
        return valid, m

    def sample_rows(self, batch_size: int, n_step: int, rngs: Sequence[np.random.Generator]
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Uniformly sample sampleable rows of every seed, each seed from its own generator
        (rejection sampling), so a seed draws the same rows alone or in any block.

        Every seed draws its candidates from its generator; the candidates of all seeds are
        checked in one vectorised pass, and a seed keeps its first B valid ones. The few
        seeds left short draw more rounds, exactly as they would alone.

        Returns:
            rows: (K, B) logical indices. m: (K, B) look-ahead lengths.
        """
        if len(rngs) != self.n_seeds:
            raise ValueError(f"{len(rngs)} generators for {self.n_seeds} seeds")
        if (self.total == 0).any():
            raise ValueError("cannot sample from an empty replay")
        # Few rows are unsampleable (end rows, the newest n, the oldest windows): a small
        # surplus of candidates almost always fills the batch in one round.
        size = batch_size + batch_size // 4 + 8
        cand = np.stack([rng.integers(lo, hi, size=size)
                         for rng, lo, hi in zip(rngs, self.oldest, self.total, strict=True)])
        valid, m = self._lookahead(cand, n_step)  # (K, size)
        rows = np.empty((self.n_seeds, batch_size), np.int64)
        m_rows = np.empty((self.n_seeds, batch_size), np.int64)
        for k in range(self.n_seeds):  # each seed keeps its first B valid candidates
            got_rows, got_m = cand[k][valid[k]], m[k][valid[k]]
            if len(got_rows) < batch_size:  # rare: more rounds, as alone
                got_rows, got_m = self.seed(k)._more_rows(batch_size, n_step, rngs[k],
                                                          got_rows, got_m)
            rows[k], m_rows[k] = got_rows[:batch_size], got_m[:batch_size]
        return rows, m_rows

    def _more_rows(self, batch_size: int, n_step: int, rng: np.random.Generator,
                   rows: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Further rejection rounds of a K = 1 replay after a first round gave ``rows``."""
        size = batch_size + batch_size // 4 + 8
        rows_out, m_out, have = [rows], [m], len(rows)
        for _ in range(99):
            cand = rng.integers(int(self.oldest[0]), int(self.total[0]), size=size)
            valid, mm = self._lookahead(cand[None], n_step)
            rows_out.append(cand[valid[0]])
            m_out.append(mm[0][valid[0]])
            have += int(valid.sum())
            if have >= batch_size:
                return np.concatenate(rows_out)[:batch_size], np.concatenate(m_out)[:batch_size]
        raise ValueError("replay holds too few complete transitions to sample from")

    def batch(self, rows: np.ndarray, m: np.ndarray, *, delay: int, aux_delay: int | None,
              gamma: float) -> TransitionBatch:
        """The transitions at ``rows`` (K, B) with look-ahead ``m`` (from :meth:`sample_rows`)."""
        kk = self._kk
        phys = rows % self.capacity
        n = int(m.max()) if m.size else 1
        offsets = np.arange(n)
        seq_phys = (rows[..., None] + offsets) % self.capacity  # (K, B, n)
        mask = offsets < m[..., None]
        discounts = gamma ** offsets.astype(np.float64)
        reward = (self.rewards[kk[..., None], seq_phys] * mask * discounts).sum(axis=-1)
        last = (rows + m - 1) % self.capacity
        next_rows = rows + m
        return TransitionBatch(
            obs=self.view(rows, delay),
            aux_obs=None if aux_delay is None else self.view(rows, aux_delay),
            action=self.actions[kk, phys],
            reward=reward.astype(np.float32),
            next_obs=self.view(next_rows, delay),
            next_aux_obs=None if aux_delay is None else self.view(next_rows, aux_delay),
            discount=(gamma ** m.astype(np.float64)).astype(np.float32),
            terminated=self.terminated[kk, last].astype(np.float32),
        )

    def sample(self, batch_size: int, *, delay: int, aux_delay: int | None = None,
               n_step: int = 1, gamma: float = 0.99, rngs: Sequence[np.random.Generator]
               ) -> TransitionBatch:
        """Sample B transitions per seed with their delay-Δ (and auxiliary Δτ) views and
        n-step returns.

        Args:
            batch_size: B.
            delay: Δ of ``obs``/``next_obs`` (≤ max_delay).
            aux_delay: Δτ of ``aux_obs``/``next_aux_obs``, or None.
            n_step: n ≥ 1.
            gamma: discount γ.
            rngs: K generators, seed k's draws come from ``rngs[k]``.

        Returns:
            A batch whose fields have the leading axes (K, B).
        """
        if delay > self.max_delay or (aux_delay is not None and aux_delay > self.max_delay):
            raise ValueError(f"view delay above max_delay={self.max_delay}")
        if not 1 <= n_step < self.capacity:
            raise ValueError(f"n_step={n_step} must be in [1, capacity={self.capacity})")
        rows, m = self.sample_rows(batch_size, n_step, rngs)
        return self.batch(rows, m, delay=delay, aux_delay=aux_delay, gamma=gamma)

    # ----------------------------------------------------------------------------- persistence
    def nbytes(self) -> int:
        """Bytes held by the stored arrays."""
        return int(sum(getattr(self, name).nbytes for name in _ARRAYS))

    def state_dict(self) -> dict[str, Any]:
        """Arrays and counters, enough to restore the buffer exactly (np.savez-able)."""
        return {**{name: getattr(self, name) for name in _ARRAYS},
                "total": self.total, "ep_t": self._ep_t}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` (shapes must match this buffer's), in place."""
        for name in _ARRAYS:
            getattr(self, name)[...] = state[name]
        self.total[...] = state["total"]
        self._ep_t[...] = state["ep_t"]


_ARRAYS = ("states", "actions", "rewards", "terminated", "truncated", "is_end", "ep_step")


def _put(flat: dict[str, np.ndarray], i: Any, state: Any, action: Any, reward: Any,
         terminated: Any, truncated: Any, is_end: bool, ep_step: Any) -> None:
    """Write rows ``i`` (a flat slot, or a (K,) array of them) of every stored array: a
    step's row, or an episode's end row (``is_end``, no action or reward of its own)."""
    flat["states"][i] = state
    flat["actions"][i] = action
    flat["rewards"][i] = reward
    flat["terminated"][i] = terminated
    flat["truncated"][i] = truncated
    flat["is_end"][i] = is_end
    flat["ep_step"][i] = ep_step
