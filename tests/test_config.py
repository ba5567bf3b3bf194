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


# ------------------------------------------------------------------ the behaviour rule's default
def test_behaviour_default_is_delayed_for_ad_sac_and_paper_for_the_other_ad_agents():
    """docs/sac.md ("Behaviour while training") and README: `delayed` is AD-SAC's default,
    AD-DQN and AD-QL keep `paper`; an explicit rule is kept; the resolved rule is recorded."""
    from adrl.algos import ALGOS, BEHAVIORS

    sac = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=3, aux_delay=0, seed=0,
                      total_steps=6000)
    dqn = TrialConfig(algo="ad-dqn", env="CartPole-v1", delay=3, aux_delay=0, seed=0,
                      total_steps=20_000)
    ql = TrialConfig(algo="ad-ql", env="toy-tradeoff", delay=5, aux_delay=3, seed=0,
                     total_steps=100)
    assert (sac.behavior, dqn.behavior, ql.behavior) == ("delayed", "paper", "paper")
    assert sac.replace(behavior="paper").behavior == "paper"
    assert sac.to_dict()["behavior"] == "delayed"
    assert TrialConfig.from_dict(sac.to_dict()) == sac
    assert {a: s.behavior for a, s in ALGOS.items() if s.behavior != "paper"} == {
        "ad-sac": "delayed"}
    assert all(s.behavior in BEHAVIORS for s in ALGOS.values())


def test_the_docs_state_the_behaviour_defaults():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sac = " ".join((root / "docs" / "sac.md").read_text().split())
    assert "`delayed` (**the default for `ad-sac`**)" in sac
    readme = " ".join((root / "README.md").read_text().split())
    assert "`delayed` for `ad-sac`" in readme and "`paper` for `ad-dqn` and `ad-ql`" in readme
    dqn = " ".join((root / "docs" / "dqn.md").read_text().split())
    assert "`paper` (AD-DQN's default" in dqn


def test_adrl_train_without_behavior_uses_the_algorithms_default():
    from adrl.cli import build_parser

    args = build_parser().parse_args(["train", "--algo", "ad-sac", "--env", "Pendulum-v1",
                                      "--delay", "3", "--steps", "10", "--out", "x"])
    assert args.behavior is None  # TrialConfig resolves it (the test above)


def test_a_spec_without_behavior_gives_each_algorithm_its_default():
    from adrl.sweep.spec import parse_spec

    raw = {"name": "t", "algos": ["ad-sac", "a-sac"], "envs": ["Pendulum-v1"], "delays": [3],
           "aux_delays": [0], "profile": "smoke", "hparams": {"learning_starts": 100}}
    spec = parse_spec(raw)
    assert spec.behavior is None
    rules = {g.algo: spec.trial_config(g, 0 if g.algo == "ad-sac" else None, 0).behavior
             for g in spec.groups}
    assert rules == {"ad-sac": "delayed", "a-sac": "paper"}
    assert spec.identity()["behavior"] == {"ad-sac": "delayed", "a-sac": "paper"}
    assert parse_spec({**raw, "behavior": "paper"}).identity()["behavior"] == "paper"
    # A one-rule sweep keeps the identity it had when every default was "paper".
    toy = parse_spec({"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
                      "profile": "smoke"})
    assert toy.identity()["behavior"] == "paper"
    with pytest.raises(ConfigError, match="behavior='greedy'"):
        parse_spec({**raw, "behavior": "greedy"})


def test_action_encoding_default_is_onehot_as_documented():
    """docs/dqn.md, "The default, decided on a second task": one-hot stays the default for
    discrete actions (index did not learn faster on CartPole Δ=4)."""
    from pathlib import Path

    cfg = make(env="CartPole-v1")
    assert cfg.action_encoding == "onehot" and "action_encoding" not in cfg.to_dict()
    doc = " ".join((Path(__file__).resolve().parents[1] / "docs" / "dqn.md").read_text().split())
    assert "the default stays `onehot`" in doc
