"""DIDA: one imitation step by hand, the β-mixture per seed, the phase schedule, evaluation on
x_t alone, validation, blocks of seeds, resume, and phase 1 = ``--algo sac``."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from adrl.agents import dida
from adrl.config import TrialConfig, parse_overrides
from adrl.envs import env_spaces
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import check_block_trial_matches_alone, seed_slices

ENV = "Pendulum-v1"
S, A = 3, 1
SPACES = env_spaces(ENV)
SMALL = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5, "imitation_hidden": (8,)}


def _config(delay: int = 2, total_steps: int = 100, **hp) -> TrialConfig:
    return TrialConfig(algo="dida", env=ENV, delay=delay, seed=0, total_steps=total_steps,
                       eval_interval=total_steps, eval_episodes=1, hparams={**SMALL, **hp})


def _replay(n_seeds: int, n_steps: int, delay: int = 2, episode: int = 25,
            seed: int = 0) -> tuple[TrajectoryReplay, np.ndarray, np.ndarray]:
    """A replay of ``n_steps`` random steps per seed (episodes of ``episode`` steps, cut by a
    time limit); returns it and the states (K, n_steps, S) and actions (K, n_steps, A) added."""
    rng = np.random.default_rng(seed)
    replay = TrajectoryReplay(4 * n_steps, SPACES, max_delay=delay, n_seeds=n_seeds)
    states = rng.uniform(-1, 1, (n_seeds, n_steps + 1, S)).astype(np.float32)
    actions = rng.uniform(-2, 2, (n_seeds, n_steps, A)).astype(np.float32)
    for t in range(n_steps):
        cut = np.full(n_seeds, (t + 1) % episode == 0)
        replay.add(states[:, t], actions[:, t], rng.normal(size=n_seeds).astype(np.float32),
                   np.zeros(n_seeds, bool), cut, states[:, t + 1])
    return replay, states[:, :n_steps], actions


def _policy_slices(agent: dida.DIDA, k: int) -> dict[str, torch.Tensor]:
    """Seed k's π_D parameters and RMSprop state, and its expert's slices (sac_testing)."""
    out = {f"policy.{n}": p.detach()[k].clone() for n, p in agent.policy.named_parameters()}
    for n, p in agent.policy.named_parameters():
        for key, v in agent.policy_opt.state.get(p, {}).items():
            out[f"policy_opt[{n}].{key}"] = v.clone() if key == "step" else v[k].clone()
    out.update({f"expert.{n}": v for n, v in seed_slices(agent.expert, k).items()})
    return out


def _assert_same(got: dict[str, torch.Tensor], want: dict[str, torch.Tensor], what: str,
                 exact: bool = True) -> None:
    assert got.keys() == want.keys(), what
    for name in want:
        if exact:
            assert torch.equal(got[name], want[name]), f"{what}: {name}"
        else:
            torch.testing.assert_close(got[name], want[name], rtol=1e-5, atol=1e-6,
                                       msg=lambda m, n=name: f"{what}: {n}: {m}")


# ----------------------------------------------------------------------------- the update
@pytest.mark.parametrize("loss", ["l1", "mse"])
def test_one_imitation_step_by_hand(loss, monkeypatch):
    """A linear π_D(x) = 2 tanh(x·w + b) on Pendulum's [−2, 2], a fixed expert whose mode is
    a*(s) = 0.5 s_0 − 0.8 s_2, three fixed rows of a real replay (Δ = 2):

        x_t = [s_{t−2}, a_{t−2}, a_{t−1}] built here from the added steps; label a*(s_t)
        L1:  L = mean_B |π_D(x_t) − a*(s_t)|,   dL/dθ = mean_B sign(·) · 2(1 − tanh²) · ∂(x·w + b)
        MSE: L = mean_B (π_D(x_t) − a*(s_t))²,  dL/dθ = mean_B 2(·) · 2(1 − tanh²) · ∂(x·w + b)
        RMSprop's first step: v = (1 − 0.9) g², θ ← θ − lr · g / (√v + 1e-10)
    """
    delay, lr = 2, 0.01
    agent = dida.build(_config(delay=delay, imitation_hidden=(), imitation_batch_size=3,
                               imitation_lr=lr, imitation_loss=loss), SPACES)
    replay, states, actions = _replay(1, 20, delay=delay)
    rows = np.array([[4, 8, 13]])  # one episode (25 steps): every window lies inside it
    monkeypatch.setattr(replay, "sample_rows", lambda b, n, rngs: (rows, np.ones_like(rows)))
    seen: list[torch.Tensor] = []

    def expert_mode(s: torch.Tensor) -> torch.Tensor:
        seen.append(s.clone())
        return 0.5 * s[..., 0:1] - 0.8 * s[..., 2:3]

    monkeypatch.setattr(agent.expert.actor, "mode", expert_mode)
    w0 = torch.tensor([0.3, -0.2, 0.25, 0.1, -0.15])[None, :, None]  # (K, D, A)
    b0 = torch.tensor([[[0.05]]])
    layer = agent.policy.net[0]
    with torch.no_grad():
        layer.weight.copy_(w0)
        layer.bias.copy_(b0)

    got = agent.imitation_step(replay)

    # By hand, from the steps added (never through replay.view).
    t = rows[0]
    x = np.concatenate([states[0, t - 2], actions[0, t - 2], actions[0, t - 1]], axis=-1)
    s_t = states[0, t]
    x, s_t = torch.from_numpy(x), torch.from_numpy(s_t)
    label = 0.5 * s_t[:, 0] - 0.8 * s_t[:, 2]
    z = x @ w0[0, :, 0] + b0.item()
    pred = 2.0 * torch.tanh(z)
    diff = pred - label
    want_loss = diff.abs().mean() if loss == "l1" else diff.pow(2).mean()
    dl = torch.sign(diff) if loss == "l1" else 2.0 * diff
    dz = dl * 2.0 * (1.0 - torch.tanh(z) ** 2) / len(t)  # (B,)
    g_w, g_b = (dz[:, None] * x).sum(0), dz.sum()

    (s_seen,) = seen
    torch.testing.assert_close(s_seen[0], s_t)  # the expert labels the true state s_t
    assert got.shape == (1,) and got.item() == pytest.approx(want_loss.item(), rel=1e-5)
    torch.testing.assert_close(layer.weight.grad[0, :, 0], g_w, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(layer.bias.grad[0, 0, 0], g_b, rtol=1e-5, atol=1e-7)

    def rmsprop(p, g):
        return p - lr * g / (math.sqrt(0.1) * g.abs() + 1e-10)

    torch.testing.assert_close(layer.weight.detach()[0, :, 0], rmsprop(w0[0, :, 0], g_w))
    torch.testing.assert_close(layer.bias.detach()[0, 0, 0], rmsprop(b0[0, 0, 0], g_b))


# ----------------------------------------------------------------------------- acting
class FixedCoin:
    """Stands in for a seed's coin generator: ``random()`` returns the given values in turn."""

    def __init__(self, values):
        self.values = list(values)

    def random(self) -> float:
        return self.values.pop(0)


