"""VDPO: the belief's inputs and targets, its losses and both steps by hand, the schedule, the
acting rule, validation and defaults, blocks of seeds, resume."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from adrl.agents import vdpo
from adrl.config import TrialConfig, parse_overrides
from adrl.envs import env_spaces
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import check_block_trial_matches_alone

ENV = "Pendulum-v1"
S, A = 3, 1
SPACES = env_spaces(ENV)
SMALL = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5, "embedding_dim": 8,
         "kl_freq": 3}


def _config(delay: int = 2, total_steps: int = 100, **hp) -> TrialConfig:
    return TrialConfig(algo="vdpo", env=ENV, delay=delay, seed=0, total_steps=total_steps,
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


def _by_hand(states: np.ndarray, actions: np.ndarray, rows: np.ndarray, delay: int
             ) -> tuple[np.ndarray, ...]:
    """The belief's inputs for rows t of one episode starting at row 0, from the added steps
    (never through the replay): n = min(Δ, t) real actions a_{t−n} … a_{t−1} first, anchor
    s_{t−n}, targets s_{t−n+1} … s_t (then s_t, masked), mask."""
    anchor, acts, targets, mask = [], [], [], []
    for t in rows:
        n = min(delay, int(t))
        anchor.append(states[t - n])
        a = np.zeros((delay, A), np.float32)
        a[:n] = actions[t - n:t]
        acts.append(a)
        targets.append(np.stack([states[t - n + i + 1] if i < n else states[t]
                                 for i in range(delay)]))
        mask.append((np.arange(delay) < n).astype(np.float32))
    return tuple(np.stack(v)[None] for v in (anchor, acts, targets, mask))


# ----------------------------------------------------------------------------- inputs
def test_belief_inputs_put_the_real_actions_first():
    """x_t's zero-padded oldest slots are moved behind the real actions (the authors' token
    order); only a zero *prefix* is padding; n = 0 on an episode's first step."""
    delay, s = 3, [0.1, 0.2, 0.3]
    x = np.array([[[*s, 0.0, 0.0, 0.5],      # one real action
                   [*s, 0.0, 0.3, -0.2],     # two
                   [*s, 0.1, 0.0, 0.3],      # three: an interior zero is a real action
                   [*s, 0.0, 0.0, 0.0]]],    # none yet
                 np.float32)
    anchor, actions, n = vdpo.belief_inputs(x, S, A, delay)
    np.testing.assert_array_equal(n, [[1, 2, 3, 0]])
    np.testing.assert_array_equal(anchor, np.tile(np.float32(s), (1, 4, 1)))
    np.testing.assert_array_equal(actions[..., 0], np.float32([[[0.5, 0, 0], [0.3, -0.2, 0],
                                                                [0.1, 0.0, 0.3], [0, 0, 0]]]))
    np.testing.assert_array_equal(vdpo.token_mask(n, delay),
                                  [[[1, 0, 0], [1, 1, 0], [1, 1, 1], [0, 0, 0]]])


def test_targets_are_the_unseen_states_of_each_token():
    """Rows 1, 2 (inside the first Δ = 3 steps) and 10: token i < n is s_{t−n+i+1}; the
    inputs from the replay's x_t are the hand-built ones. Then the second episode's step 1."""
    delay = 3
    replay, states, actions = _replay(1, 40, delay=delay)
    rows = np.array([[1, 2, 10]])
    x = replay.view(rows, delay)
    anchor, acts, n = vdpo.belief_inputs(x, S, A, delay)
    want = _by_hand(states[0], actions[0], rows[0], delay)
    np.testing.assert_array_equal(anchor, want[0])
    np.testing.assert_array_equal(acts, want[1])
    np.testing.assert_array_equal(vdpo.target_states(replay, rows, n, delay), want[2])
    np.testing.assert_array_equal(vdpo.token_mask(n, delay), want[3])
    # The first episode's end row sits at 25, so row 27 is step 1 of the second: its one real
    # token's target is its own state, never the other episode's.
    row = np.array([[27]])
    _, _, n = vdpo.belief_inputs(replay.view(row, delay), S, A, delay)
    assert n.tolist() == [[1]]
    np.testing.assert_array_equal(vdpo.target_states(replay, row, n, delay)[0, 0, 0],
                                  replay.view(row, 0)[0, 0])


