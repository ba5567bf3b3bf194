"""The trial runner end to end with the random agent: records, reproducibility, resume."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.config import TrialConfig
from adrl.errors import ConfigError
from adrl.trial import Trial, run_trial


def config(**kw) -> TrialConfig:
    base = {"algo": "random", "env": "CartPole-v1", "delay": 4, "seed": 3, "total_steps": 600,
            "eval_interval": 200, "eval_episodes": 2, "noise": 0.1}
    base.update(kw)
    return TrialConfig(**base)


def test_evaluates_on_schedule_and_at_the_end() -> None:
    seen = []
    (records,) = run_trial(config(total_steps=500),
                           lambda recs, t: seen.append([r.step for r in recs]))
    assert [r.step for r in records] == [s for s, in seen] == [200, 400, 500]
    for r in records:
        assert r.return_count == 2 and r.return_mean > 0 and r.env_steps_per_s > 0


def test_same_seed_same_records_different_seed_differs() -> None:
    a = [(r.step, r.return_mean) for r in run_trial(config())[0]]
    b = [(r.step, r.return_mean) for r in run_trial(config())[0]]
    c = [(r.step, r.return_mean) for r in run_trial(config(seed=4))[0]]
    assert a == b
    assert a != c


def test_replay_holds_the_raw_trajectory() -> None:
    trial = Trial(config(total_steps=300), seeds=(3, 4))
    trial.run()
    replay = trial.replay
    assert replay.n_seeds == 2 and replay.total.shape == (2,)
    for k in range(2):  # each seed's own ring
        rows = np.arange(replay.oldest[k], replay.total[k])
        steps = int((~replay.is_end[k, rows % replay.capacity]).sum())
        assert steps == 300  # one row per env step, plus one end row per finished episode
        # Episodes ended by the env have an end row; the one cut at the evaluation step 200
        # (the cut grid) has none, and the counter counts it.
        assert int(replay.is_end[k].sum()) == trial.episodes[k] - 1
    assert trial.episodes[0] != trial.episodes[1]  # the seeds' episodes are their own


def test_resume_continues_from_checkpoint(tmp_path) -> None:
    cfg = config(total_steps=600)
    ckpt = tmp_path / "ckpt"

    class Stop(Exception):
        pass

    def save_then_crash(records, trial):
        trial.save(ckpt)
        if records[0].step == 400:
            raise Stop

    with pytest.raises(Stop):
        run_trial(cfg, save_then_crash)
    (resumed,) = run_trial(cfg, resume_from=ckpt)
    assert [r.step for r in resumed] == [200, 400, 600]
    (fresh,) = run_trial(cfg)
    # Evaluations before the interruption are restored exactly.
    assert [r.return_mean for r in resumed[:2]] == [r.return_mean for r in fresh[:2]]


def test_restore_refuses_other_config(tmp_path) -> None:
    trial = Trial(config(total_steps=200))
    trial.run()
    trial.save(tmp_path / "c")
    with pytest.raises(ValueError, match="different config"):
        Trial.restore(config(total_steps=200, seed=9), tmp_path / "c")
    with pytest.raises(ValueError, match="different config or block"):  # a block is whole
        Trial.restore(config(total_steps=200), tmp_path / "c", seeds=(3, 4))


def test_train_in_dir_writes_every_diagnostic_to_evals_csv_and_tensorboard(tmp_path) -> None:
    import csv

    from adrl.tb import read_scalars
    from adrl.trial.loop import EVAL_COLUMNS
    from adrl.trial.run_dir import train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=600, eval_interval=200, eval_episodes=1)
    (records,) = train_in_dir(cfg, tmp_path / "run")
    rows = list(csv.DictReader((tmp_path / "run" / "evals.csv").open()))
    header = list(rows[0])
    assert header[:len(EVAL_COLUMNS)] == list(EVAL_COLUMNS)
    names = list(records[-1].metrics)
    assert names and set(names) <= set(header)  # td_abs, q_states, epsilon, ...
    for row, rec in zip(rows, records, strict=True):
        for name, value in rec.metrics.items():
            assert float(row[name]) == pytest.approx(value)
    board = read_scalars(tmp_path / "run" / "tb")
    assert [s for s, _ in board["eval/return_mean"]] == [200, 400, 600]
    assert [v for _, v in board["eval/return_mean"]] == pytest.approx(
        [r.return_mean for r in records], rel=1e-6)
    for name in names:
        assert [v for _, v in board[f"train/{name}"]] == pytest.approx(
            [r.metrics[name] for r in records], rel=1e-6, abs=1e-6)


def test_a_diagnostic_appearing_late_gets_its_column_and_earlier_rows_stay_empty(
        tmp_path) -> None:
    import csv

    from adrl.trial import EvalRecord
    from adrl.trial.run_dir import CsvEvalSink

    sink = CsvEvalSink(tmp_path / "evals.csv")
    sink(EvalRecord(1, 0.0, 0.0, 1, 0.0, 0.0, {"eps": 1.0}))
    sink(EvalRecord(2, 1.0, 0.0, 1, 0.0, 0.0, {"eps": 0.5, "loss": 2.0}))
    rows = list(csv.DictReader((tmp_path / "evals.csv").open()))
    assert [r["loss"] for r in rows] == ["", "2.0"] and [r["eps"] for r in rows] == ["1.0", "0.5"]


@pytest.mark.parametrize("seeds", [None, (5, 6)])
def test_a_nan_diagnostic_raises_before_anything_is_written(tmp_path, seeds) -> None:
    """The second evaluation's td_abs is NaN for the block's last seed: the trial fails naming
    the diagnostic and that seed, and no seed's files get the diverged evaluation."""
    import csv

    from adrl.errors import DivergenceError
    from adrl.trial.run_dir import train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=600, eval_interval=200, eval_episodes=1)
    real = Trial.__init__

    def poisoned(self: Trial, config: TrialConfig, seeds=None, device=None) -> None:
        real(self, config, seeds, device)
        calls = {"n": 0}
        metrics = self.agent.metrics

        def bad() -> list[dict[str, float]]:
            calls["n"] += 1
            out = [dict(m) for m in metrics()]
            if calls["n"] >= 2:  # the second evaluation diverges
                out[-1]["td_abs"] = float("nan")
            return out
        self.agent.metrics = bad  # type: ignore[method-assign]

    import unittest.mock

    last = seeds[-1] if seeds else 0
    with unittest.mock.patch.object(Trial, "__init__", poisoned), \
            pytest.raises(DivergenceError, match=f"seed {last} diverged.*td_abs"):
        train_in_dir(cfg, tmp_path / "run", seeds=seeds)
    from adrl.tb import read_scalars

    dirs = [tmp_path / "run"] if seeds is None else [tmp_path / "run" / f"seed{s}"
                                                     for s in seeds]
    for d in dirs:
        rows = list(csv.DictReader((d / "evals.csv").open()))
        assert [int(r["step"]) for r in rows] == [200]  # the diverged evaluation never got in
        assert [s for s, _ in read_scalars(d / "tb")["eval/return_mean"]] == [200]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_random_delay_evaluation_is_stored_beside_the_constant_one(tmp_path) -> None:
    import csv

    from adrl.envs import RandomDelay
    from adrl.errors import ConfigError
    from adrl.trial.run_dir import train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=4, aux_delay=2, seed=0,
                      total_steps=400, eval_interval=200, eval_episodes=3, eval_delay="random")
    trial = Trial(cfg, seeds=(0, 1))
    assert trial.random_eval_envs is not None
    assert all(isinstance(e, RandomDelay) for e in trial.random_eval_envs)
    assert not any(isinstance(e, RandomDelay) for e in (*trial.eval_envs, *trial.envs))
    # Same start states and noise per episode: with every delay maximal (p_max = 1) the
    # random-delay evaluation is the constant one, return for return, seed for seed.
    for env in trial.random_eval_envs:
        env.p_max = 1.0  # type: ignore[attr-defined]
    side = trial._side_episodes(trial.random_eval_envs)
    assert side.shape == (2, 3)
    np.testing.assert_array_equal(side, trial._episodes(trial.eval_envs))
    (records,) = train_in_dir(cfg, tmp_path / "run")
    assert all(np.isfinite(r.random_return_mean) for r in records)
    rows = list(csv.DictReader((tmp_path / "run" / "evals.csv").open()))
    assert [float(r["random_return_mean"]) for r in rows] == pytest.approx(
        [r.random_return_mean for r in records])
    (plain,) = run_trial(cfg.replace(eval_delay="constant"))
    assert all(np.isnan(r.random_return_mean) for r in plain)
    assert [r.return_mean for r in plain] == [r.return_mean for r in records]
    with pytest.raises(ConfigError, match="eval_delay=random needs a delayed task"):
        TrialConfig(algo="dqn", env="Acrobot-v1", delay=4, seed=0, total_steps=2000,
                    eval_delay="random")
    with pytest.raises(ConfigError, match="train_delay='sometimes' must be one of"):
        cfg.replace(train_delay="sometimes")


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_random_delay_training_acts_without_an_unarrived_aux_view() -> None:
    from adrl.envs import RandomDelay
    from adrl.errors import ConfigError

    with pytest.raises(ConfigError, match="is tabular"):
        TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=4, aux_delay=2, seed=0,
                    total_steps=300, train_delay="random")
    cfg = TrialConfig(algo="ad-dqn", env="Acrobot-v1", delay=4, aux_delay=2, seed=0,
                      total_steps=300, eval_interval=300, eval_episodes=1, train_delay="random",
                      hparams={"learning_starts": 100})
    trial = Trial(cfg, seeds=(0, 1))
    assert all(isinstance(e, RandomDelay) for e in trial.envs)
    seen: list[list[bool]] = []
    act = trial.agent.act

    def spy(x, x_aux, *, explore, active=None):
        if explore:
            assert x_aux is not None and x_aux.shape[0] == x.shape[0] == 2
            seen.append([bool(np.isnan(row).all()) for row in x_aux])  # NaN row: not arrived
            assert not np.isnan(x_aux[~np.isnan(x_aux).all(axis=1)]).any()
        return act(x, x_aux, explore=explore, active=active)

    trial.agent.act = spy  # type: ignore[method-assign]
    trial.run()
    # x^τ exists only once s_{t-Δτ} has arrived: sometimes it has not (p = 0.1 per state),
    # for each seed on its own schedule
    missing = np.array(seen)
    assert missing.shape == (300, 2)
    assert all(0 < n < 300 for n in missing.sum(axis=0))
    assert (missing[:, 0] != missing[:, 1]).any()