def _constant_policy(agent: dida.DIDA, action: float) -> None:
    """Make π_D output ``action`` everywhere (zero weights, the last bias at atanh(a / 2))."""
    with torch.no_grad():
        for p in agent.policy.parameters():
            p.zero_()
        agent.policy.net[-1].bias.fill_(math.atanh(action / 2.0))


def test_the_beta_mixture_follows_each_seeds_coins(monkeypatch):
    """β = 0.5 (iteration 2 of a linear schedule over 5); per step and seed, the expert's
    action where that seed's coin is < β, else π_D's; the expert draws noise for those seeds
    only. Hand count: seed 0 takes the expert at steps 0 and 2, seeds 1 and 2 at step 1."""
    agent = dida.build(_config(total_steps=100, dagger_steps=10, beta_schedule="linear"),
                       SPACES, (5, 6, 7))
    assert agent.expert_steps == 50 and agent.betas.tolist() == [1.0, 0.75, 0.5, 0.25, 0.0]
    agent.step = 70
    assert agent.beta(70) == 0.5
    agent.coins = [FixedCoin([0.2, 0.6, 0.49]), FixedCoin([0.5, 0.1, 0.9]),
                   FixedCoin([0.99, 0.0, 0.5])]
    draws = []

    def sample(x, generators, draw=None):
        draws.append(draw.copy())
        return torch.full((3, 1, A), 1.5), torch.zeros(3, 1)

    monkeypatch.setattr(agent.expert.actor, "sample", sample)
    _constant_policy(agent, -0.7)
    x, s = np.zeros((3, S + 2 * A), np.float32), np.ones((3, S), np.float32)
    got = np.stack([agent.act(x, s, explore=True)[:, 0] for _ in range(3)], axis=1)  # (K, 3)
    expert = np.array([[1, 0, 1], [0, 1, 0], [0, 1, 0]], bool)
    np.testing.assert_allclose(got, np.where(expert, 1.5, -0.7), rtol=1e-6)
    np.testing.assert_array_equal(np.stack(draws, axis=1), expert)

    # The iteration's share of executed expert actions, reported at its end (step 80).
    replay, _, _ = _replay(3, 80)
    agent.update(replay, 80)
    taken = [m["expert_taken"] for m in agent.metrics()]
    assert taken == pytest.approx([2 / 3, 1 / 3, 1 / 3])
    assert all(m["beta"] == 0.25 for m in agent.metrics())  # the next step's iteration


