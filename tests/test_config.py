"""TrialConfig: every invalid input fails at construction with a one-line message naming it."""

from __future__ import annotations

import pytest

from adrl.config import TrialConfig
from adrl.errors import ConfigError


def make(**kw):
    base = {"algo": "random", "env": "Pendulum-v1", "delay": 3, "seed": 0, "total_steps": 100}
    base.update(kw)
    return TrialConfig(**base)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"env": "NoSuchEnv-v0"}, "env='NoSuchEnv-v0'"),
        ({"delay": -1}, "delay=-1 must be an integer >= 0"),
        ({"noise": 1.5}, r"noise=1.5 must be in \[0, 1\]"),
        ({"noise": -0.1}, "noise=-0.1"),
        ({"algo": "nope"}, "algo='nope' is unknown"),
        ({"total_steps": 0}, "total_steps=0"),
        ({"seed": -3}, "seed=-3"),
        ({"behavior": "greedy"}, "behavior='greedy'"),
        ({"aux_delay": 1}, "aux_delay=1 is only used by AD algorithms"),
        ({"delay": True}, "delay=True"),
        ({"hparams": {"nope": 1}}, "hyper-parameter 'nope'"),
    ],
)
def test_invalid_fields_are_named(changes, message) -> None:
    with pytest.raises(ConfigError, match=message):
        make(**changes)


def test_resolved_config_round_trips() -> None:
    cfg = make(noise=0.1, eval_interval=10)
    again = TrialConfig.from_dict(cfg.to_dict())
    assert again == cfg
    assert cfg.to_dict()["hparams"] == {"learning_starts": 0}
    assert cfg.effective_delay == 3


def test_config_is_frozen() -> None:
    cfg = make()
    with pytest.raises(AttributeError):
        cfg.delay = 4  # type: ignore[misc]


def test_from_dict_refuses_unknown_keys() -> None:
    with pytest.raises(ConfigError, match="'colour'"):
        TrialConfig.from_dict({**make().to_dict(), "colour": "red"})


def test_env_kwargs_reach_the_env_and_are_checked_before_any_compute():
    from adrl.config import TrialConfig, parse_env_kwargs
    from adrl.errors import ConfigError
    from adrl.trial import Trial

    cfg = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                      total_steps=100, env_kwargs={"q": 0.3})
    trial = Trial(cfg, seeds=(0, 1))
    assert [e.unwrapped.q for e in (*trial.envs, *trial.eval_envs)] == [0.3] * 4
    assert cfg.to_dict()["env_kwargs"] == {"q": 0.3}
    assert TrialConfig.from_dict(cfg.to_dict()) == cfg
    plain = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                        total_steps=100)
    assert "env_kwargs" not in plain.to_dict()  # configs written before the field still match
    assert Trial(plain).envs[0].unwrapped.q == 0.1
    with pytest.raises(ConfigError, match=r"env_kwargs .*'qq'"):
        TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                    total_steps=100, env_kwargs={"qq": 0.3})
    with pytest.raises(ConfigError, match=r"env_kwargs.q=.* must be a number"):
        TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                    total_steps=100, env_kwargs={"q": [0.3]})
    assert parse_env_kwargs(["q=0.3", "horizon=50,gamma=0.9"]) == {
        "q": 0.3, "horizon": 50, "gamma": 0.9}
    with pytest.raises(ConfigError, match="NAME=VALUE"):
        parse_env_kwargs(["q"])


def test_action_encoding_is_validated_and_enters_identity() -> None:
    with pytest.raises(ConfigError, match="action_encoding=index needs Discrete actions"):
        make(action_encoding="index")  # Pendulum-v1: Box actions
    with pytest.raises(ConfigError, match="action_encoding='binary' must be one of"):
        make(env="Acrobot-v1", action_encoding="binary")
    onehot = make(env="Acrobot-v1")
    index = make(env="Acrobot-v1", action_encoding="index")
    assert "action_encoding" not in onehot.to_dict()  # default: earlier identities unchanged
    assert index.to_dict()["action_encoding"] == "index" and index != onehot
    assert TrialConfig.from_dict(index.to_dict()) == index
