"""Reading a spec (adrl.sweep.spec.parse): YAML, profiles and overrides → validated groups."""

from __future__ import annotations

from pathlib import Path

import pytest

from adrl.errors import ConfigError
from adrl.sweep.spec import load_spec, parse_aux_delays, parse_spec
from tests.sweep.spec import base_raw, multi_raw

REPO = Path(__file__).resolve().parents[3]


def test_defaults_give_aux_delays_up_to_min_5_and_delay_minus_1():
    spec = parse_spec(base_raw(delays=[3, 10]))
    assert [g.aux_delays for g in spec.groups] == [(0, 1, 2), (0, 1, 2, 3, 4, 5)]
    assert [g.key for g in spec.groups] == ["toy-tradeoff_d3_p0_ad-ql",
                                            "toy-tradeoff_d10_p0_ad-ql"]
    assert spec.sampler == "grid"
    # grid: one trial per candidate of each group (a group's own grid, not the first's)
    assert [spec.samples(g) for g in spec.groups] == [3, 6]
    assert spec.seeds == (0, 1)  # smoke default: 2 seeds
    assert spec.pruner == "race" and spec.race.seeds_min == spec.race.seeds_max == 2


def test_aux_delay_forms_and_groups_are_env_delay_noise_products():
    spec = parse_spec(base_raw(envs=["toy-tradeoff", "toy-stochastic"], noises=[0.0, 0.1],
                            aux_delays="1..3"))
    assert len(spec.groups) == 4
    assert {g.aux_delays for g in spec.groups} == {(1, 2, 3)}
    assert parse_spec(base_raw(aux_delays=[4, 0, 2])).groups[0].aux_delays == (0, 2, 4)
    assert parse_spec(base_raw(aux_delays={"start": 0, "stop": 5, "step": 2})).groups[0] \
        .aux_delays == (0, 2, 4)
    assert parse_aux_delays("0,2") == [0, 2]
    assert parse_aux_delays("0..4") == "0..4"


def test_profile_budget_and_its_hparams_win_over_the_fixed_ones():
    spec = parse_spec(base_raw(hparams={"learning_starts": 5, "epsilon": 0.2},
                            profiles={"smoke": {"total_steps": 300, "eval_interval": 100,
                                                "seeds": [3, 7],
                                                "hparams": {"learning_starts": 1}}}))
    assert spec.budget.total_steps == 300 and spec.budget.eval_interval == 100
    assert spec.seeds == (3, 7)
    assert dict(spec.hparams) == {"learning_starts": 1, "epsilon": 0.2}
    cfg = spec.trial_config(spec.groups[0], 2, 7)
    assert (cfg.aux_delay, cfg.seed, cfg.total_steps, cfg.hparams.learning_starts) == (2, 7, 300, 1)


def test_search_switches_the_sampler_to_tpe():
    spec = parse_spec(base_raw(search={"lr": {"type": "loguniform", "low": 0.01, "high": 0.5}},
                            num_samples=7))
    assert spec.sampler == "tpe" and spec.num_samples == 7
    assert spec.search[0].name == "lr"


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


def test_shipped_acrobot_spec_uses_index_actions_and_the_cli_overrides_it():
    from adrl.cli import build_parser
    from adrl.sweep.command import resolve

    args = build_parser().parse_args(["sweep", "--spec", "acrobot", "--profile", "smoke"])
    assert resolve(args)[0].action_encoding == "index"
    args = build_parser().parse_args(["sweep", "--spec", "acrobot", "--profile", "smoke",
                                      "--action-encoding", "onehot"])
    assert resolve(args)[0].action_encoding == "onehot"


def test_algos_make_one_group_each_with_the_grid_for_ad_algorithms_only():
    spec = parse_spec(multi_raw(aux_delays=[0, 2]))
    assert spec.algos == ("ad-ql", "a-ql", "random")
    assert [(g.algo, g.aux_delays) for g in spec.groups] == [
        ("ad-ql", (0, 2)), ("a-ql", (None,)), ("random", (None,))]
    assert [spec.samples(g) for g in spec.groups] == [2, 1, 1]
    assert len({g.key for g in spec.groups}) == 3


def test_the_algo_override_narrows_a_several_algorithm_spec():
    spec = parse_spec(multi_raw(), overrides={"algo": "a-ql"})
    assert spec.algos == ("a-ql",) and [g.aux_delays for g in spec.groups] == [(None,)]


@pytest.mark.parametrize(("changes", "first"), [
    ({"typo_key": 1, "algo": "ppo"}, "'typo_key' is unknown"),
    ({"algo": "ppo", "envs": []}, "'algo': 'ppo' is unknown"),
    ({"envs": [], "profile": "huge"}, "'envs' is empty"),
    ({"profile": "huge", "hparams": 3}, "'profile': 'huge' is unknown"),
    ({"hparams": 3, "aux_delays": [9]}, "'hparams' must be a mapping"),
    ({"aux_delays": [9], "sampler": "cmaes"}, "'aux_delays': Δτ=9 must be < delay=5"),
    ({"sampler": "cmaes", "pruner": {"type": "oracle"}}, "'sampler.type'"),
    ({"pruner": {"type": "oracle"}, "score": {"k": 1}}, "'pruner.type'"),
    ({"score": {"k": 1}, "name": "a b"}, "'score' must be a mapping"),
    ({"name": "a b", "device": "gpu"}, "'name'='a b'"),
    ({"device": "gpu", "confirm_seeds": -1}, "'device'='gpu'"),
])
def test_a_spec_with_several_problems_reports_the_first_one_read(changes, first):
    """The steps read the keys in one fixed order, so the same problem always comes first."""
    with pytest.raises(ConfigError, match=first):
        parse_spec(base_raw(**changes))