def test_ad_sac_acts_with_pi_alone_when_the_aux_view_has_not_arrived() -> None:
    import torch

    cfg = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=3, aux_delay=1, seed=0,
                      total_steps=200, eval_interval=200, eval_episodes=1,
                      hparams={"learning_starts": 10})
    trial = Trial(cfg, seeds=(0, 1))
    agent = trial.agent
    agent.step = 50  # past the warm-up: the behaviour rule applies
    width = trial.envs[0].observation_space.shape[0]
    x = np.stack([np.linspace(-1, 1, width), np.linspace(1, -1, width)]).astype(np.float32)
    state = [g.get_state() for g in agent.gens]

    def rewind() -> None:
        for g, st in zip(agent.gens, state, strict=True):
            g.set_state(st)

    with_none = agent.act(x, None, explore=True)
    rewind()
    agent.behavior = "delayed"
    delayed = agent.act(x, None, explore=True)
    np.testing.assert_array_equal(with_none, delayed)  # π's own sample, same noise
    rewind()
    agent.behavior = "paper"
    aux_width = trial.envs[0].view_space(1).shape[0]
    not_arrived = np.full((2, aux_width), np.nan, np.float32)
    np.testing.assert_array_equal(agent.act(x, not_arrived, explore=True), delayed)
    rewind()
    x_aux = np.zeros((2, aux_width), np.float32)
    x_aux[0] = np.nan  # seed 0's x^τ has not arrived, seed 1's has
    mixed = agent.act(x, x_aux, explore=True)
    assert mixed.shape == delayed.shape == (2, 1)  # the rule still runs for seed 1
    np.testing.assert_array_equal(mixed[0], delayed[0])  # seed 0 acts with π alone
    assert all(torch.is_tensor(g.get_state()) for g in agent.gens)