@pytest.mark.parametrize(("schedule", "betas"), [("first", [1, 0, 0, 0, 0]),
                                                 ("linear", [1, 0.75, 0.5, 0.25, 0]),
                                                 ("bc", [1, 1, 1, 1, 1])])
def test_beta_schedules(schedule, betas):
    agent = dida.build(_config(total_steps=100, dagger_steps=10, beta_schedule=schedule),
                       SPACES)
    assert [agent.beta(t) for t in (0, 49)] == [1.0, 1.0]  # phase 1: the expert acts
    assert [agent.beta(50 + 10 * i + j) for i in range(5) for j in (0, 9)] == [
        b for b in betas for _ in range(2)]


@pytest.mark.parametrize("beta_schedule", ["first", "bc"])
def test_beta_zero_never_and_one_always_runs_the_expert(beta_schedule, monkeypatch):
    """With the real coins: β = 1 executes the expert's action at every step, β = 0 never."""
    agent = dida.build(_config(total_steps=100, dagger_steps=10, beta_schedule=beta_schedule,
                               expert_deterministic=True), SPACES, (5, 6))
    _constant_policy(agent, -0.7)
    monkeypatch.setattr(agent.expert.actor, "mode", lambda s: torch.full((2, 1, A), 1.5))
    x, s = np.zeros((2, S + 2 * A), np.float32), np.ones((2, S), np.float32)
    for step, beta in ((50, 1.0), (65, 0.0 if beta_schedule == "first" else 1.0)):
        agent.step = step
        for _ in range(20):
            want = 1.5 if beta == 1.0 else -0.7
            np.testing.assert_allclose(agent.act(x, s, explore=True), want, rtol=1e-6)


def test_expert_deterministic_executes_the_mode_and_draws_no_noise():
    agent = dida.build(_config(expert_deterministic=True), SPACES)
    agent.step = agent.expert_steps  # iteration 0, β = 1
    s = np.array([[0.3, -0.4, 0.9]], np.float32)
    before = agent.expert.gens[0].get_state()
    got = agent.act(np.zeros((1, S + 2 * A), np.float32), s, explore=True)
    want = agent.expert.actor.mode(torch.from_numpy(s)[:, None]).detach().numpy()[:, 0]
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert torch.equal(agent.expert.gens[0].get_state(), before)


