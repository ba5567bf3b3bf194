"""The frozen design (adrl.sweep.spec.design): trial configs, race settings and the identity
derived from a parsed spec."""

from __future__ import annotations

import pytest

from adrl.errors import ConfigError
from adrl.sweep.spec import parse_spec
from tests.sweep.spec import base_raw, multi_raw


def test_identity_ignores_name_but_not_the_design():
    a = parse_spec(base_raw())
    assert parse_spec(base_raw(name="other")).identity() == a.identity()
    assert parse_spec(base_raw(aux_delays=[0, 1])).identity() != a.identity()
    assert parse_spec(base_raw(seeds=3)).identity() != a.identity()


def test_env_kwargs_reach_every_trial_config_and_the_identity():
    spec = parse_spec({**base_raw(), "env_kwargs": {"q": 0.3}})
    cfg = spec.trial_config(spec.groups[0], 1, 0)
    assert cfg.env_kwargs == {"q": 0.3}
    assert spec.identity()["env_kwargs"] == {"q": 0.3}
    assert parse_spec(base_raw()).identity()["env_kwargs"] == {}
    with pytest.raises(ConfigError, match="env_kwargs"):
        parse_spec({**base_raw(), "env_kwargs": {"qq": 0.3}})
    with pytest.raises(ConfigError, match="'env_kwargs' must map"):
        parse_spec({**base_raw(), "env_kwargs": [1]})


def test_device_and_resources_do_not_enter_the_identity():
    """Where trials run is not what they compute: a sweep resumed on a GPU is the same sweep."""
    a = parse_spec(base_raw())
    b = parse_spec(base_raw(device="cuda", resources={"cpu": 2, "gpu": 0.25}))
    assert b.identity() == a.identity()
    assert "device" not in a.identity() and "resources" not in a.identity()


def test_action_encoding_reaches_every_trial_config_and_the_identity():
    base = {"algo": "ad-dqn", "envs": ["Acrobot-v1"], "delays": [3], "profile": "smoke",
            "hparams": {"learning_starts": 100}}
    onehot = parse_spec(base)
    index = parse_spec({**base, "action_encoding": "index"})
    assert onehot.action_encoding == "onehot" and index.action_encoding == "index"
    group = index.groups[0]
    config = index.trial_config(group, group.aux_delays[0], index.seeds[0])
    assert config.action_encoding == "index"
    assert index.identity()["action_encoding"] == "index"
    assert "action_encoding" not in onehot.identity()  # earlier sweeps keep their identity
    assert parse_spec(base, {"action_encoding": "index"}).identity() == index.identity()
    with pytest.raises(ConfigError, match="action_encoding"):
        parse_spec({**base, "envs": ["Pendulum-v1"], "algo": "ad-sac",
                    "action_encoding": "index"})


def test_shared_hparams_reach_only_the_algorithms_that_have_them():
    spec = parse_spec(multi_raw(hparams={"lr": 0.25, "learning_starts": 7}))
    by_algo = {g.algo: spec.trial_config(g, g.aux_delays[0], 0).hparams for g in spec.groups}
    assert by_algo["ad-ql"].lr == 0.25 and by_algo["a-ql"].lr == 0.25
    assert not hasattr(by_algo["random"], "lr")
    assert {hp.learning_starts for hp in by_algo.values()} == {7}


def test_algo_hparams_win_over_shared_ones_for_their_algorithm_only():
    spec = parse_spec(multi_raw(hparams={"lr": 0.25}, algo_hparams={"a-ql": {"lr": 0.5}}))
    lrs = {g.algo: spec.trial_config(g, g.aux_delays[0], 0).hparams for g in spec.groups}
    assert lrs["a-ql"].lr == 0.5 and lrs["ad-ql"].lr == 0.25
    assert spec.identity()["algo_hparams"] == {"a-ql": {"lr": 0.5}}


def test_a_one_algorithm_spec_keeps_its_identity_keys():
    # sweeps made before `algos` must still resume: no new identity key when unused
    assert "algo_hparams" not in parse_spec(base_raw()).identity()