# ---------------------------------------------------------------------------- seed blocks
_TINY_DQN = {"hidden": (16,), "batch_size": 8, "learning_starts": 50, "train_freq": 1,
             "target_update_freq": 25, "eps_decay_steps": 200, "buffer_size": 1000}


def _tiny_dqn(**kw) -> TrialConfig:
    base = {"algo": "a-dqn", "env": "CartPole-v1", "delay": 2, "seed": 0, "total_steps": 400,
            "eval_interval": 200, "eval_episodes": 2, "hparams": _TINY_DQN}
    base.update(kw)
    return TrialConfig(**base)


def _same(records) -> list[tuple]:
    """What a record computes (not its timings)."""
    return [(r.step, r.return_mean, r.return_std, r.return_count, r.metrics) for r in records]


def _with_resets(trial: Trial) -> dict[str, list[list[tuple[int, bytes]]]]:
    """Hook every env's reset: per seed, the (reset seed, first observation) of each episode."""
    log: dict[str, list[list[tuple[int, bytes]]]] = {}
    for name in ("envs", "eval_envs"):
        log[name] = []
        for env in getattr(trial, name):
            mine: list[tuple[int, bytes]] = []
            log[name].append(mine)

            def reset(*, seed=None, options=None, _real=env.reset, _mine=mine):
                x, info = _real(seed=seed, options=options)
                _mine.append((seed, x.tobytes()))
                return x, info

            env.reset = reset
    return log


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_gives_each_seed_its_own_resets_and_start_states() -> None:
    """Seeds (3, 4) in one block: each seed's training resets and evaluation start states are
    those of its single-seed trial (a-dqn is batched and per seed exact, so its whole run is)."""
    block = Trial(_tiny_dqn(), seeds=(3, 4))
    log = _with_resets(block)
    records = block.run()
    assert len(records) == 2 and all(len(mine) == 2 for mine in records)
    for k, seed in enumerate((3, 4)):
        solo = Trial(_tiny_dqn(seed=seed))
        solo_log = _with_resets(solo)
        (alone,) = solo.run()
        assert log["envs"][k] == solo_log["envs"][0], seed  # every training episode's reset
        assert log["eval_envs"][k] == solo_log["eval_envs"][0], seed  # evaluation start states
        assert len(log["envs"][k]) == block.episodes[k] + 1 > 2  # several episodes each
        assert _same(records[k]) == _same(alone), seed
    assert log["envs"][0] != log["envs"][1] and log["eval_envs"][0] != log["eval_envs"][1]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_of_random_agents_is_each_seeds_single_seed_trial() -> None:
    """The random agent is batched and draws each seed from its own stream, also at
    evaluation, where a seed whose episode ended waits for the others (CartPole: episodes of
    different lengths): the block's records are exactly each seed's own."""
    cfg = config(total_steps=600, eval_episodes=3)
    block = run_trial(cfg, seeds=(3, 4))
    for seed, mine in zip((3, 4), block, strict=True):
        (alone,) = run_trial(cfg.replace(seed=seed))
        assert _same(mine) == _same(alone), seed
    assert _same(block[0]) != _same(block[1])