def test_evaluation_acts_with_the_delayed_policy_on_x_alone(monkeypatch):
    """In both phases: π_D(x_t), whatever x_aux holds; neither the expert nor any random
    stream is touched."""
    agent = dida.build(_config(), SPACES, (5, 6))
    monkeypatch.setattr(agent.expert, "act", lambda *a, **k: pytest.fail("expert acted"))
    x = np.linspace(-1, 1, 2 * (S + 2 * A)).astype(np.float32).reshape(2, -1)
    want = agent.policy(torch.from_numpy(x)[:, None]).detach().numpy()[:, 0]
    streams = [r.bit_generator.state for r in (*agent.rngs, *agent.coins)]
    for step in (0, agent.expert_steps - 1, agent.expert_steps, 99):
        agent.step = step
        for x_aux in (None, np.full((2, S), np.nan, np.float32)):
            np.testing.assert_allclose(agent.act(x, x_aux, explore=False), want, rtol=1e-6)
    assert streams == [r.bit_generator.state for r in (*agent.rngs, *agent.coins)]


def test_training_without_the_true_state_is_refused():
    agent = dida.build(_config(), SPACES)
    with pytest.raises(ValueError, match="x_aux"):
        agent.act(np.zeros((1, S + 2 * A), np.float32), None, explore=True)


# ----------------------------------------------------------------------------- schedule
def test_phase_switch_expert_updates_and_fit_schedule(monkeypatch):
    """T = 200, expert_fraction = 0.3: the expert acts at t < 60 and updates at steps 1..60
    (never after); π_D is fit at the iteration ends 110, 160 and at the budget's end 200, each
    time ⌈epochs · step / B⌉ steps."""
    agent = dida.build(_config(total_steps=200, expert_fraction=0.3, dagger_steps=50,
                               imitation_epochs=2, imitation_batch_size=32), SPACES)
    assert agent.expert_steps == 60
    expert_updates, expert_acts, fits = [], [], []
    monkeypatch.setattr(agent.expert, "update", lambda replay, step: expert_updates.append(step))
    real_act = agent.expert.act

    def expert_act(x, x_aux, *, explore):
        expert_acts.append(agent.step)
        return real_act(x, x_aux, explore=explore)

    monkeypatch.setattr(agent.expert, "act", expert_act)
    monkeypatch.setattr(agent, "imitation_step",
                        lambda replay: fits.append(agent.step) or torch.zeros(1))
    x, s = np.zeros((1, S + 2 * A), np.float32), np.zeros((1, S), np.float32)
    for t in range(200):
        agent.act(x, s, explore=True)
        agent.update(None, t + 1)  # type: ignore[arg-type]
    assert expert_acts == list(range(60))
    assert expert_updates == list(range(1, 61))
    counts = {step: fits.count(step) for step in sorted(set(fits))}
    assert counts == {110: math.ceil(2 * 110 / 32), 160: math.ceil(2 * 160 / 32),
                      200: math.ceil(2 * 200 / 32)}
    assert [m["phase"] for m in agent.metrics()] == [2.0]


