"""The pruner registry (adrl.sweep.pruners): names, arguments, the docs walk-through, no Ray."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from adrl.errors import ConfigError
from adrl.sweep import pruners
from adrl.sweep.spec import Budget, parse_spec

DOC = Path(__file__).resolve().parents[2] / "docs" / "pruners.md"
BUDGET = Budget("smoke", total_steps=1000, eval_interval=100, eval_episodes=1)
BASE = {"algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3], "profile": "smoke"}


def test_registry_names_kinds_and_timing():
    assert pruners.names()[0] == "race"
    timing = {n for n, e in pruners.REGISTRY.items() if e.timing_independent}
    assert timing == {"race", "none", "threshold"}
    assert not pruners.entry("threshold").compares_peers and pruners.entry("peer").compares_peers
    assert pruners.entry("asha").kind == "ray" and pruners.entry("median").kind == "optuna"
    assert isinstance(pruners.make_pruner("median", {}, BUDGET), optuna.pruners.MedianPruner)
    assert pruners.make_pruner("race", {}, BUDGET) is None
    with pytest.raises(ConfigError, match=r"'nope' is unknown; choose .*'race'"):
        pruners.entry("nope")


def test_warmup_sets_the_entrys_argument_in_env_steps():
    sh = pruners.make_pruner("successive-halving", {"warmup": 0.25}, BUDGET)
    assert sh._min_resource == 250  # type: ignore[union-attr]
    med = pruners.make_pruner("median", {"warmup": 0.5}, BUDGET)
    assert med._n_warmup_steps == 500  # type: ignore[union-attr]
    with pytest.raises(ConfigError, match=r"'pruner\.warmup' does not apply"):
        pruners.make_pruner("threshold", {"warmup": 0.5, "lower": 0.0}, BUDGET)
    with pytest.raises(ConfigError, match="unexpected keyword argument 'bogus'"):
        pruners.make_pruner("asha", {"bogus": 1}, BUDGET)


def test_the_walk_through_in_docs_registers_a_pruner_a_spec_can_use():
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(code) == 1
    try:
        exec(compile(code[0], str(DOC), "exec"), {})
        spec = parse_spec({**BASE, "pruner": {"type": "plateau", "k": 2}})
        assert spec.pruner == "plateau" and spec.race is None
        p = pruners.make_pruner("plateau", {"k": 2}, BUDGET)
        study = optuna.create_study(direction="maximize")
        t = study.ask()
        for step, v in zip((100, 200, 300, 400), (5.0, 6.0, 6.0, 5.5), strict=True):
            t.report(v, step)
        assert p.prune(study, study.trials[0])  # no gain in the last 2 evaluations
        with pytest.raises(ConfigError, match=r"pruner' \(plateau\): k=0 must be >= 1"):
            parse_spec({**BASE, "pruner": {"type": "plateau", "k": 0}})
    finally:
        pruners.REGISTRY.pop("plateau", None)


def test_decision_rules_import_without_ray():
    code = ("import sys; import adrl.sweep.pruners, adrl.sweep.race, adrl.sweep.spec; "
            "bad = sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
