"""adrl.algos: the registry's facts match what each module provides."""

from __future__ import annotations

import dataclasses
import sys

import pytest

from adrl.algos import ALGOS
from adrl.errors import ConfigError


def test_every_entry_loads_a_module_with_hyperparams_and_build():
    for name, spec in ALGOS.items():
        assert spec.name == name
        module = spec.load()
        assert callable(module.build), name
        assert dataclasses.is_dataclass(module.Hyperparams), name
        assert spec.actions <= {"discrete", "continuous"} and spec.actions, name


def test_flags_are_consistent():
    aux = {n for n, s in ALGOS.items() if s.uses_aux_delay}
    assert aux == {"ad-sac", "ad-dqn", "ad-ql"}
    assert {n for n, s in ALGOS.items() if s.delay_free} == {"sac", "dqn"}
    assert {n for n, s in ALGOS.items() if s.tabular} == {"ad-ql", "a-ql"}
    assert {n for n, s in ALGOS.items() if s.true_state} == {"dida", "vdpo"}
    assert not any(s.delay_free and s.uses_aux_delay for s in ALGOS.values())
    # The trial hands s_t as x_aux to a true_state algorithm: it can have no Δτ view there,
    # and acting on x_t at evaluation needs a delay (not delay-free) and a deep agent.
    assert not any(s.true_state and (s.uses_aux_delay or s.delay_free or s.tabular)
                   for s in ALGOS.values())


def test_batched_says_how_the_module_builds_and_how_a_race_segments_it():
    # One fact, read by the trial (one block agent or PerSeed) and by the race's scheduler (a
    # block, or one segment per seed): a batched module's build takes the block's seeds and
    # device, a per-seed one's only (config, spaces).
    import inspect

    from adrl.sweep.cost.model import per_seed_segments

    assert {n for n, s in ALGOS.items() if not s.batched} == {"ad-ql", "a-ql"}
    for name, spec in ALGOS.items():
        params = list(inspect.signature(spec.load().build).parameters)
        assert params[:2] == ["config", "spaces"], name
        assert ("seeds" in params and "device" in params) == spec.batched, name
        assert per_seed_segments(name) is (not spec.batched), name


def test_the_registry_is_facts_only_no_agent_imported_at_import():
    import subprocess

    code = ("import sys, adrl.algos; bad = [m for m in sys.modules if m.startswith("
            "('adrl.agents.', 'adrl.tabular.', 'torch'))]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("name", ["nope", "AD-SAC"])
def test_unknown_names_are_not_entries(name):
    assert name not in ALGOS


# ----------------------------------------------------------------------------- variants
@pytest.mark.parametrize("name", list(ALGOS))
def test_every_entrys_options_are_valid_for_its_module(name):
    """An entry's options build its module's Options (or it has none and needs none)."""
    from adrl.config import options_for

    spec = ALGOS[name]
    opts = options_for(name)
    if opts is None:
        assert not spec.options, name
    else:
        assert {k: getattr(opts, k) for k in spec.options} == dict(spec.options)


def test_a_variant_is_a_registry_line_on_its_modules_options():
    from adrl.agents import a_dqn
    from adrl.config import TrialConfig

    assert ALGOS["a-ddqn"].module == ALGOS["a-dqn"].module == "adrl.agents.a_dqn"
    assert dict(ALGOS["a-ddqn"].options) == {"target": "double"}
    config = TrialConfig(algo="a-ddqn", env="CartPole-v1", delay=2, seed=0, total_steps=20_000)
    assert config.options == a_dqn.Options(target="double")
    assert TrialConfig(algo="a-dqn", env="CartPole-v1", delay=2, seed=0,
                       total_steps=20_000).options == a_dqn.Options(target="max")
    # The variant records what makes it one; its round trip keeps it; a stale record is refused.
    data = config.to_dict()
    assert data["options"] == {"target": "double"}
    assert TrialConfig.from_dict(data).options == config.options
    with pytest.raises(ConfigError, match="registry options"):
        TrialConfig.from_dict({**data, "options": {"target": "max"}})
    # Configs of entries without options keep their identity (no key added).
    assert "options" not in TrialConfig(algo="a-dqn", env="CartPole-v1", delay=2, seed=0,
                                        total_steps=20_000).to_dict()
    # Options are not hyper-parameters: --set cannot turn a-dqn into a-ddqn.
    from adrl.config import parse_overrides

    with pytest.raises(ConfigError, match="--set target: not one of"):
        parse_overrides("a-dqn", ["target=double"])


@pytest.mark.parametrize(("options", "module", "match"), [
    ({"target": "triple"}, "adrl.agents.a_dqn", r"algo=broken: options.target='triple' must be"),
    ({"tagret": "double"}, "adrl.agents.a_dqn", r"options.tagret is not one of"),
    ({"target": "double"}, "adrl.agents.ad_dqn", r"options.target is set, but adrl.agents.ad_dqn"
                                                  r" declares no Options"),
])
def test_a_bad_option_fails_at_construction_naming_the_field(monkeypatch, options, module,
                                                              match):
    from adrl.algos import AlgoSpec
    from adrl.config import TrialConfig

    broken = AlgoSpec("broken", module, frozenset({"discrete"}), "dqn", options=options)
    monkeypatch.setitem(ALGOS, "broken", broken)
    with pytest.raises(ConfigError, match=match):
        TrialConfig(algo="broken", env="CartPole-v1", delay=2, seed=0, total_steps=20_000)


def test_an_unknown_family_is_refused_when_the_registry_is_built():
    from adrl.algos import AlgoSpec

    with pytest.raises(ValueError, match="family='dqm' must be one of"):
        AlgoSpec("x", "adrl.agents.a_dqn", frozenset({"discrete"}), "dqm")


def test_a_field_added_to_options_later_keeps_every_recorded_variant(monkeypatch):
    # A contributor adds a field to a_dqn.Options for a new variant: a-ddqn's record (and so
    # its resumes and checkpoints, which compare records) must not change.
    import dataclasses

    from adrl.agents import a_dqn
    from adrl.config import TrialConfig

    @dataclasses.dataclass(frozen=True)
    class Wider(a_dqn.Options):
        loss: str = "mse"

    old = TrialConfig(algo="a-ddqn", env="CartPole-v1", delay=2, seed=0,
                      total_steps=20_000).to_dict()
    monkeypatch.setattr(a_dqn, "Options", Wider)
    config = TrialConfig(algo="a-ddqn", env="CartPole-v1", delay=2, seed=0, total_steps=20_000)
    assert isinstance(config.options, Wider) and config.options.loss == "mse"
    assert config.to_dict()["options"] == old["options"] == {"target": "double"}
    assert TrialConfig.from_dict(old).options == config.options