def test_expert_fraction_floors_and_must_leave_the_expert_its_warm_up():
    assert dida.build(_config(total_steps=99, expert_fraction=0.35), SPACES).expert_steps == 34
    with pytest.raises(ConfigError, match="expert_fraction"):
        dida.build(_config(total_steps=100, expert_fraction=0.05, learning_starts=5), SPACES)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_the_expert_is_frozen_in_phase_2_and_pi_d_learns():
    """Through the trial loop: nothing of the expert (weights, Adam moments, temperature,
    step) moves after T_E; π_D moves at the fits; every metric is finite."""
    config = _config(total_steps=80, dagger_steps=10)
    trial = Trial(config, (5, 6))
    trial.run(stop_at=40)
    expert0 = [seed_slices(trial.agent.expert, k) for k in range(2)]
    policy0 = copy.deepcopy(trial.agent.policy.state_dict())
    assert trial.agent.expert.step == 40
    trial.run()
    for k in range(2):
        _assert_same(seed_slices(trial.agent.expert, k), expert0[k], "expert after T_E")
    assert trial.agent.expert.step == 40
    assert not torch.equal(trial.agent.policy.state_dict()["net.0.weight"],
                           policy0["net.0.weight"])
    (last,) = {m["imitation_loss"] > 0 for m in trial.agent.metrics()}
    assert last and all(math.isfinite(v) for m in trial.agent.metrics() for v in m.values())
    trial.close()


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_phase_1_is_algo_sac_step_for_step():
    """The expert trains exactly as ``--algo sac`` with the same seeds and SAC fields: after
    T_E steps its weights, Adam moments and temperature are sac's, bit for bit."""
    sac_hp = {k: v for k, v in SMALL.items() if not k.startswith("imitation")}
    seeds = (5, 6)
    dida_trial = Trial(_config(total_steps=80), seeds)
    dida_trial.run(stop_at=40)
    sac = TrialConfig(algo="sac", env=ENV, delay=2, seed=0, total_steps=80, eval_interval=80,
                      eval_episodes=1, hparams=sac_hp)
    sac_trial = Trial(sac, seeds)
    sac_trial.run(stop_at=40)
    for k in range(len(seeds)):
        _assert_same(seed_slices(dida_trial.agent.expert, k), seed_slices(sac_trial.agent, k),
                     f"seed {seeds[k]}'s expert vs sac")
    dida_trial.close()
    sac_trial.close()


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(("field", "value"), [
    ("expert_fraction", 0.0), ("expert_fraction", 1.0), ("expert_fraction", True),
    ("dagger_steps", 0), ("beta_schedule", "exponential"), ("imitation_loss", "huber"),
    ("imitation_hidden", (0,)), ("imitation_lr", 0.0), ("imitation_batch_size", 0),
    ("imitation_epochs", 0), ("expert_deterministic", "yes"), ("hidden", ()),
])
def test_hyperparams_errors_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        _config(**{field: value})


def test_overrides_are_typed_and_a_linear_policy_is_allowed():
    got = parse_overrides("dida", ["imitation_hidden=64,64", "expert_fraction=0.3",
                                   "beta_schedule=linear", "expert_deterministic=true",
                                   "dagger_steps=500"])
    assert got == {"imitation_hidden": (64, 64), "expert_fraction": 0.3,
                   "beta_schedule": "linear", "expert_deterministic": True,
                   "dagger_steps": 500}
    hp = dida.Hyperparams(imitation_hidden=())
    assert hp.imitation_hidden == () and hp.n_step == 1  # SAC's own 1-step target
    assert dida.Hyperparams().expert() == dida.Hyperparams().expert().__class__()


