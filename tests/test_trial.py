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