def _save_restore_continue(cfg: TrialConfig, seeds, at: int, ckpt) -> tuple[list, Trial]:
    first = Trial(cfg, seeds=seeds)
    first.run(stop_at=at)
    assert first.step == at
    first.save(ckpt)
    back = Trial.restore(cfg, ckpt, seeds=seeds)
    # The whole block's state came back: agent, replay, counters, records.
    assert back.step == at and back.episodes == first.episodes  # cut at the evaluation step
    assert [_same(m) for m in back.records] == [_same(m) for m in first.records]
    for name, array in first.replay.state_dict().items():
        np.testing.assert_array_equal(back.replay.state_dict()[name], array, err_msg=name)
    import torch

    mine, theirs = back.agent.state_dict(), first.agent.state_dict()
    for a, b in zip(mine["q"]["net"].values(), theirs["q"]["net"].values(), strict=True):
        assert torch.equal(a, b)
    assert mine["rngs"] == theirs["rngs"]
    return back.run(), back


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_block_save_restore_round_trip(tmp_path) -> None:
    """Run a block of a-dqn to step 200, save, restore, continue to 400: the records before
    the save are the uninterrupted run's; resuming is exact (two interrupted runs agree), the
    resumed run is the uninterrupted one (saved at an evaluation step, where the cut grid had
    cut the episodes anyway), and a seed resumes in the block as it resumes alone."""
    cfg, seeds = _tiny_dqn(), (3, 4)
    uninterrupted = run_trial(cfg, seeds=seeds)
    resumed, back = _save_restore_continue(cfg, seeds, 200, tmp_path / "a")
    again, _ = _save_restore_continue(cfg, seeds, 200, tmp_path / "b")
    assert [[r.step for r in m] for m in resumed] == [[200, 400]] * 2
    assert [_same(m) for m in resumed] == [_same(m) for m in uninterrupted]
    assert [_same(m) for m in resumed] == [_same(m) for m in again]
    assert back.step == 400
    for k, seed in enumerate(seeds):
        (alone,), _ = _save_restore_continue(cfg.replace(seed=seed), None, 200,
                                             tmp_path / f"solo{seed}")
        assert _same(resumed[k]) == _same(alone), seed
    # The random agent's evaluations do not depend on the training episodes: its resumed
    # block is the uninterrupted one, record for record.
    rand = config(total_steps=600)
    rand_first = Trial(rand, seeds=seeds)
    rand_first.run(stop_at=400)
    rand_first.save(tmp_path / "r")
    rand_back = Trial.restore(rand, tmp_path / "r", seeds=seeds).run()
    assert [_same(m) for m in rand_back] == [_same(m) for m in run_trial(rand, seeds=seeds)]
    with pytest.raises(ValueError, match="different config or block"):
        Trial.restore(cfg, tmp_path / "a", seeds=(4, 3))
    with pytest.raises(ValueError, match="different config or block"):
        Trial.restore(cfg, tmp_path / "a", seeds=(3,))


