"""ObservationDelay and RandomDelay against brute-force windows on a counter env."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from adrl.envs import ObservationDelay, RandomDelay, encode
from adrl.errors import ConfigError
from tests.conftest import CounterEnv


def brute_window(states: list, actions: list, delay: int, space) -> np.ndarray:
    """x_t for t = len(actions): s_{t-Δ} (s_0 if t < Δ), then a_{t-Δ..t-1} (zeros before 0)."""
    t = len(actions)
    state = states[max(t - delay, 0)]
    size = space.n if isinstance(space, spaces.Discrete) else space.shape[0]
    acts = [
        encode(space, actions[i]) if i >= 0 else np.zeros(size, np.float32)
        for i in range(t - delay, t)
    ]
    return np.concatenate([state, *acts]) if acts else state.copy()


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("delay", [0, 1, 3, 8])
def test_every_observation_equals_hand_built_window(delay: int, discrete: bool) -> None:
    env = ObservationDelay(CounterEnv(length=5, discrete=discrete), delay)
    rng = np.random.default_rng(delay)
    for episode in range(4):  # episodes shorter and longer than Δ; resets clear history
        length = int(rng.integers(2, 12))
        x, info = env.reset(seed=episode + 1, options={"length": length})
        states, actions = [info["state"]], []
        assert x.shape == env.observation_space.shape
        np.testing.assert_array_equal(x, brute_window(states, actions, delay, env.action_space))
        done = False
        while not done:
            a = env.action_space.sample()
            x, _, term, trunc, info = env.step(a)
            states.append(info["state"])
            actions.append(a)
            done = term or trunc
            want = brute_window(states, actions, delay, env.action_space)
            np.testing.assert_allclose(x, want)
            assert env.observation_space.contains(x)
            for k in range(delay + 1):  # every auxiliary view too
                np.testing.assert_allclose(
                    env.view(k), brute_window(states, actions, k, env.action_space)
                )
        assert states[-1][1] == length


def test_padding_rule_by_hand() -> None:
    env = ObservationDelay(CounterEnv(length=10, discrete=True), 3)
    x, _ = env.reset(seed=4)
    # s_0 = (4, 0) then three zero one-hot slots of 3 actions each.
    np.testing.assert_array_equal(x, [4, 0] + [0] * 9)
    x, *_ = env.step(2)
    np.testing.assert_array_equal(x, [4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1])
    env.step(0)
    x, *_ = env.step(1)
    np.testing.assert_array_equal(x, [4, 0, 0, 0, 1, 1, 0, 0, 0, 1, 0])
    x, *_ = env.step(1)  # t = 4 > Δ: state slot s_1 = (4, 1)
    np.testing.assert_array_equal(x, [4, 1, 1, 0, 0, 0, 1, 0, 0, 1, 0])


def test_delay_zero_is_plain_observation() -> None:
    env = ObservationDelay(CounterEnv(length=3), 0)
    x, _ = env.reset(seed=2)
    np.testing.assert_array_equal(x, [2, 0])
    x, r, *_ = env.step(1)
    np.testing.assert_array_equal(x, [2, 1])
    assert r == 1.0


def test_reward_and_done_are_not_delayed() -> None:
    env = ObservationDelay(CounterEnv(length=2), 5)
    env.reset(seed=0)
    _, r1, term1, _, _ = env.step(0)
    _, r2, term2, _, _ = env.step(0)
    assert (r1, term1, r2, term2) == (1.0, False, 2.0, True)


def test_bad_delay_names_the_field() -> None:
    with pytest.raises(ConfigError, match="delay=-2"):
        ObservationDelay(CounterEnv(), -2)


def test_random_delay_sees_freshest_arrived_state() -> None:
    env = RandomDelay(CounterEnv(length=200, discrete=True), max_delay=5, p_max=0.5)
    x, info = env.reset(seed=3)
    assert info["obs_delay"] == 0
    seen = set()
    prev_age_step = -1
    for t in range(1, 150):
        x, _, _, _, info = env.step(t % 3)
        k = info["obs_delay"]
        seen.add(k)
        assert 1 <= k <= min(5, t)
        # The state slot shows s_{t-k}: the counter says which step it is.
        assert x[0] == 3 and x[1] == t - k
        # Freshness never goes backwards in time.
        assert t - k >= prev_age_step
        prev_age_step = t - k
        # Action slots: zeros for the oldest 5-k, then the k most recent actions one-hot.
        acts = x[2:].reshape(5, 3)
        assert not acts[: 5 - k].any()
        want = [np.eye(3)[i % 3] for i in range(t - k + 1, t + 1)]
        np.testing.assert_array_equal(acts[5 - k :], np.array(want).reshape(k, 3))
    assert {1, 5} <= seen  # both the short and the maximal delay happen


def test_random_delay_with_p_max_one_is_constant_delay() -> None:
    const = ObservationDelay(CounterEnv(length=30), 4)
    rand = RandomDelay(CounterEnv(length=30), 4, p_max=1.0)
    xc, _ = const.reset(seed=1)
    xr, _ = rand.reset(seed=1)
    for t in range(25):
        np.testing.assert_array_equal(xc, xr)
        xc, *_ = const.step(t % 3)
        xr, *_ = rand.step(t % 3)


def test_random_delay_view_exists_only_once_its_state_has_arrived() -> None:
    # Brute force: replay the wrapper's own delay draws (the same generator and rule), so
    # s_j's arrival time j + d_j is known; view(k) at t must exist iff s_{t-k} has arrived,
    # and then equal the constant wrapper's view of the same trajectory.
    seed, delay, p_max = 4, 5, 0.5
    rand = RandomDelay(CounterEnv(length=200, discrete=True), max_delay=delay, p_max=p_max)
    const = ObservationDelay(CounterEnv(length=200, discrete=True), delay)
    rand.reset(seed=seed)
    const.reset(seed=seed)
    rng = np.random.default_rng([seed, 0xDE1A7])
    d = [0]  # s_0 is known at reset
    missing = 0
    for t in range(1, 120):
        a = t % 3
        rand.step(a)
        const.step(a)
        d.append(delay if rng.random() < p_max else int(rng.integers(1, delay + 1)))
        for k in range(delay + 1):
            j = t - k
            arrived = j <= 0 or j + d[j] <= t
            view = rand.view(k)
            if arrived:
                assert view is not None, (t, k)
                np.testing.assert_array_equal(view, const.view(k))
            else:
                assert view is None, (t, k)
                missing += 1
    assert missing > 50  # the leak the constant view would have had is common here
    assert rand.view(delay) is not None  # the maximal age has always arrived


@pytest.mark.parametrize("delay", [1, 3])
def test_index_encoding_on_acrobot_holds_action_indices_and_zero_pads(delay: int) -> None:
    import gymnasium as gym

    env = ObservationDelay(gym.make("Acrobot-v1"), delay, action_encoding="index")
    assert env.action_dim == 1 and env.observation_space.shape == (6 + delay,)
    np.testing.assert_array_equal(env.observation_space.low[6:], 0.0)
    np.testing.assert_array_equal(env.observation_space.high[6:], 2.0)
    x, info = env.reset(seed=0)
    np.testing.assert_array_equal(x[:6], info["state"])
    np.testing.assert_array_equal(x[6:], np.zeros(delay))  # pre-episode pads are 0
    assert env.observation_space.contains(x)
    states, actions = [info["state"]], []
    for a in [2, 1, 0, 2, 2, 1]:
        x, *_, info = env.step(a)
        states.append(info["state"])
        actions.append(a)
        t = len(actions)
        want_actions = [actions[i] if i >= 0 else 0 for i in range(t - delay, t)]
        np.testing.assert_array_equal(x[6:], np.array(want_actions, np.float32))
        np.testing.assert_array_equal(x[:6], states[max(t - delay, 0)])
        assert env.observation_space.contains(x)
        for k in range(delay + 1):
            assert env.view(k).shape == (6 + k,)
            np.testing.assert_array_equal(env.view(k)[6:], want_actions[delay - k:])


def test_index_encoding_subtracts_the_discrete_start_and_random_delay_takes_it() -> None:
    space = spaces.Discrete(4, start=2)
    np.testing.assert_array_equal(encode(space, 5, "index"), [3.0])
    env = RandomDelay(CounterEnv(length=20, discrete=True), 3, p_max=1.0,
                      action_encoding="index")
    x, _ = env.reset(seed=1)
    assert x.shape == (2 + 3,)
    for a in (2, 1, 2):
        x, *_ = env.step(a)
    np.testing.assert_array_equal(x[2:], [2, 1, 2])


def test_index_encoding_is_refused_for_box_actions_and_unknown_names() -> None:
    with pytest.raises(ConfigError, match="action_encoding=index"):
        ObservationDelay(CounterEnv(length=5, discrete=False), 2, action_encoding="index")
    with pytest.raises(ConfigError, match="action_encoding='binary'"):
        ObservationDelay(CounterEnv(length=5, discrete=True), 2, action_encoding="binary")