# ----------------------------------------------------------------------------- losses by hand
def test_gaussian_kl_by_hand_and_its_direction():
    """KL(N(0, 1) ‖ N(1, 2²)) = log 2 + (1 + 1)/8 − ½ = 0.443147; the reverse is
    log ½ + (4 + 1)/2 − ½ = 1.306853 (π_D is the first argument)."""
    one, zero, two = torch.tensor(1.0), torch.tensor(0.0), torch.tensor(2.0)
    assert vdpo.gaussian_kl(zero, one, one, two).item() == pytest.approx(0.4431472, rel=1e-6)
    assert vdpo.gaussian_kl(one, two, zero, one).item() == pytest.approx(1.3068528, rel=1e-6)
    assert vdpo.gaussian_kl(one, two, one, two).item() == pytest.approx(0.0, abs=1e-7)


def test_kl_and_belief_losses_by_hand_masked_and_per_seed():
    """K = 2 seeds, B = 1, Δ = 2. Seed 0's token 1 is padding (m = 0): it counts as zero in a
    mean over all B·Δ tokens, as the authors' ``(mask * loss).mean()``.

        KL, seed 0: token 0 dims (0, 1 ‖ 1, 2) → 0.443147 and (½, ½ ‖ ½, ½) → 0: mean_A
                    0.221574; / 2 tokens = 0.110787.  Seed 1: both tokens (1, 2 ‖ 0, 1) in
                    both dims → 1.306853.
        belief, seed 0: token 0 (ŝ − s) = (1, 2) → mean_S 2.5; / 2 = 1.25. Seed 1: tokens
                    (1, 1), (3, 3) → (1 + 9)/2 = 5.
    """
    mean = torch.tensor([[[[0.0, 0.5], [9.0, 9.0]]], [[[1.0, 1.0], [1.0, 1.0]]]])  # (2,1,2,2)
    std = torch.tensor([[[[1.0, 0.5], [9.0, 9.0]]], [[[2.0, 2.0], [2.0, 2.0]]]])
    ref_mean = torch.tensor([[[[1.0, 0.5], [0.0, 0.0]]], [[[0.0, 0.0], [0.0, 0.0]]]])
    ref_std = torch.tensor([[[[2.0, 0.5], [1.0, 1.0]]], [[[1.0, 1.0], [1.0, 1.0]]]])
    mask = torch.tensor([[[1.0, 0.0]], [[1.0, 1.0]]])  # (2, 1, 2)
    torch.testing.assert_close(vdpo.kl_loss(mean, std, ref_mean, ref_std, mask),
                               torch.tensor([0.4431472 / 4, 1.3068528]))
    pred = torch.tensor([[[[1.0, 2.0], [7.0, 7.0]]], [[[1.0, 1.0], [3.0, 3.0]]]])
    torch.testing.assert_close(vdpo.belief_loss(pred, torch.zeros_like(pred), mask),
                               torch.tensor([1.25, 5.0]))


def _fixed_rows(monkeypatch: pytest.MonkeyPatch, replay: TrajectoryReplay,
                rows: np.ndarray) -> None:
    monkeypatch.setattr(replay, "sample_rows", lambda b, n, rngs: (rows, np.ones_like(rows)))


def test_one_belief_step_by_hand(monkeypatch):
    """Fixed rows (two inside the first Δ steps), no dropout: the loss is L_belief of the
    network before the step on the hand-built inputs and targets, the decoder bias takes
    Adam's first step −lr·sign(g) with g = 2/(B·Δ·S) Σ m (ŝ − s) by hand, and π_D's head
    is untouched (the belief step trains the encoder and decoder only)."""
    delay, lr = 3, 1e-3
    agent = vdpo.build(_config(delay=delay, dropout=0.0, belief_lr=lr), SPACES)
    replay, states, actions = _replay(1, 20, delay=delay)
    rows = np.array([[1, 2, 9, 14]])
    _fixed_rows(monkeypatch, replay, rows)
    before = copy.deepcopy(agent.belief)
    anchor, acts, targets, mask = (torch.from_numpy(v) for v in
                                   _by_hand(states[0], actions[0], rows[0], delay))
    with torch.no_grad():
        pred = before.decode(before(anchor, acts, None))  # (1, B, Δ, S)
    want = (mask * (pred - targets).pow(2).mean(-1)).sum() / (4 * delay)

    got = agent.belief_step(replay)

    assert got.shape == (1,) and got.item() == pytest.approx(want.item(), rel=1e-5)
    g_bias = (2.0 / (4 * delay * S)) * (mask[..., None] * (pred - targets)).sum(dim=(1, 2))
    torch.testing.assert_close(agent.belief.decoder.bias.detach()[0, 0],
                               before.decoder.bias.detach()[0, 0] - lr * torch.sign(g_bias[0]),
                               rtol=0, atol=1e-7)
    for name in ("pi_mean", "pi_log_std", "pi_body"):
        for p, q in zip(getattr(agent.belief, name).parameters(),
                        getattr(before, name).parameters(), strict=True):
            assert torch.equal(p, q), name
    assert not torch.equal(agent.belief.time_emb, before.time_emb)