def test_train_in_dir_with_seeds_writes_one_run_dir_per_seed(tmp_path) -> None:
    import csv
    import json

    from adrl.errors import ConfigError
    from adrl.trial.run_dir import train_in_dir

    cfg = config(total_steps=400)
    out = tmp_path / "run"
    records = train_in_dir(cfg, out, seeds=(3, 4))
    for seed, mine in zip((3, 4), records, strict=True):
        d = out / f"seed{seed}"
        meta = json.loads((d / "config.json").read_text())
        assert meta["block"] == [3, 4] and meta["config"]["seed"] == seed
        assert meta["device"] == "cpu"
        rows = list(csv.DictReader((d / "evals.csv").open()))
        assert [int(r["step"]) for r in rows] == [r.step for r in mine] == [200, 400]
        assert [float(r["return_mean"]) for r in rows] == pytest.approx(
            [r.return_mean for r in mine])
        assert (d / "tb").is_dir()
    assert (out / "checkpoint" / "trial.pt").exists()  # the block's checkpoint
    assert not (out / "config.json").exists()  # out itself is no run directory
    again = train_in_dir(cfg, out, seeds=(3, 4))  # the same config may rerun
    assert [_same(m) for m in again] == [_same(m) for m in records]
    # Another config in one seed's directory: refused, naming it, before any compute.
    from adrl.trial.run_dir import run_metadata

    other = tmp_path / "other"
    (other / "seed4").mkdir(parents=True)
    (other / "seed4" / "config.json").write_text(
        json.dumps(run_metadata(cfg.replace(seed=4, noise=0.2))))
    with pytest.raises(ConfigError, match=r"seed4 holds a run with a different config.*noise"):
        train_in_dir(cfg, other, seeds=(3, 4))
    assert not (other / "seed3").exists() and not (other / "seed4" / "evals.csv").exists()


