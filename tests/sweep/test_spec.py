"""Sweep specs: YAML → validated groups; every bad spec fails naming its key."""

from __future__ import annotations

from pathlib import Path

import pytest

from adrl.errors import ConfigError
from adrl.sweep.spec import load_spec, parse_aux_delays, parse_spec

REPO = Path(__file__).resolve().parents[2]


def _base(**changes):
    raw = {"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
           "profile": "smoke"}
    raw.update(changes)
    return raw


def test_defaults_give_aux_delays_up_to_min_5_and_delay_minus_1():
    spec = parse_spec(_base(delays=[3, 10]))
    assert [g.aux_delays for g in spec.groups] == [(0, 1, 2), (0, 1, 2, 3, 4, 5)]
    assert [g.key for g in spec.groups] == ["toy-tradeoff_d3_p0_ad-ql",
                                            "toy-tradeoff_d10_p0_ad-ql"]
    assert spec.sampler == "grid"
    # grid: one trial per candidate of each group (a group's own grid, not the first's)
    assert [spec.samples(g) for g in spec.groups] == [3, 6]
    assert spec.seeds == (0, 1)  # smoke default: 2 seeds
    assert spec.pruner == "race" and spec.race.seeds_min == spec.race.seeds_max == 2


def test_aux_delay_forms_and_groups_are_env_delay_noise_products():
    spec = parse_spec(_base(envs=["toy-tradeoff", "toy-stochastic"], noises=[0.0, 0.1],
                            aux_delays="1..3"))
    assert len(spec.groups) == 4
    assert {g.aux_delays for g in spec.groups} == {(1, 2, 3)}
    assert parse_spec(_base(aux_delays=[4, 0, 2])).groups[0].aux_delays == (0, 2, 4)
    assert parse_spec(_base(aux_delays={"start": 0, "stop": 5, "step": 2})).groups[0] \
        .aux_delays == (0, 2, 4)
    assert parse_aux_delays("0,2") == [0, 2]
    assert parse_aux_delays("0..4") == "0..4"


def test_profile_budget_and_its_hparams_win_over_the_fixed_ones():
    spec = parse_spec(_base(hparams={"learning_starts": 5, "epsilon": 0.2},
                            profiles={"smoke": {"total_steps": 300, "eval_interval": 100,
                                                "seeds": [3, 7],
                                                "hparams": {"learning_starts": 1}}}))
    assert spec.budget.total_steps == 300 and spec.budget.eval_interval == 100
    assert spec.seeds == (3, 7)
    assert dict(spec.hparams) == {"learning_starts": 1, "epsilon": 0.2}
    cfg = spec.trial_config(spec.groups[0], 2, 7)
    assert (cfg.aux_delay, cfg.seed, cfg.total_steps, cfg.hparams.learning_starts) == (2, 7, 300, 1)


def test_search_switches_the_sampler_to_tpe():
    spec = parse_spec(_base(search={"lr": {"type": "loguniform", "low": 0.01, "high": 0.5}},
                            num_samples=7))
    assert spec.sampler == "tpe" and spec.num_samples == 7
    assert spec.search[0].name == "lr"


@pytest.mark.parametrize("changes, key", [
    ({"envs": ["NoSuchEnv-v9"]}, "NoSuchEnv-v9"),
    ({"aux_delays": [0, 5]}, "'aux_delays': Δτ=5 must be < delay=5"),
    ({"aux_delays": "0..5"}, "'aux_delays'"),
    ({"envs": []}, "'envs' is empty"),
    ({"pruner": {"type": "oracle"}}, "'pruner.type'"),
    ({"pruner": {"type": "median", "n_warmup": 3}}, "'pruner'"),
    ({"sampler": "cmaes"}, "'sampler.type'"),
    ({"profile": "huge"}, "'profile'"),
    ({"profiles": {"smoke": {"total_step": 10}}}, "'profiles.smoke.total_step'"),
    ({"seeds": 0}, "'seeds'"),
    ({"algo": "ppo"}, "'algo'"),
    ({"hparams": {"no_such": 1}}, "no_such"),
    ({"search": {"lr": {"type": "loguniform", "low": 0, "high": 1}}}, "'search.lr.low'"),
    ({"typo_key": 1}, "'typo_key' is unknown"),
    ({"delays": [0]}, "'delays'"),
])
def test_bad_specs_name_the_key(changes, key):
    with pytest.raises(ConfigError) as err:
        parse_spec(_base(**changes))
    assert key in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("missing", ["algo", "envs", "delays"])
