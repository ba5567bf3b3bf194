"""TrajectoryReplay views and n-step returns against brute force over the stored trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

S = 2


def spaces_for(discrete: bool) -> EnvSpaces:
    if discrete:
        return EnvSpaces(S, 3, True, 3, np.zeros(3, np.float32), np.ones(3, np.float32))
    return EnvSpaces(S, 2, False, 0, -np.ones(2, np.float32), np.ones(2, np.float32))


def fill(replay: TrajectoryReplay, steps: int, rng: np.random.Generator, cut_at: int = -1):
    """Random episodes (terminated or truncated, lengths 1..15); returns the row log.

    log[i] = (episode, ep_step, state, action, reward, terminated, truncated, is_end).
    """
    log = []
    episode, written = 0, 0
    while written < steps:
        length = int(rng.integers(1, 16))
        by_termination = bool(rng.random() < 0.5)
        state = np.array([episode, 0], np.float32)
        for t in range(length):
            action = int(rng.integers(3)) if replay.spaces.discrete else rng.uniform(
                -1, 1, 2).astype(np.float32)
            reward = float(rng.normal())
            last = t == length - 1
            nxt = np.array([episode, t + 1], np.float32)
            term, trunc = last and by_termination, last and not by_termination
            if written == cut_at and t > 0:  # an episode cut short without end row (a resume)
                replay.cut_episode()
                cut_at = -1
                break
            replay.add(state, action, reward, term, trunc, nxt)
            log.append((episode, t, state, action, reward, term, trunc, False))
            written += 1
            if last:
                log.append((episode, t + 1, nxt, None, 0.0, False, False, True))
            state = nxt
        episode += 1
    return log


def brute_view(log, row: int, delay: int, sp: EnvSpaces) -> np.ndarray:
    ep, t = log[row][0], log[row][1]
    start = row - t
    state = log[max(row - delay, start)][2]
    slots = []
    for j in range(row - delay, row):
        if j < start:
            slots.append(np.zeros(sp.action_dim, np.float32))
        elif sp.discrete:
            slots.append(np.eye(sp.n_actions, dtype=np.float32)[log[j][3]])
        else:
            slots.append(log[j][3])
        assert j < start or log[j][0] == ep
    return np.concatenate([state, *slots])


def brute_nstep(log, row: int, n: int, gamma: float):
    ret, m = 0.0, 0
    for j in range(n):
        ret += gamma**j * log[row + j][4]
        m = j + 1
        if log[row + j][5] or log[row + j][6]:
            return ret, m, float(log[row + j][5])
    return ret, m, 0.0


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_sampled_views_match_brute_force(discrete: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    delay = int(rng.integers(0, 9))
    aux = int(rng.integers(0, delay + 1))
    n = int(rng.integers(1, 5))
    gamma = 0.9
    sp = spaces_for(discrete)
    capacity = 150
    replay = TrajectoryReplay(capacity, sp, max_delay=delay)
    log = fill(replay, 400, rng)  # wraps the ring more than twice
    assert replay.total == len(log) and replay.size == capacity
    rows, m_drawn = replay.sample_rows(512, n, rng)
    batch = replay.batch(rows, m_drawn, delay=delay, aux_delay=aux, gamma=gamma)
    assert batch.obs.shape == (512, sp.obs_dim(delay))
    assert batch.aux_obs is not None and batch.aux_obs.shape == (512, sp.obs_dim(aux))
    saw_cut = False
    for i, row in enumerate(rows):
        assert row >= replay.oldest and not log[row][7]
        assert row - min(delay, log[row][1]) >= replay.oldest  # window still in the ring
        np.testing.assert_allclose(batch.obs[i], brute_view(log, row, delay, sp))
        np.testing.assert_allclose(batch.aux_obs[i], brute_view(log, row, aux, sp))
        ret, m, term = brute_nstep(log, row, n, gamma)
        saw_cut |= m < n
        np.testing.assert_allclose(batch.reward[i], ret, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(batch.discount[i], gamma**m, rtol=1e-6)
        assert batch.terminated[i] == term
        np.testing.assert_allclose(batch.next_obs[i], brute_view(log, row + m, delay, sp))
        assert log[row + m][0] == log[row][0]  # never bootstraps from another episode
        if discrete:
            assert batch.action[i] == log[row][3]
        else:
            np.testing.assert_array_equal(batch.action[i], log[row][3])
    assert saw_cut or n == 1


def test_sample_is_sample_rows_then_batch() -> None:
    sp = spaces_for(True)
    replay = TrajectoryReplay(80, sp, max_delay=3)
    fill(replay, 120, np.random.default_rng(5))
    a = replay.sample(16, delay=3, aux_delay=1, n_step=2, gamma=0.9,
                      rng=np.random.default_rng(1))
    rows, m = replay.sample_rows(16, 2, np.random.default_rng(1))
    b = replay.batch(rows, m, delay=3, aux_delay=1, gamma=0.9)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_unsampleable_rows_are_never_drawn() -> None:
    rng = np.random.default_rng(0)
    sp = spaces_for(True)
    replay = TrajectoryReplay(64, sp, max_delay=6)
    log = fill(replay, 200, rng)
    rows, m = replay.sample_rows(4000, 3, rng)
    for row, k in zip(rows, m, strict=True):
        assert not log[row][7]  # no end rows
        assert row + k < replay.total  # look-ahead rows exist
        assert row - min(6, log[row][1]) >= replay.oldest  # oldest rows' windows were cut
    # Rows whose window was overwritten exist in the ring but must be excluded.
    valid, _ = replay._lookahead(np.arange(replay.oldest, replay.total), 3)
    assert not valid.all() and valid.any()


def test_episode_cut_without_end_row_is_not_bridged() -> None:
    rng = np.random.default_rng(1)
    sp = spaces_for(False)
    replay = TrajectoryReplay(1000, sp, max_delay=3)
    log = fill(replay, 300, rng, cut_at=37)
    rows, m = replay.sample_rows(3000, 4, rng)
    for row, k in zip(rows, m, strict=True):
        assert log[row + k][0] == log[row][0]


def test_hand_checked_three_step_return() -> None:
    sp = spaces_for(True)
    replay = TrajectoryReplay(10, sp, max_delay=1)
    s = [np.array([0, t], np.float32) for t in range(4)]
    replay.add(s[0], 1, 1.0, False, False, s[1])
    replay.add(s[1], 2, 2.0, False, False, s[2])
    replay.add(s[2], 0, 4.0, True, False, s[3])  # terminates: end row holds s_3
    b = replay.batch(np.array([0, 1]), np.array([3, 2]), delay=1, aux_delay=None, gamma=0.5)
    np.testing.assert_allclose(b.reward, [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4])
    np.testing.assert_allclose(b.discount, [0.125, 0.25])
    np.testing.assert_array_equal(b.terminated, [1.0, 1.0])
    # x_3 at delay 1 = (s_2, one-hot a_2 = 0)
    np.testing.assert_array_equal(b.next_obs[0], [0, 2, 1, 0, 0])
    # x_0 at delay 1 = (s_0, zero pre-episode slot)
    np.testing.assert_array_equal(b.obs[0], [0, 0, 0, 0, 0])


def test_latest_visits_each_transition_once() -> None:
    rng = np.random.default_rng(2)
    sp = spaces_for(True)
    replay = TrajectoryReplay(500, sp, max_delay=2)
    seen = []
    state = np.array([0, 0], np.float32)
    for t in range(60):
        last = t % 10 == 9
        nxt = np.array([t // 10, t % 10 + 1], np.float32)
        replay.add(state, int(rng.integers(3)), float(t), last, False, nxt)
        b = replay.latest(delay=2, aux_delay=0)
        if b is not None:
            seen += b.reward.tolist()
        state = np.array([(t + 1) // 10, 0], np.float32) if last else nxt
    assert seen == [float(t) for t in range(60)]  # each once, in order, none skipped


def test_state_dict_round_trip() -> None:
    rng = np.random.default_rng(3)
    sp = spaces_for(False)
    a = TrajectoryReplay(100, sp, max_delay=4)
    fill(a, 250, rng)
    b = TrajectoryReplay(100, sp, max_delay=4)
    b.load_state_dict(a.state_dict())
    ba = a.sample(32, delay=4, aux_delay=1, n_step=3, rng=np.random.default_rng(9))
    bb = b.sample(32, delay=4, aux_delay=1, n_step=3, rng=np.random.default_rng(9))
    for x, y in zip(ba, bb, strict=True):
        np.testing.assert_array_equal(x, y)


def test_bytes_per_transition_do_not_depend_on_delay() -> None:
    sp = EnvSpaces(27, 8, False, 0, -np.ones(8, np.float32), np.ones(8, np.float32))
    sizes = {d: TrajectoryReplay(1000, sp, max_delay=d).nbytes() for d in (0, 25, 50)}
    assert len(set(sizes.values())) == 1
    raw = 27 * 4 + 8 * 4 + 4 + 1 + 1  # obs + action + reward + terminated + truncated
    assert sizes[0] / 1000 <= 1.2 * raw