def test_cli_trains_a_block_of_seeds(tmp_path, capsys) -> None:
    from adrl.cli import main

    out = tmp_path / "run"
    args = ["train", "--algo", "random", "--env", "CartPole-v1", "--delay", "2", "--steps",
            "300", "--eval-interval", "150", "--eval-episodes", "1", "--out", str(out),
            "--quiet"]
    assert main([*args, "--seeds", "0,1"]) == 0
    printed = capsys.readouterr().out
    for seed in (0, 1):
        assert f"seed {seed}: final eval return" in printed
        assert len((out / f"seed{seed}" / "evals.csv").read_text().splitlines()) == 3
    (alone,) = run_trial(TrialConfig(algo="random", env="CartPole-v1", delay=2, seed=1,
                                     total_steps=300, eval_interval=150, eval_episodes=1))
    import csv

    rows = list(csv.DictReader((out / "seed1" / "evals.csv").open()))
    assert [float(r["return_mean"]) for r in rows] == [r.return_mean for r in alone]


@pytest.mark.parametrize(("flag", "value"), [("--seeds", "1,1"), ("--seeds", "x"),
                                             ("--seeds", "-1,2"), ("--device", "cuda:7"),
                                             ("--device", "tpu")])
def test_cli_refuses_bad_seeds_and_devices_before_any_compute(tmp_path, capsys, monkeypatch,
                                                               flag, value) -> None:
    import torch

    import adrl.trial
    from adrl.cli import main

    if value == "cuda:7" and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")

    def no_compute(*args, **kwargs):
        raise AssertionError("a trial started")

    monkeypatch.setattr(adrl.trial.Trial, "__init__", no_compute)
    out = tmp_path / "run"
    code = main(["train", "--algo", "random", "--env", "CartPole-v1", "--delay", "2",
                 "--steps", "300", "--out", str(out), "--quiet", f"{flag}={value}"])
    assert code == 2
    err = capsys.readouterr().err
    assert flag in err and "error" in err
    assert not out.exists()