def test_random_delays_skip_a_comparisons_delay_free_reference_only():
    spec = parse_spec({"name": "t", "algos": ["a-dqn", "dqn"], "envs": ["CartPole-v1"],
                       "delays": [3], "eval_delay": "random", "profile": "smoke",
                       "hparams": {"learning_starts": 100}})
    kinds = {g.algo: spec.trial_config(g, None, 0).eval_delay for g in spec.groups}
    assert kinds == {"a-dqn": "random", "dqn": "constant"}
    with pytest.raises(ConfigError, match="eval_delay=random needs a delayed task"):
        parse_spec({"name": "t", "algo": "dqn", "envs": ["CartPole-v1"], "delays": [3],
                    "eval_delay": "random", "profile": "smoke",
                    "hparams": {"learning_starts": 100}})


def test_epsilon_follows_each_groups_score_scale_unless_given_in_return_units():
    from adrl.tabular.references import toy_references

    # The default: 2 % of delay-free − random, per group (a toy's exact solver here; the
    # paper's references for MuJoCo: 2 % of 5322.74 + 304.29 on HalfCheetah-v4).
    spec = parse_spec(base_raw(delays=[3, 5], noises=[0.0, 0.3]))
    for g in spec.groups:
        rand, opt = toy_references("toy-tradeoff", g.delay, g.noise, {})
        assert spec.race_for(g).epsilon == pytest.approx(0.02 * abs(opt - rand))
    assert len({spec.race_for(g).epsilon for g in spec.groups}) > 1
    cheetah = parse_spec(base_raw(algo="ad-sac", envs=["HalfCheetah-v4"],
                               hparams={"learning_starts": 100},
                               pruner={"type": "race", "epsilon": "1%"}))
    assert cheetah.race_for(cheetah.groups[0]).epsilon == pytest.approx(0.01 * 5627.03)
    # A number is return units for every group; the default on an env without a scale is 0.
    fixed = parse_spec(base_raw(delays=[3, 5], pruner={"type": "race", "epsilon": 1.5}))
    assert {fixed.race_for(g).epsilon for g in fixed.groups} == {1.5}
    pend = parse_spec(base_raw(algo="ad-sac", envs=["Pendulum-v1"],
                               hparams={"learning_starts": 100}))
    assert pend.race_for(pend.groups[0]).epsilon == 0.0
    with pytest.raises(ConfigError, match=r"'pruner\.epsilon'='2%': Pendulum-v1 has no known "
                                          r"score scale"):
        parse_spec(base_raw(algo="ad-sac", envs=["Pendulum-v1"], hparams={"learning_starts": 100},
                         pruner={"type": "race", "epsilon": "2%"}))
    with pytest.raises(ConfigError, match=r"'pruner\.epsilon'='two' must be a number"):
        parse_spec(base_raw(pruner={"type": "race", "epsilon": "two"}))


def test_the_run_only_fields_are_all_the_identity_leaves_out_and_the_docs_name_them():
    import dataclasses
    import re
    from pathlib import Path

    from adrl.sweep.spec import SweepSpec
    from adrl.sweep.spec.design import RUN_ONLY_FIELDS

    spec = parse_spec(base_raw())
    identity = spec.identity()
    assert not set(RUN_ONLY_FIELDS) & set(identity)
    # every other field is in, or left out only while at its default (older sweeps' identity)
    at_default = {"action_encoding", "algo_hparams", "confirm_seeds", "references"}
    fields = {f.name for f in dataclasses.fields(SweepSpec)}
    assert fields - set(identity) - at_default == set(RUN_ONLY_FIELDS)
    page = (Path(__file__).resolve().parents[3] / "docs" / "resume.md").read_text()
    section = page[page.index("**What is the design.**"):]
    named = re.findall(r"`(\w+)`", section[:section.index("fingerprint")])
    assert set(named) == set(RUN_ONLY_FIELDS) | {"seeds_max"}