def test_missing_required_key(missing):
    raw = _base()
    del raw[missing]
    with pytest.raises(ConfigError, match=f"'{missing}' is missing"):
        parse_spec(raw)


def test_identity_ignores_name_but_not_the_design():
    a = parse_spec(_base())
    assert parse_spec(_base(name="other")).identity() == a.identity()
    assert parse_spec(_base(aux_delays=[0, 1])).identity() != a.identity()
    assert parse_spec(_base(seeds=3)).identity() != a.identity()


@pytest.mark.parametrize("name", ["toy", "acrobot"])
def test_shipped_specs_load_in_every_profile(name):
    for profile in ("smoke", "quick", "paper"):
        spec = load_spec(REPO / "sweeps" / f"{name}.yaml", {"profile": profile})
        assert spec.groups and spec.budget.profile == profile


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="no such sweep spec"):
        load_spec(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("algo: [unclosed\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_spec(bad)


def test_env_kwargs_reach_every_trial_config_and_the_identity():
    spec = parse_spec({**_base(), "env_kwargs": {"q": 0.3}})
    cfg = spec.trial_config(spec.groups[0], 1, 0)
    assert cfg.env_kwargs == {"q": 0.3}
    assert spec.identity()["env_kwargs"] == {"q": 0.3}
    assert parse_spec(_base()).identity()["env_kwargs"] == {}
    with pytest.raises(ConfigError, match="env_kwargs"):
        parse_spec({**_base(), "env_kwargs": {"qq": 0.3}})
    with pytest.raises(ConfigError, match="'env_kwargs' must map"):
        parse_spec({**_base(), "env_kwargs": [1]})


def test_device_and_resources_default_parse_and_are_checked_naming_the_key():
    spec = parse_spec(_base())
    assert spec.device == "cpu" and dict(spec.resources) == {"cpu": 1.0}
    spec = parse_spec(_base(device="cuda:0", resources={"cpu": 2, "gpu": 0.25}))
    assert spec.device == "cuda:0" and dict(spec.resources) == {"cpu": 2.0, "gpu": 0.25}
    assert dict(parse_spec(_base(resources={"gpu": 0.5})).resources) == {"cpu": 1.0, "gpu": 0.5}
    for device in ("auto", "cpu", "cuda", "cuda:3"):  # checked for form only, not for a GPU
        assert parse_spec(_base(device=device)).device == device
    for bad, key in [({"device": "gpu"}, "'device'"), ({"device": "cuda:x"}, "'device'"),
                     ({"resources": {"gpu": -1}}, "'resources.gpu'"),
                     ({"resources": {"cpu": 0}}, "'resources.cpu'"),
                     ({"resources": {"cpu": True}}, "'resources.cpu'"),
                     ({"resources": {"gpu": "half"}}, "'resources.gpu'"),
                     ({"resources": {"tpu": 1}}, "'resources'"),
                     ({"resources": [1, 0.5]}, "'resources'")]:
        with pytest.raises(ConfigError, match=f"spec key {key}"):
            parse_spec(_base(**bad))


def test_device_and_resources_do_not_enter_the_identity():
    """Where trials run is not what they compute: a sweep resumed on a GPU is the same sweep."""
    a = parse_spec(_base())
    b = parse_spec(_base(device="cuda", resources={"cpu": 2, "gpu": 0.25}))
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


def test_shipped_acrobot_spec_uses_index_actions_and_the_cli_overrides_it():
    from adrl.cli import build_parser
    from adrl.sweep.command import resolve

    args = build_parser().parse_args(["sweep", "--spec", "acrobot", "--profile", "smoke"])
    assert resolve(args)[0].action_encoding == "index"
    args = build_parser().parse_args(["sweep", "--spec", "acrobot", "--profile", "smoke",
                                      "--action-encoding", "onehot"])
    assert resolve(args)[0].action_encoding == "onehot"


# ---------------------------------------------------------------- several algorithms
def _multi(**changes):
    raw = _base(**changes)
    raw.pop("algo")
    raw.setdefault("algos", ["ad-ql", "a-ql", "random"])
    return raw


def test_algos_make_one_group_each_with_the_grid_for_ad_algorithms_only():
    spec = parse_spec(_multi(aux_delays=[0, 2]))
    assert spec.algos == ("ad-ql", "a-ql", "random")
    assert [(g.algo, g.aux_delays) for g in spec.groups] == [
        ("ad-ql", (0, 2)), ("a-ql", (None,)), ("random", (None,))]
    assert [spec.samples(g) for g in spec.groups] == [2, 1, 1]
    assert len({g.key for g in spec.groups}) == 3


def test_shared_hparams_reach_only_the_algorithms_that_have_them():
    spec = parse_spec(_multi(hparams={"lr": 0.25, "learning_starts": 7}))
    by_algo = {g.algo: spec.trial_config(g, g.aux_delays[0], 0).hparams for g in spec.groups}
    assert by_algo["ad-ql"].lr == 0.25 and by_algo["a-ql"].lr == 0.25
    assert not hasattr(by_algo["random"], "lr")
    assert {hp.learning_starts for hp in by_algo.values()} == {7}


def test_algo_hparams_win_over_shared_ones_for_their_algorithm_only():
    spec = parse_spec(_multi(hparams={"lr": 0.25}, algo_hparams={"a-ql": {"lr": 0.5}}))
    lrs = {g.algo: spec.trial_config(g, g.aux_delays[0], 0).hparams for g in spec.groups}
    assert lrs["a-ql"].lr == 0.5 and lrs["ad-ql"].lr == 0.25
    assert spec.identity()["algo_hparams"] == {"a-ql": {"lr": 0.5}}


def test_a_one_algorithm_spec_keeps_its_identity_keys():
    # sweeps made before `algos` must still resume: no new identity key when unused
    assert "algo_hparams" not in parse_spec(_base()).identity()


@pytest.mark.parametrize(("changes", "match"), [
    ({"hparams": {"lrr": 0.1}}, "'lrr' is a hyper-parameter of none of the algos"),
    ({"algo_hparams": {"dqn": {"lr": 0.1}}}, "algo_hparams.dqn': not one of the spec's algos"),
    ({"algo_hparams": {"a-ql": 3}}, "algo_hparams.a-ql' must be a mapping"),
    ({"algo_hparams": {"a-ql": {"lr": -1.0}}}, "algo=a-ql.*lr"),
    ({"algos": ["a-ql", "a-ql"]}, "lists an algorithm twice"),
    ({"algos": ["a-ql", "nope"]}, "'algos': 'nope' is unknown"),
    ({"algos": ["a-ql", "random"], "aux_delays": [0]}, "'aux_delays' is only used by AD"),
    ({"search": {"lr": {"type": "loguniform", "low": 0.01, "high": 0.5}}},
     "'search' needs one 'algo'"),
])
def test_bad_several_algorithm_specs_name_the_key(changes, match):
    with pytest.raises(ConfigError, match=match):
        parse_spec(_multi(**changes))


def test_algo_and_algos_together_are_refused():
    with pytest.raises(ConfigError, match="'algo' and 'algos' are both set"):
        parse_spec(_base(algos=["a-ql"]))


def test_the_algo_override_narrows_a_several_algorithm_spec():
    spec = parse_spec(_multi(), overrides={"algo": "a-ql"})
    assert spec.algos == ("a-ql",) and [g.aux_delays for g in spec.groups] == [(None,)]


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
    spec = parse_spec(_base(delays=[3, 5], noises=[0.0, 0.3]))
    for g in spec.groups:
        rand, opt = toy_references("toy-tradeoff", g.delay, g.noise, {})
        assert spec.race_for(g).epsilon == pytest.approx(0.02 * abs(opt - rand))
    assert len({spec.race_for(g).epsilon for g in spec.groups}) > 1
    cheetah = parse_spec(_base(algo="ad-sac", envs=["HalfCheetah-v4"],
                               hparams={"learning_starts": 100},
                               pruner={"type": "race", "epsilon": "1%"}))
    assert cheetah.race_for(cheetah.groups[0]).epsilon == pytest.approx(0.01 * 5627.03)
    # A number is return units for every group; the default on an env without a scale is 0.
    fixed = parse_spec(_base(delays=[3, 5], pruner={"type": "race", "epsilon": 1.5}))
    assert {fixed.race_for(g).epsilon for g in fixed.groups} == {1.5}
    pend = parse_spec(_base(algo="ad-sac", envs=["Pendulum-v1"], hparams={"learning_starts": 100}))
    assert pend.race_for(pend.groups[0]).epsilon == 0.0
    with pytest.raises(ConfigError, match=r"'pruner\.epsilon'='2%': Pendulum-v1 has no known "
                                          r"score scale"):
        parse_spec(_base(algo="ad-sac", envs=["Pendulum-v1"], hparams={"learning_starts": 100},
                         pruner={"type": "race", "epsilon": "2%"}))
    with pytest.raises(ConfigError, match=r"'pruner\.epsilon'='two' must be a number"):
        parse_spec(_base(pruner={"type": "race", "epsilon": "two"}))