def test_a_single_run_and_a_block_never_share_a_run_directory(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Each directory holds one checkpoint: a block refuses a single run's directory and a
    single run refuses a block's, before any compute."""
    from adrl.trial.run_dir import train_in_dir

    cfg = TrialConfig(algo="random", env="CartPole-v1", delay=1, seed=0, total_steps=20,
                      eval_interval=20, eval_episodes=1)
    train_in_dir(cfg, tmp_path / "one")
    with pytest.raises(ConfigError, match="single-seed run"):
        train_in_dir(cfg, tmp_path / "one", seeds=(0, 1))
    train_in_dir(cfg, tmp_path / "block", seeds=(0, 1))
    with pytest.raises(ConfigError, match="block of seeds"):
        train_in_dir(cfg, tmp_path / "block")


# ----------------------------------------------------------------------------- resume contract
# Tiny settings for every registered algorithm (each takes the keys its Hyperparams has).
TINY = {"hidden": (8,), "batch_size": 8, "learning_starts": 40, "buffer_size": 500,
        "train_freq": 2, "target_update_freq": 40, "dagger_steps": 50,
        "imitation_hidden": (8,), "imitation_batch_size": 8, "embedding_dim": 8, "kl_freq": 40,
        "n_layers": 1}
RESUME_ENV = {"tabular": "toy-tradeoff", "discrete": "CartPole-v1", "continuous": "Pendulum-v1"}


def _tiny_config(algo: str) -> TrialConfig:
    from adrl.algos import ALGOS
    from adrl.sweep.spec import hyperparam_names

    spec = ALGOS[algo]
    env = RESUME_ENV["tabular" if spec.tabular else sorted(spec.actions)[-1]]
    names = hyperparam_names(algo)
    return TrialConfig(algo=algo, env=env, delay=3, aux_delay=1 if spec.uses_aux_delay else None,
                       seed=2, total_steps=160, eval_interval=80, eval_episodes=1,
                       hparams={k: v for k, v in TINY.items() if k in names})


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("algo", __import__("adrl.algos").algos.ALGOS)
def test_every_algorithm_keeps_the_resume_contract(algo, tmp_path) -> None:
    """tests/resume_contract.py: the whole block comes back, resuming is deterministic, and
    the records before the save are the uninterrupted run's — for every registered
    algorithm, in a block of two seeds, saved mid-run (after learning started)."""
    from tests.resume_contract import check_resume

    resumed = check_resume(_tiny_config(algo), (2, 5), 80, tmp_path / "ckpt")
    assert [[r[0] for r in mine] for mine in resumed] == [[80, 160]] * 2


def test_the_resume_check_catches_an_agent_that_forgets_a_stream(tmp_path, monkeypatch) -> None:
    """A broken copy: an agent whose ``load_state_dict`` leaves its generators where a fresh
    build put them is reported (its restored state is not the saved one)."""
    from adrl.agents import a_dqn
    from tests.resume_contract import check_resume

    original = a_dqn.ADQNAgent.load_state_dict

    def forgetful(self, state):  # type: ignore[no-untyped-def]
        original(self, {**state, "rngs": [r.bit_generator.state for r in self.rngs]})

    monkeypatch.setattr(a_dqn.ADQNAgent, "load_state_dict", forgetful)
    with pytest.raises(AssertionError):
        check_resume(_tiny_config("a-dqn"), (2, 5), 80, tmp_path / "ckpt")


_NO_TORCH = """
import sys
from adrl.config import TrialConfig
from adrl.trial import Trial
cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                  total_steps=400, eval_interval=200, eval_episodes=1)
trial = Trial(cfg, (0, 1))
trial.run(stop_at=200)
trial.save(sys.argv[1])
again = Trial.restore(cfg, sys.argv[1], (0, 1))
again.run()
print("torch" in sys.modules, again.records[0][-1].return_mean)
"""


@pytest.mark.smoke
def test_a_tabular_block_trains_saves_and_restores_without_importing_torch(tmp_path):
    # The tabular learners are numpy only: a race worker running them must not pay torch's
    # import (~2 s a worker), for threads, the device or the checkpoint file.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _NO_TORCH, str(tmp_path / "ck")],
                         capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "False"
    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=400, eval_interval=200, eval_episodes=1)
    block = Trial(cfg, (0, 1))  # the same block, saved and restored at the same step here
    block.run(stop_at=200)
    block.save(tmp_path / "here")
    block = Trial.restore(cfg, tmp_path / "here", (0, 1))
    block.run()
    assert float(out[1]) == block.records[0][-1].return_mean


def test_a_tabular_checkpoint_written_by_torch_still_restores(tmp_path):
    # Checkpoints of tabular blocks were torch.save files before they became plain pickles.
    import pickle

    import torch

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=400, eval_interval=200, eval_episodes=1)
    trial = Trial(cfg, (0, 1))
    trial.run(stop_at=200)
    trial.save(tmp_path / "new")
    trial.save(tmp_path / "old")
    with (tmp_path / "old" / "trial.pt").open("rb") as f:
        blob = pickle.load(f)  # the new format is a plain pickle
    torch.save(blob, tmp_path / "old" / "trial.pt")  # as the old format wrote it
    runs = [Trial.restore(cfg, tmp_path / d, (0, 1)) for d in ("new", "old")]
    assert [r.step for r in runs] == [200, 200]
    for r in runs:
        r.run()
    (a, b) = ([(e.step, e.return_mean, e.metrics) for e in r.records[1]] for r in runs)
    assert a == b and len(a) == 2