# ----------------------------------------------------------------------------- blocks, resume
def test_initial_weights_are_each_seeds_own_and_the_global_rng_is_untouched():
    config = _config()
    global_state = torch.random.get_rng_state()
    block = dida.build(config, SPACES, (5, 6, 7))
    assert torch.equal(torch.random.get_rng_state(), global_state)
    for k, seed in enumerate((5, 6, 7)):
        _assert_same(_policy_slices(block, k), _policy_slices(dida.build(config, SPACES, (seed,)),
                                                              0), f"seed {seed} at init")
    assert not torch.equal(block.policy.net[0].weight[0], block.policy.net[0].weight[1])


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_block_equals_single_seeds_through_both_phases():
    """A K = 3 block and three single-seed agents on the same per-seed replay rings: the same
    actions (expert, then the β-mixture with each seed's coins), the same expert updates and
    π_D fits — weights, optimiser states, metrics and every random stream."""
    seeds = (5, 6, 7)
    config = _config(total_steps=60, dagger_steps=10, beta_schedule="linear")
    block = dida.build(config, SPACES, seeds)
    singles = [dida.build(config, SPACES, (s,)) for s in seeds]
    replay, _, _ = _replay(3, 60)
    rng = np.random.default_rng(3)
    for t in range(60):
        x = rng.uniform(-1, 1, (3, S + 2 * A)).astype(np.float32)
        s = rng.uniform(-1, 1, (3, S)).astype(np.float32)
        got = block.act(x, s, explore=True)
        for k, single in enumerate(singles):
            np.testing.assert_allclose(got[k], single.act(x[k:k + 1], s[k:k + 1],
                                                          explore=True)[0], rtol=1e-5,
                                       atol=1e-6, err_msg=f"step {t} seed {seeds[k]}")
        block.update(replay, t + 1)
        for k, single in enumerate(singles):
            single.update(replay.seed(k), t + 1)
    metrics = block.metrics()
    for k, single in enumerate(singles):
        _assert_same(_policy_slices(block, k), _policy_slices(single, 0),
                     f"seed {seeds[k]}", exact=False)
        assert metrics[k] == pytest.approx(single.metrics()[0], rel=1e-5, abs=1e-6)
        for mine, alone in ((block.rngs[k], single.rngs[0]), (block.coins[k], single.coins[0]),
                            (block.expert.rngs[k], single.expert.rngs[0])):
            assert mine.bit_generator.state == alone.bit_generator.state
        assert torch.equal(block.expert.gens[k].get_state(), single.expert.gens[0].get_state())
    assert metrics[0]["imitation_loss"] != metrics[1]["imitation_loss"]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_trial_trains_each_seed_as_alone():
    check_block_trial_matches_alone("dida")


def test_state_dict_round_trip_of_a_block_resumes_exactly():
    """A block stopped mid-iteration in phase 2, its state copied into a fresh block: both act
    alike (coins, expert noise) and take identical updates through the next fit."""
    config = _config(total_steps=60, dagger_steps=10, beta_schedule="linear")
    seeds = (3, 4, 9)
    trial = Trial(config, seeds)
    trial.run(stop_at=44)
    state = copy.deepcopy(trial.agent.state_dict())  # as a checkpoint file would hold it
    twin = dida.build(config, trial.spaces, seeds)
    twin.load_state_dict(state)
    x = np.stack([env.view(2) for env in trial.envs])
    s = np.stack([env.view(0) for env in trial.envs])
    agent = trial.agent
    for step in range(45, 51):  # 50 ends iteration 0 of phase 2 (T_E = 30): a fit
        np.testing.assert_array_equal(agent.act(x, s, explore=True), twin.act(x, s, explore=True))
        agent.update(trial.replay, step)
        twin.update(trial.replay, step)
    for k in range(len(seeds)):
        _assert_same(_policy_slices(twin, k), _policy_slices(agent, k), f"seed {seeds[k]}")
    assert twin.metrics() == agent.metrics()
    assert "imitation_loss" in twin.metrics()[0]
    for a, b in ((agent.rngs, twin.rngs), (agent.coins, twin.coins)):
        assert [g.bit_generator.state for g in a] == [g.bit_generator.state for g in b]
    trial.close()


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_run_trial():
    config = TrialConfig(algo="dida", env=ENV, delay=5, seed=1, total_steps=300,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (32, 32), "batch_size": 32, "learning_starts": 50,
                                  "dagger_steps": 50})
    ((first, _, last),) = run_trial(config)
    assert {"expert_critic_loss", "expert_actor_loss", "beta", "phase"} <= set(first.metrics)
    assert {"imitation_loss", "expert_taken"} <= set(last.metrics)
    assert first.metrics["phase"] == 1.0 and last.metrics["phase"] == 2.0
    assert np.isfinite(last.return_mean)
