"""The pruner registry (adrl.sweep.decide.pruners): names, arguments, the docs walk-through, no
Ray."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from adrl.errors import ConfigError
from adrl.sweep.decide import pruners
from adrl.sweep.spec import Budget, parse_spec

DOC = Path(__file__).resolve().parents[3] / "docs" / "pruners.md"
BUDGET = Budget("smoke", total_steps=1000, eval_interval=100, eval_episodes=1)
BASE = {"algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3], "profile": "smoke"}


# Arguments an entry's factory cannot do without, for the behaviour checks below (a new entry
# with none needs nothing here).
EXAMPLE_ARGS = {"threshold": {"lower": 0.0}}


def _consistent(e: pruners.PrunerEntry) -> bool:
    """What the flags mean together, per kind: the race decides on whole rungs and ``none``
    prunes nothing (both timing-independent); Ray's ASHA compares peers as they report; an
    Optuna rule is timing-independent exactly when it reads the trial's own values only."""
    if e.kind in ("race", "none"):
        return e.timing_independent
    if e.kind == "ray":
        return e.compares_peers and not e.timing_independent
    return e.timing_independent == (not e.compares_peers)


def _verdicts(name: str, direction: str) -> set[bool]:
    """The verdicts on one trial (values 5, 6, 6, 5.5 at steps 100..400) while its peers
    reported nothing, far better values or far worse ones."""
    out = set()
    for peers in (None, 1e6, -1e6):
        study = optuna.create_study(direction=direction)
        for _ in range(0 if peers is None else 3):
            t = study.ask()
            for step in (100, 200, 300, 400):
                t.report(peers if direction == "maximize" else -peers, step)  # type: ignore[operator]
            study.tell(t, peers if direction == "maximize" else -peers)  # type: ignore[operator]
        trial = study.ask()
        for step, v in zip((100, 200, 300, 400), (5.0, 6.0, 6.0, 5.5), strict=True):
            trial.report(v, step)
        pruner = pruners.make_pruner(name, EXAMPLE_ARGS.get(name, {}), BUDGET)
        assert pruner is not None
        out.add(bool(pruner.prune(study, study.trials[-1])))
    return out


def test_registry_names_kinds_and_timing():
    assert pruners.names()[0] == "race"
    inconsistent = [n for n, e in pruners.REGISTRY.items() if not _consistent(e)]
    assert inconsistent == []
    assert {"race", "none"} <= {n for n, e in pruners.REGISTRY.items() if e.timing_independent}
    assert pruners.entry("peer").compares_peers
    # A broken copy: an own-value rule registered with the defaults (timing-dependent) is
    # caught, and so is a peer rule that claims timing-independence.
    import dataclasses

    threshold, peer = pruners.entry("threshold"), pruners.entry("peer")
    assert not _consistent(dataclasses.replace(threshold, timing_independent=False))
    assert not _consistent(dataclasses.replace(peer, timing_independent=True))
    assert pruners.entry("asha").kind == "ray" and pruners.entry("median").kind == "optuna"
    assert isinstance(pruners.make_pruner("median", {}, BUDGET), optuna.pruners.MedianPruner)
    assert pruners.make_pruner("race", {}, BUDGET) is None
    with pytest.raises(ConfigError, match=r"'nope' is unknown; choose .*'race'"):
        pruners.entry("nope")


@pytest.mark.parametrize("name", [n for n, e in pruners.REGISTRY.items()
                                  if e.kind == "optuna" and e.timing_independent])
@pytest.mark.parametrize("direction", ["maximize", "minimize"])
def test_a_timing_independent_rule_gives_one_verdict_whatever_its_peers_reported(name,
                                                                                  direction):
    assert len(_verdicts(name, direction)) == 1


def test_a_peer_comparing_rule_is_caught_by_the_verdict_check():
    """The check above would fail on a rule that reads its peers (median's verdict moves)."""
    assert _verdicts("median", "maximize") == {True, False}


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
        # The registered facts are the rule's: its own values only, whatever the direction.
        assert _consistent(pruners.entry("plateau"))
        assert pruners.entry("plateau").timing_independent
        assert len(_verdicts("plateau", "maximize")) == len(_verdicts("plateau", "minimize")) == 1
        # The spec's warmup reaches it: nobody is judged before 50 % of the budget.
        late = pruners.make_pruner("plateau", {"k": 2, "warmup": 0.5}, BUDGET)
        assert late.n_warmup_steps == 500  # type: ignore[union-attr]
        assert not late.prune(study, study.trials[0])  # type: ignore[union-attr]
        # Direction: in a minimised study the last value 4 improved on the best before (5).
        low = optuna.create_study(direction="minimize")
        t = low.ask()
        for step, v in zip((100, 200, 300, 400), (5.0, 6.0, 6.0, 4.0), strict=True):
            t.report(v, step)
        assert not p.prune(low, low.trials[0]) and p.prune(study, study.trials[0])
        with pytest.raises(ConfigError, match=r"pruner' \(plateau\): k=0 must be >= 1"):
            parse_spec({**BASE, "pruner": {"type": "plateau", "k": 0}})
    finally:
        pruners.REGISTRY.pop("plateau", None)


@pytest.mark.smoke  # a Python subprocess (≈ 3 s): `make test` runs it, `make test-fast` does not
def test_decision_rules_import_without_ray():
    code = ("import sys; import adrl.sweep.decide.pruners, adrl.sweep.decide.race, "
            "adrl.sweep.decide.settings, adrl.sweep.decide.answer, "
            "adrl.sweep.spec; "
            "bad = sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')); "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)
