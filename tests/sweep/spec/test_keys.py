"""The key readers (adrl.sweep.spec.keys): every bad spec fails naming its key, on one line."""

from __future__ import annotations

import pytest

from adrl.errors import ConfigError
from adrl.sweep.spec import parse_spec
from tests.sweep.spec import base_raw, multi_raw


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
        parse_spec(base_raw(**changes))
    assert key in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("missing", ["algo", "envs", "delays"])
def test_missing_required_key(missing):
    raw = base_raw()
    del raw[missing]
    with pytest.raises(ConfigError, match=f"'{missing}' is missing"):
        parse_spec(raw)


def test_device_and_resources_default_parse_and_are_checked_naming_the_key():
    spec = parse_spec(base_raw())
    assert spec.device == "cpu" and dict(spec.resources) == {"cpu": 1.0}
    spec = parse_spec(base_raw(device="cuda:0", resources={"cpu": 2, "gpu": 0.25}))
    assert spec.device == "cuda:0" and dict(spec.resources) == {"cpu": 2.0, "gpu": 0.25}
    assert dict(parse_spec(base_raw(resources={"gpu": 0.5})).resources) == {"cpu": 1.0, "gpu": 0.5}
    for device in ("auto", "cpu", "cuda", "cuda:3"):  # checked for form only, not for a GPU
        assert parse_spec(base_raw(device=device)).device == device
    for bad, key in [({"device": "gpu"}, "'device'"), ({"device": "cuda:x"}, "'device'"),
                     ({"resources": {"gpu": -1}}, "'resources.gpu'"),
                     ({"resources": {"cpu": 0}}, "'resources.cpu'"),
                     ({"resources": {"cpu": True}}, "'resources.cpu'"),
                     ({"resources": {"gpu": "half"}}, "'resources.gpu'"),
                     ({"resources": {"tpu": 1}}, "'resources'"),
                     ({"resources": [1, 0.5]}, "'resources'")]:
        with pytest.raises(ConfigError, match=f"spec key {key}"):
            parse_spec(base_raw(**bad))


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
        parse_spec(multi_raw(**changes))


def test_algo_and_algos_together_are_refused():
    with pytest.raises(ConfigError, match="'algo' and 'algos' are both set"):
        parse_spec(base_raw(algos=["a-ql"]))
