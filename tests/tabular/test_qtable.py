"""Shared tabular pieces: hyper-parameter validation, TD step sizes, ε-greedy, the step tracker."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.envs import env_spaces, make_env
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.tabular.qtable import (
    Hyperparams,
    QTable,
    StepTracker,
    argmax_random,
    epsilon_greedy,
    resolve,
)


def test_hyperparams_defaults_and_validation():
    hp = Hyperparams()
    assert (hp.lr, hp.epsilon, hp.gamma, hp.lr_decay, hp.q_init) == (1.0, 0.1, None, 0.05, None)
    assert Hyperparams(gamma="0.9").gamma == 0.9  # the CLI's --set passes text
    for bad, field in [({"lr": 0.0}, "lr="), ({"epsilon": 1.5}, "epsilon="),
                       ({"gamma": 2.0}, "gamma="), ({"lr_decay": -1.0}, "lr_decay="),
                       ({"buffer_size": 8}, "buffer_size="), ({"gamma": "x"}, "gamma=")]:
        with pytest.raises(ConfigError, match=field):
            Hyperparams(**bad)


def test_gamma_and_q_init_default_to_the_toys():
    assert resolve(Hyperparams(), "toy-deterministic") == (1.0, 1.0)
    assert resolve(Hyperparams(), "toy-tradeoff") == (0.95, pytest.approx(20.0))
    assert resolve(Hyperparams(gamma=0.5, q_init=-1.0), "toy-tradeoff") == (0.5, -1.0)
    assert Hyperparams(q_init="3").q_init == 3.0


def test_td_update_constant_and_decaying_step():
    q = QTable(2, q_init=1.0)
    assert q.td_update(b"x", 0, 3.0, 0.5, 0.0) == 2.0  # TD error from the initial 1.0
    assert q.rows[b"x"].tolist() == [2.0, 1.0]
    q.td_update(b"x", 0, 3.0, 0.5, 0.0)
    assert q.rows[b"x"][0] == 2.5
    d = QTable(1)
    d.td_update(b"y", 0, 4.0, 1.0, 1.0)  # α_1 = 1: jumps to the target
    d.td_update(b"y", 0, 0.0, 1.0, 1.0)  # α_2 = 1/2: lr=1, c=1 is the running mean
    d.td_update(b"y", 0, 2.0, 1.0, 1.0)  # α_3 = 1/3
    assert d.rows[b"y"][0] == pytest.approx(2.0)
    assert d.counts[b"y"][0] == 3


def test_argmax_random_breaks_ties_uniformly():
    rng = np.random.default_rng(0)
    picks = [argmax_random(np.array([1.0, 3.0, 3.0, 0.0]), rng) for _ in range(2000)]
    assert set(picks) == {1, 2}
    assert abs(np.mean(np.array(picks) == 1) - 0.5) < 0.05
    assert argmax_random(np.array([0.0, 2.0, 1.0]), rng) == 1


def test_epsilon_greedy_rate():
    rng = np.random.default_rng(1)
    acts = np.array([epsilon_greedy(3, 4, 0.2, rng) for _ in range(20000)])
    # a uniform action is non-greedy 3/4 of the time: rate ε·3/4 = 0.15
    assert abs(np.mean(acts != 3) - 0.15) < 0.01
    assert all(epsilon_greedy(2, 4, 0.0, rng) == 2 for _ in range(100))


@pytest.mark.parametrize(("env_id", "delay", "aux"), [("toy-tradeoff", 3, 1),
                                                       ("toy-deterministic", 2, 0)])
def test_step_tracker_emits_every_transition_once_with_the_env_views(env_id, delay, aux):
    """Ground truth straight from the env: (x_t, x^τ_t, a_t, r_t, x_{t+1}, x^τ_{t+1}).

    Two seeds step in lockstep into one block replay (K = 2); each seed's tracker reads its
    own ring through ``replay.seed(k)``, as the tabular learners do inside a block."""
    k = 2
    envs = [make_env(env_id, delay=delay, seed=i) for i in range(k)]
    spaces = env_spaces(env_id)
    replay = TrajectoryReplay(1024, spaces, delay, n_seeds=k)
    trackers = [StepTracker(delay, aux, gamma=0.9) for _ in range(k)]
    rngs = [np.random.default_rng(i) for i in range(k)]
    truth: list[list[tuple]] = [[] for _ in range(k)]
    got: list[list[tuple]] = [[] for _ in range(k)]
    xs, states = [], []
    for i, env in enumerate(envs):
        x, info = env.reset(seed=i)
        xs.append(x)
        states.append(info["state"])
    for _ in range(250):  # 2.5 episodes
        acts, rewards, terms, truncs, nexts = [], [], [], [], []
        for i, env in enumerate(envs):
            x_aux = env.view(aux)
            a = int(rngs[i].integers(spaces.n_actions))
            trackers[i].observe(xs[i], x_aux, a)
            x2, r, term, trunc, info = env.step(a)
            truth[i].append((xs[i].tobytes(), x_aux.tobytes(), a, float(np.float32(r)),
                             0.0 if term else 0.9, x2.tobytes(), env.view(aux).tobytes()))
            acts.append(a)
            rewards.append(r)
            terms.append(term)
            truncs.append(trunc)
            nexts.append(info["state"])
            xs[i] = x2
        replay.add(np.stack(states), np.array(acts), np.array(rewards, np.float32),
                   np.array(terms), np.array(truncs), np.stack(nexts))
        states = nexts
        for i in range(k):
            got[i] += [(t.x, t.x_aux, t.action, t.reward, t.cont, t.x_next, t.x_aux_next)
                       for t in trackers[i].collect(replay.seed(i))]
            if terms[i] or truncs[i]:
                xs[i], info = envs[i].reset()
                states[i] = info["state"]
    for i in range(k):
        # every transition of a finished episode has been emitted, in order
        assert got[i] == truth[i][: len(got[i])] and len(got[i]) >= len(truth[i]) - 1
        assert any(t[4] == 0.0 for t in truth[i]) == (env_id == "toy-deterministic")
    assert got[0] != got[1]  # the seeds' own streams, not one seed's twice


def test_step_tracker_skips_steps_it_did_not_see():
    spaces = env_spaces("toy-tradeoff")
    replay = TrajectoryReplay(64, spaces, 2)
    tracker = StepTracker(2, None, gamma=0.9)
    s = np.eye(2, dtype=np.float32)[0]
    no = np.array([False])
    replay.add(s[None], np.array([1]), np.array([1.0]), no, no, s[None])
    assert tracker.collect(replay) == []  # no observe(): nothing to emit, no crash
    tracker.observe(np.zeros(10, np.float32), None, 3)
    # the replay holds another action than observed
    replay.add(s[None], np.array([2]), np.array([1.0]), no, no, s[None])
    assert tracker.collect(replay) == []


def test_argmax_random_draws_exactly_as_the_numpy_rule():
    # The rule it replaced (np.flatnonzero of the maxima, rng.choice among them): the same
    # answer and the same generator stream on tables with and without ties.
    def numpy_rule(q: np.ndarray, rng: np.random.Generator) -> int:
        best = np.flatnonzero(q == q.max())
        return int(best[0]) if len(best) == 1 else int(rng.choice(best))

    tables = np.random.default_rng(7).integers(0, 3, size=(500, 4)).astype(float)
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    assert [argmax_random(q, r1) for q in tables] == [numpy_rule(q, r2) for q in tables]
    assert r1.bit_generator.state == r2.bit_generator.state
    assert argmax_random(np.array([np.inf, 1.0]), r1) == 0
