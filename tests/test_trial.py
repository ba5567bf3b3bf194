"""The trial runner end to end with the random agent: records, reproducibility, resume."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.config import TrialConfig
from adrl.trial import Trial, run_trial


def config(**kw) -> TrialConfig:
    base = {"algo": "random", "env": "CartPole-v1", "delay": 4, "seed": 3, "total_steps": 600,
            "eval_interval": 200, "eval_episodes": 2, "noise": 0.1}
    base.update(kw)
    return TrialConfig(**base)


def test_evaluates_on_schedule_and_at_the_end() -> None:
    seen = []
    records = run_trial(config(total_steps=500), lambda r, t: seen.append(r.step))
    assert [r.step for r in records] == seen == [200, 400, 500]
    for r in records:
        assert r.return_count == 2 and r.return_mean > 0 and r.env_steps_per_s > 0


def test_same_seed_same_records_different_seed_differs() -> None:
    a = [(r.step, r.return_mean) for r in run_trial(config())]
    b = [(r.step, r.return_mean) for r in run_trial(config())]
    c = [(r.step, r.return_mean) for r in run_trial(config(seed=4))]
    assert a == b
    assert a != c


def test_replay_holds_the_raw_trajectory() -> None:
    trial = Trial(config(total_steps=300))
    trial.run()
    replay = trial.replay
    rows = np.arange(replay.oldest, replay.total)
    steps = int((~replay.is_end[rows % replay.capacity]).sum())
    assert steps == 300  # one row per env step, plus one end row per finished episode
    assert int(replay.is_end.sum()) == trial.episode


def test_resume_continues_from_checkpoint(tmp_path) -> None:
    cfg = config(total_steps=600)
    ckpt = tmp_path / "ckpt"

    class Stop(Exception):
        pass

    def save_then_crash(record, trial):
        trial.save(ckpt)
        if record.step == 400:
            raise Stop

    with pytest.raises(Stop):
        run_trial(cfg, save_then_crash)
    resumed = run_trial(cfg, resume_from=ckpt)
    assert [r.step for r in resumed] == [200, 400, 600]
    fresh = run_trial(cfg)
    # Evaluations before the interruption are restored exactly.
    assert [r.return_mean for r in resumed[:2]] == [r.return_mean for r in fresh[:2]]


def test_restore_refuses_other_config(tmp_path) -> None:
    trial = Trial(config(total_steps=200))
    trial.run()
    trial.save(tmp_path / "c")
    with pytest.raises(ValueError, match="different config"):
        Trial.restore(config(total_steps=200, seed=9), tmp_path / "c")


def test_train_in_dir_writes_every_diagnostic_to_evals_csv_and_tensorboard(tmp_path) -> None:
    import csv

    from adrl.tb import read_scalars
    from adrl.trial import EVAL_COLUMNS, train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=600, eval_interval=200, eval_episodes=1)
    records = train_in_dir(cfg, tmp_path / "run")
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

    from adrl.trial import CsvEvalSink, EvalRecord

    sink = CsvEvalSink(tmp_path / "evals.csv")
    sink(EvalRecord(1, 0.0, 0.0, 1, 0.0, 0.0, {"eps": 1.0}), None)  # type: ignore[arg-type]
    sink(EvalRecord(2, 1.0, 0.0, 1, 0.0, 0.0, {"eps": 0.5, "loss": 2.0}), None)  # type: ignore[arg-type]
    rows = list(csv.DictReader((tmp_path / "evals.csv").open()))
    assert [r["loss"] for r in rows] == ["", "2.0"] and [r["eps"] for r in rows] == ["1.0", "0.5"]


def test_a_nan_diagnostic_raises_before_anything_is_written(tmp_path) -> None:
    import csv

    from adrl.errors import DivergenceError
    from adrl.trial import train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=3, aux_delay=1, seed=0,
                      total_steps=600, eval_interval=200, eval_episodes=1)
    real = Trial.__init__

    def poisoned(self: Trial, config: TrialConfig) -> None:
        real(self, config)
        calls = {"n": 0}
        metrics = self.agent.metrics

        def bad() -> dict[str, float]:
            calls["n"] += 1
            out = dict(metrics())
            if calls["n"] >= 2:  # the second evaluation diverges
                out["td_abs"] = float("nan")
            return out
        self.agent.metrics = bad  # type: ignore[method-assign]

    import unittest.mock

    with unittest.mock.patch.object(Trial, "__init__", poisoned), \
            pytest.raises(DivergenceError, match="td_abs"):
        train_in_dir(cfg, tmp_path / "run")
    rows = list(csv.DictReader((tmp_path / "run" / "evals.csv").open()))
    assert [int(r["step"]) for r in rows] == [200]  # the diverged evaluation never got in
    from adrl.tb import read_scalars

    assert [s for s, _ in read_scalars(tmp_path / "run" / "tb")["eval/return_mean"]] == [200]


def test_random_delay_evaluation_is_stored_beside_the_constant_one(tmp_path) -> None:
    import csv

    from adrl.envs import RandomDelay
    from adrl.errors import ConfigError
    from adrl.trial import train_in_dir

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=4, aux_delay=2, seed=0,
                      total_steps=400, eval_interval=200, eval_episodes=3, eval_delay="random")
    trial = Trial(cfg)
    assert isinstance(trial.random_eval_env, RandomDelay)
    assert not isinstance(trial.eval_env, RandomDelay) and not isinstance(trial.env, RandomDelay)
    # Same start states and noise per episode: with every delay maximal (p_max = 1) the
    # random-delay evaluation is the constant one, return for return.
    trial.random_eval_env.p_max = 1.0  # type: ignore[union-attr]
    side = trial._side_episodes(trial.random_eval_env)  # type: ignore[arg-type]
    np.testing.assert_array_equal(side, trial._episodes(trial.eval_env))
    records = train_in_dir(cfg, tmp_path / "run")
    assert all(np.isfinite(r.random_return_mean) for r in records)
    rows = list(csv.DictReader((tmp_path / "run" / "evals.csv").open()))
    assert [float(r["random_return_mean"]) for r in rows] == pytest.approx(
        [r.random_return_mean for r in records])
    plain = run_trial(cfg.replace(eval_delay="constant"))
    assert all(np.isnan(r.random_return_mean) for r in plain)
    assert [r.return_mean for r in plain] == [r.return_mean for r in records]
    with pytest.raises(ConfigError, match="eval_delay=random needs a delayed task"):
        TrialConfig(algo="dqn", env="Acrobot-v1", delay=4, seed=0, total_steps=2000,
                    eval_delay="random")
    with pytest.raises(ConfigError, match="train_delay='sometimes' must be one of"):
        cfg.replace(train_delay="sometimes")


def test_random_delay_training_acts_without_an_unarrived_aux_view() -> None:
    from adrl.envs import RandomDelay
    from adrl.errors import ConfigError

    with pytest.raises(ConfigError, match="is tabular"):
        TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=4, aux_delay=2, seed=0,
                    total_steps=300, train_delay="random")
    cfg = TrialConfig(algo="ad-dqn", env="Acrobot-v1", delay=4, aux_delay=2, seed=0,
                      total_steps=300, eval_interval=300, eval_episodes=1, train_delay="random",
                      hparams={"learning_starts": 100})
    trial = Trial(cfg)
    assert isinstance(trial.env, RandomDelay)
    seen: list[bool] = []
    act = trial.agent.act

    def spy(x, x_aux, *, explore):
        if explore:
            seen.append(x_aux is None)
        return act(x, x_aux, explore=explore)

    trial.agent.act = spy  # type: ignore[method-assign]
    trial.run()
    # x^τ exists only once s_{t-Δτ} has arrived: sometimes it has not (p = 0.1 per state)
    assert len(seen) == 300 and 0 < sum(seen) < 300


def test_ad_sac_acts_with_pi_alone_when_the_aux_view_has_not_arrived() -> None:
    import torch

    cfg = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=3, aux_delay=1, seed=0,
                      total_steps=200, eval_interval=200, eval_episodes=1,
                      hparams={"learning_starts": 10})
    trial = Trial(cfg)
    agent = trial.agent
    agent.step = 50  # past the warm-up: the behaviour rule applies
    x = np.linspace(-1, 1, trial.env.observation_space.shape[0]).astype(np.float32)
    state = agent.gen.get_state()
    with_none = agent.act(x, None, explore=True)
    agent.gen.set_state(state)
    agent.behavior = "delayed"
    delayed = agent.act(x, None, explore=True)
    np.testing.assert_array_equal(with_none, delayed)  # π's own sample, same noise
    agent.gen.set_state(state)
    agent.behavior = "paper"
    x_aux = np.zeros(trial.env.view_space(1).shape[0], np.float32)
    assert agent.act(x, x_aux, explore=True).shape == delayed.shape  # the rule still runs
    assert torch.is_tensor(agent.gen.get_state())
