"""A sweep resolved once (adrl.sweep.spec.resolved): the same facts the spec's methods give,
each asked of the spec once per group, and read without the spec by what runs the sweep."""

from __future__ import annotations

import dataclasses
import io
from collections import Counter

import pytest

from adrl.sweep.decide.settings import seed_blocks
from adrl.sweep.spec import SweepSpec, parse_spec, resolve_sweep
from tests.sweep.spec import base_raw, multi_raw

pytestmark = pytest.mark.unit

METHODS = ("race_for", "references_for", "trial_config", "hparams_for", "samples", "group")


def test_each_group_holds_what_the_spec_methods_give():
    spec = parse_spec(base_raw(delays=[3, 5], noises=[0.0, 0.3], confirm_seeds=2,
                               profiles={"smoke": {"seeds": 5}}))
    resolved = resolve_sweep(spec)
    assert [g.group for g in resolved.groups] == list(spec.groups)
    assert resolved.steps == (500, 1000, 1500, 2000) and resolved.window == spec.window
    assert resolved.confirm_seeds == spec.confirm_seed_ids == (1_000_000, 1_000_001)
    for rg in resolved.groups:
        group = rg.group
        assert resolved[group.key] is rg and rg.key == group.key
        assert rg.race == spec.race_for(group) and rg.epsilon == spec.race_for(group).epsilon
        assert rg.references == spec.references_for(group)
        assert rg.scale == spec.references_for(group).scale
        assert rg.samples == spec.samples(group)
        assert rg.blocks == tuple(seed_blocks(spec.race, spec.seeds))
        assert list(rg.configs) == list(group.aux_delays)
        for aux in group.aux_delays:
            assert rg.config(aux) == spec.trial_config(group, aux, spec.seeds[0])
        assert rg.rate is None
    # ε follows each group's score scale (a toy's exact solver), as the spec's method has it.
    assert len({rg.epsilon for rg in resolved.groups}) > 1
    with pytest.raises(KeyError, match="no group 'nope'"):
        resolved["nope"]


def test_a_searched_trials_config_extends_the_fixed_hyper_parameters():
    spec = parse_spec(base_raw(hparams={"learning_starts": 7},
                               search={"lr": {"type": "loguniform", "low": 0.01, "high": 0.5}},
                               num_samples=3))
    (rg,) = resolve_sweep(spec).groups
    assert rg.race is None and rg.epsilon is None and rg.blocks == () and rg.samples == 3
    config = rg.config(2, {"lr": 0.125})
    assert config == spec.trial_config(rg.group, 2, spec.seeds[0], {"lr": 0.125})
    assert (config.hparams.lr, config.hparams.learning_starts) == (0.125, 7)


def test_a_comparison_keeps_each_algorithms_own_configs():
    spec = parse_spec(multi_raw(aux_delays=[0, 2], hparams={"lr": 0.25},
                                algo_hparams={"a-ql": {"lr": 0.5}}))
    resolved = resolve_sweep(spec)
    assert {rg.group.algo: tuple(rg.configs) for rg in resolved.groups} == {
        "ad-ql": (0, 2), "a-ql": (None,), "random": (None,)}
    for rg in resolved.groups:
        assert rg.hparams == spec.hparams_for(rg.group.algo)
        aux = rg.group.aux_delays[0]
        assert rg.config(aux) == spec.trial_config(rg.group, aux, spec.seeds[0])


def test_the_plans_rates_join_as_plain_numbers():
    spec = parse_spec(base_raw(delays=[3, 5]))
    resolved = resolve_sweep(spec)
    assert resolved.rates == {}
    fast, slow = ("ad-ql", "toy-tradeoff", 3), ("ad-ql", "toy-tradeoff", 5)
    rated = resolved.with_rates({fast: 200.0, slow: 50.0, ("other", "env", 1): 1.0})
    assert [rg.rate for rg in rated.groups] == [200.0, 50.0]
    assert rated.rates == {fast: 200.0, slow: 50.0}
    assert rated[spec.groups[1].key].rate == 50.0
    assert [dataclasses.replace(rg, rate=None) for rg in rated.groups] == list(resolved.groups)


def test_the_references_pairs_are_what_references_json_holds():
    from adrl.sweep.scale import references_table

    spec = parse_spec(base_raw(delays=[3, 5]))
    pairs = resolve_sweep(spec).references()
    assert [(g, refs) for g, refs in pairs] == [(g, spec.references_for(g)) for g in spec.groups]
    table = references_table(pairs)
    assert list(table) == [g.key for g in spec.groups]
    assert table[spec.groups[0].key]["source"] == "solver"


def _counting(monkeypatch) -> Counter[str]:
    """Count every call of the spec's per-group methods."""
    calls: Counter[str] = Counter()
    for name in METHODS:
        method = getattr(SweepSpec, name)

        def counted(self, *args, __name=name, __method=method, **kwargs):
            calls[__name] += 1
            return __method(self, *args, **kwargs)

        monkeypatch.setattr(SweepSpec, name, counted)
    return calls


def test_the_spec_is_asked_once_per_group_and_candidate(monkeypatch):
    spec = parse_spec(base_raw(delays=[3, 5]))
    calls = _counting(monkeypatch)
    resolve_sweep(spec)
    n_cands = sum(len(g.aux_delays) for g in spec.groups)
    # race_for is handed the references it would otherwise ask for again.
    assert calls == {"references_for": 2, "race_for": 2, "hparams_for": 2 + n_cands,
                     "trial_config": n_cands, "samples": 2}


def test_the_monitor_and_the_answers_read_the_resolved_sweep_not_the_spec(tmp_path,
                                                                          monkeypatch):
    from adrl.sweep.cost.plan import make_plan
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.store import answers
    from adrl.sweep.store.log import make_record

    spec = parse_spec(base_raw(delays=[3], aux_delays=[0, 2], confirm_seeds=1))
    resolved = resolve_sweep(spec)
    plan = make_plan(spec, 1, probe=False)
    calls = _counting(monkeypatch)
    (group,) = spec.groups
    monitor = SweepMonitor(resolved, tmp_path, plan, io.StringIO(), 1e9)
    # Every seed's whole curve, Δτ=2 ahead on each: the race decides on them.
    curves = {aux: {s: {t: aux * (1.0 + 0.1 * s) for t in resolved.steps}
                    for s in (*spec.seeds, *resolved.confirm_seeds)} for aux in (0, 2)}
    for aux, per_seed in curves.items():
        for seed, points in per_seed.items():
            for step, value in points.items():
                rec = {"seed": seed, "return_mean": value, "return_std": 0.0,
                       "return_count": 1, "wall_s": 1.0, "metrics": {}}
                monitor.ingest(make_record(group=group.key, candidate=f"dt{aux}", aux_delay=aux,
                                           extra={}, block=0, step=step, seeds=[rec]))
    settings = resolved[group.key].race
    assert settings is not None
    res = run_race(settings, group.aux_delays, spec.seeds, resolved.steps, monitor.curves(group))
    assert res.finished
    monitor.set_race_states(group, res, frozenset())
    monitor.progress_line()
    answer = answers.group_answer(resolved, group, res, monitor.curves(group))
    assert answer is not None and answer["best"] == 2 and "confirm" in answer
    assert answers.race_trials(group, monitor.table(), res, resolved)
    assert calls == {}
