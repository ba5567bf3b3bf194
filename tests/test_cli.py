"""``adrl train``: output files, refusal to overwrite another config, one-line errors."""

from __future__ import annotations

import csv
import json

from adrl.cli import main
from adrl.trial.loop import EVAL_COLUMNS


def train(out, *extra: str) -> int:
    return main(["train", "--algo", "random", "--env", "Pendulum-v1", "--delay", "2",
                 "--steps", "400", "--eval-interval", "200", "--eval-episodes", "1",
                 "--out", str(out), "--quiet", *extra])


def test_train_writes_config_evals_and_checkpoint(tmp_path) -> None:
    assert train(tmp_path / "run") == 0
    meta = json.loads((tmp_path / "run" / "config.json").read_text())
    assert meta["config"]["delay"] == 2 and meta["config"]["algo"] == "random"
    assert set(meta["provenance"]["versions"]) >= {"adrl", "gymnasium", "mujoco", "torch"}
    assert "padding" in meta["delay_semantics"]
    rows = list(csv.DictReader((tmp_path / "run" / "evals.csv").open()))
    assert [int(r["step"]) for r in rows] == [200, 400]
    assert list(rows[0]) == list(EVAL_COLUMNS)
    assert (tmp_path / "run" / "checkpoint" / "trial.pt").exists()


def test_same_config_may_rerun_other_config_is_refused(tmp_path, capsys) -> None:
    assert train(tmp_path / "run") == 0
    assert train(tmp_path / "run") == 0
    assert train(tmp_path / "run", "--seed", "5") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different config" in err[0] and "seed" in err[0]


def test_bad_input_is_one_line_before_compute(tmp_path, capsys) -> None:
    code = main(["train", "--algo", "random", "--env", "Pendulum-v1", "--delay", "2",
                 "--noise", "2", "--steps", "10", "--out", str(tmp_path / "x")])
    assert code == 2
    assert capsys.readouterr().err.strip() == "adrl: error: noise=2.0 must be in [0, 1]"
    assert not (tmp_path / "x").exists()


def test_set_overrides_are_typed(tmp_path, capsys) -> None:
    assert train(tmp_path / "r", "--set", "learning_starts=abc") == 2
    assert "learning_starts='abc' must be of type int" in capsys.readouterr().err


def test_train_with_index_action_encoding(tmp_path) -> None:
    from adrl.config import TrialConfig
    from adrl.trial import Trial

    out = tmp_path / "run"
    assert main(["train", "--algo", "ad-dqn", "--env", "Acrobot-v1", "--delay", "3",
                 "--action-encoding", "index", "--steps", "300", "--eval-interval", "300",
                 "--eval-episodes", "1", "--set", "learning_starts=100",
                 "--set", "batch_size=8", "--set", "hidden=16",
                 "--out", str(out), "--quiet"]) == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["config"]["action_encoding"] == "index"
    assert meta["delay_semantics"]["action_encoding"] == "index"
    trial = Trial(TrialConfig.from_dict(meta["config"]))
    assert trial.spaces.action_dim == 1 and trial.spaces.n_actions == 3
    assert trial.envs[0].observation_space.shape == (6 + 3 * 1,)
    weight = trial.agent.q.net[0].weight  # type: ignore[attr-defined]  # (K, in, out)
    assert tuple(weight.shape) == (1, 6 + 3 * 1, 16)