def test_one_kl_step_by_hand(monkeypatch):
    """A stand-in reference π_R with μ_R(s) = 0.5 s_0 − s_2 and log σ_R = −0.3: it is read at
    the hand-built target states s_{t−n+i+1}; the loss is L_KL of π_D before the step; the
    mean head's bias takes −lr·sign(g), g = 1/(B·Δ·A) Σ m (μ_D − μ_R)/σ_R² by hand; the
    encoder and decoder are untouched (the embedding is detached)."""
    delay, lr = 3, 1e-3
    agent = vdpo.build(_config(delay=delay, dropout=0.0, belief_lr=lr), SPACES)
    replay, states, actions = _replay(1, 20, delay=delay)
    rows = np.array([[1, 2, 9, 14]])
    _fixed_rows(monkeypatch, replay, rows)
    seen: list[torch.Tensor] = []

    def reference(s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        seen.append(s.clone())
        return 0.5 * s[..., 0:1] - s[..., 2:3], torch.full_like(s[..., :1], -0.3)

    monkeypatch.setattr(agent.reference, "actor", reference)
    before = copy.deepcopy(agent.belief)
    anchor, acts, targets, mask = (torch.from_numpy(v) for v in
                                   _by_hand(states[0], actions[0], rows[0], delay))
    ref_mean = 0.5 * targets[..., 0:1] - targets[..., 2:3]  # (1, B, Δ, 1)
    ref_std = torch.full_like(ref_mean, math.exp(-0.3))
    with torch.no_grad():
        mean, std = before.policy(before(anchor, acts, None))
    kl = torch.log(ref_std / std) + (std ** 2 + (mean - ref_mean) ** 2) / (2 * ref_std ** 2) - 0.5
    want = (mask * kl[..., 0]).sum() / (4 * delay)

    got = agent.kl_step(replay)

    (s_seen,) = seen
    torch.testing.assert_close(s_seen, targets.flatten(1, 2))
    assert got.item() == pytest.approx(want.item(), rel=1e-5)
    g = (mask[..., None] * (mean - ref_mean) / ref_std ** 2).sum() / (4 * delay * A)
    torch.testing.assert_close(agent.belief.pi_mean.bias.detach()[0, 0, 0],
                               before.pi_mean.bias.detach()[0, 0, 0] - lr * torch.sign(g),
                               rtol=0, atol=1e-7)
    for name in ("decoder", "token", "blocks", "emb_norm", "out_norm"):
        for p, q in zip(getattr(agent.belief, name).parameters(),
                        getattr(before, name).parameters(), strict=True):
            assert torch.equal(p, q), name
    assert torch.equal(agent.belief.time_emb, before.time_emb)


# ----------------------------------------------------------------------------- schedule
def test_schedule_reference_every_step_belief_after_warm_up_kl_every_kl_freq(monkeypatch):
    agent = vdpo.build(_config(learning_starts=5, kl_freq=3), SPACES)
    calls: list[tuple[str, int]] = []
    monkeypatch.setattr(agent.reference, "update", lambda r, t: calls.append(("sac", t)))
    monkeypatch.setattr(agent, "belief_step", lambda r: calls.append(("belief", agent.step))
                        or torch.zeros(1))
    monkeypatch.setattr(agent, "kl_step", lambda r: calls.append(("kl", agent.step))
                        or torch.zeros(1))
    for t in range(1, 13):
        agent.update(None, t)  # type: ignore[arg-type]
    assert [t for what, t in calls if what == "sac"] == list(range(1, 13))
    assert [t for what, t in calls if what == "belief"] == list(range(5, 13))
    assert [t for what, t in calls if what == "kl"] == [6] * 3 + [9] * 3 + [12] * 3
    assert {"belief_loss", "kl_loss", "reference_taken"} <= set(agent.metrics()[0])


# ----------------------------------------------------------------------------- acting
def test_warm_up_is_the_references_uniform_draws():
    agent, twin = (vdpo.build(_config(learning_starts=5), SPACES, (3, 4)) for _ in range(2))
    x = np.zeros((2, S + 2 * A), np.float32)
    s = np.ones((2, S), np.float32)
    got = agent.act(x, s, explore=True)
    np.testing.assert_array_equal(got, twin.reference.act(s, None, explore=True))


def test_training_executes_the_action_that_min_q_rates_lower(monkeypatch):
    """The authors' rule, per seed: a_R where min Q_R(s, a_R) < min Q_R(s, a_D), else a_D.
    a_R = 1, a_D = −1 and Q(s, a) = c_k · a with c = (1, −1): seed 0 runs a_D, seed 1 a_R."""
    agent = vdpo.build(_config(learning_starts=5), SPACES, (0, 1))
    agent.step = 10
    monkeypatch.setattr(agent.reference.actor, "sample",
                        lambda s, g: (torch.ones(2, 1, A), torch.zeros(2, 1)))
    monkeypatch.setattr(agent, "delayed_actions",
                        lambda x, explore: -np.ones((2, A), np.float32))
    c = torch.tensor([[1.0], [-1.0]])
    monkeypatch.setattr(agent.reference.critic, "min_q", lambda s, a: c * a[..., 0])
    x = np.full((2, S + 2 * A), 0.3, np.float32)
    got = agent.act(x, np.zeros((2, S), np.float32), explore=True)
    np.testing.assert_array_equal(got[:, 0], [-1.0, 1.0])
    np.testing.assert_array_equal(agent._reference_acted, [0.0, 1.0])


def test_evaluation_reads_x_alone_and_training_needs_the_true_state():
    agent = vdpo.build(_config(), SPACES, (0, 1))
    x = np.random.default_rng(0).uniform(-1, 1, (2, S + 2 * A)).astype(np.float32)
    a1, a2 = agent.act(x, None, explore=False), agent.act(x, None, explore=False)
    np.testing.assert_array_equal(a1, a2)  # the mode, no dropout: deterministic
    assert a1.shape == (2, A) and (np.abs(a1) <= 2.0).all()
    agent.step = 10
    with pytest.raises(ValueError, match="x_aux"):
        agent.act(x, None, explore=True)


def test_the_first_step_of_an_episode_is_uniform_from_the_seeds_rngs():
    agent = vdpo.build(_config(), SPACES, (0, 1))
    x = np.zeros((2, S + 2 * A), np.float32)
    x[1, -1] = 0.7  # seed 1 has one pending action, seed 0 none
    want0 = np.random.default_rng([0, vdpo._SEED_TAG]).uniform(-2.0, 2.0)
    got = agent.act(x, None, explore=False)
    assert got[0, 0] == pytest.approx(want0, rel=1e-6)
    state = agent.rngs[1].bit_generator.state
    agent.act(x, None, explore=False)
    assert agent.rngs[1].bit_generator.state == state  # seed 1 drew nothing


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(("field", "value"), [
    ("kl_freq", 0), ("belief_lr", 0.0), ("embedding_dim", 0), ("n_layers", 0), ("n_heads", 0),
    ("n_heads", 3), ("dropout", 1.0), ("dropout", -0.1), ("hidden", ()),
])
def test_hyperparams_errors_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        _config(**{field: value})


def test_delay_zero_is_refused_naming_the_field():
    with pytest.raises(ConfigError, match="delay"):
        vdpo.build(_config(delay=0), SPACES)


def test_defaults_are_the_authors():
    """VDPO.py's argparse defaults and belief construction (commit 6949511), docs/sac.md."""
    hp = vdpo.Hyperparams()
    assert (hp.kl_freq, hp.belief_lr, hp.embedding_dim, hp.n_layers, hp.n_heads,
            hp.dropout) == (1000, 3e-4, 256, 3, 1, 0.1)
    assert (hp.n_step, hp.init_alpha, hp.actor_lr, hp.critic_lr, hp.alpha_lr, hp.tau,
            hp.batch_size, hp.actor_every, hp.learning_starts, hp.buffer_size,
            hp.hidden, hp.gamma) == (3, 1.0, 3e-4, 1e-3, 1e-3, 5e-3, 256, 2, 5000, 1_000_000,
                                     (256, 256), 0.99)
    assert parse_overrides("vdpo", ["kl_freq=500", "dropout=0"]) == {"kl_freq": 500,
                                                                      "dropout": 0.0}
    ref = hp.reference()
    assert (ref.n_step, ref.init_alpha) == (3, 1.0)


# ----------------------------------------------------------------------------- blocks, resume
def _seed_state(agent: vdpo.VDPO, k: int) -> dict[str, torch.Tensor]:
    """Seed k's belief parameters and Adam state."""
    out = {f"belief.{n}": p.detach()[k].clone() for n, p in agent.belief.named_parameters()}
    for n, p in agent.belief.named_parameters():
        for key, v in agent.belief_opt.state.get(p, {}).items():
            out[f"opt[{n}].{key}"] = v.clone() if key == "step" else v[k].clone()
    return out


def test_initial_weights_are_each_seeds_own_and_the_global_rng_is_untouched():
    config = _config()
    global_state = torch.random.get_rng_state()
    block = vdpo.build(config, SPACES, (5, 6, 7))
    assert torch.equal(torch.random.get_rng_state(), global_state)
    for k, seed in enumerate((5, 6, 7)):
        alone = _seed_state(vdpo.build(config, SPACES, (seed,)), 0)
        mine = _seed_state(block, k)
        assert mine.keys() == alone.keys()
        assert all(torch.equal(mine[n], alone[n]) for n in mine), seed
    assert not torch.equal(block.belief.time_emb[0], block.belief.time_emb[1])


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_block_equals_single_seeds_through_kl_phases():
    """A K = 3 block and three single-seed agents on the same per-seed rings, dropout on:
    the same actions, belief and KL steps — weights, Adam states, metrics, streams."""
    seeds = (5, 6, 7)
    config = _config(total_steps=40)
    block = vdpo.build(config, SPACES, seeds)
    singles = [vdpo.build(config, SPACES, (s,)) for s in seeds]
    replay, _, _ = _replay(3, 40)
    rng = np.random.default_rng(3)
    for t in range(12):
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
        mine, alone = _seed_state(block, k), _seed_state(single, 0)
        for n in alone:
            torch.testing.assert_close(mine[n], alone[n], rtol=1e-5, atol=1e-6,
                                       msg=lambda m, n=n, k=k: f"seed {seeds[k]} {n}: {m}")
        assert metrics[k] == pytest.approx(single.metrics()[0], rel=1e-5, abs=1e-6)
        assert block.rngs[k].bit_generator.state == single.rngs[0].bit_generator.state
        for mine_g, alone_g in ((block.gens[k], single.gens[0]),
                                (block.drop_gens[k], single.drop_gens[0])):
            assert torch.equal(mine_g.get_state(), alone_g.get_state())
    assert "kl_loss" in metrics[0] and metrics[0]["kl_loss"] != metrics[1]["kl_loss"]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_trial_trains_each_seed_as_alone():
    # a one-block, width-8 belief: the same batching code at a tenth of the default's cost
    check_block_trial_matches_alone("vdpo", embedding_dim=8, n_layers=1, kl_freq=10)


def test_state_dict_round_trip_of_a_block_resumes_exactly():
    """A block stopped mid-run, its state copied into a fresh block: both act alike (π_R and
    π_D noise, dropout, the Q rule) and take identical updates through a KL phase."""
    config = _config(total_steps=60)
    seeds = (3, 4)
    trial = Trial(config, seeds)
    trial.run(stop_at=40)
    state = copy.deepcopy(trial.agent.state_dict())  # as a checkpoint file would hold it
    twin = vdpo.build(config, trial.spaces, seeds)
    twin.load_state_dict(state)
    x = np.stack([env.view(2) for env in trial.envs])
    s = np.stack([env.view(0) for env in trial.envs])
    agent = trial.agent
    for step in range(41, 46):  # 42 and 45 are KL phases (kl_freq = 3)
        np.testing.assert_array_equal(agent.act(x, s, explore=True), twin.act(x, s, explore=True))
        agent.update(trial.replay, step)
        twin.update(trial.replay, step)
    for k in range(len(seeds)):
        mine, theirs = _seed_state(agent, k), _seed_state(twin, k)
        assert all(torch.equal(mine[n], theirs[n]) for n in mine)
    assert twin.metrics() == agent.metrics()
    trial.close()


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_run_trial():
    config = TrialConfig(algo="vdpo", env=ENV, delay=5, seed=1, total_steps=200,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (32, 32), "batch_size": 16, "learning_starts": 50,
                                  "embedding_dim": 16, "kl_freq": 50})
    ((_, last),) = run_trial(config)
    assert {"reference_critic_loss", "reference_actor_loss", "belief_loss", "kl_loss",
            "reference_taken"} <= set(last.metrics)
    assert np.isfinite(last.return_mean) and np.isfinite(last.metrics["kl_loss"])
