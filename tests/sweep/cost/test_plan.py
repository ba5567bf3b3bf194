"""The plan printed before a sweep: counts and the ETA, in env steps summed over seeds."""

from __future__ import annotations

import math

import pytest

from adrl.sweep.cost import plan as plan_mod
from adrl.sweep.cost.plan import Plan, make_plan
from adrl.sweep.cost.probe_cache import CACHE_ENV
from adrl.sweep.spec import parse_spec
from adrl.work import EVAL, IMITATION, LEARN, ROLLOUT, WARMUP, hms


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Every plan here keeps its probe cache in the test's own directory."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "probes.json"))


SPEC = {"name": "p", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5], "profile": "smoke",
        "profiles": {"smoke": {"total_steps": 1000, "eval_interval": 500, "eval_episodes": 1,
                               "seeds": 3}}}


def test_eta_divides_seed_summed_steps_by_trial_rate_times_workers():
    # 6 trials × 3 seeds × 100k = 1.8M env steps; one trial does 1800 steps/s over its
    # seeds; 2 trials at once → 500 s.
    p = Plan(groups=1, trials=6, seed_runs=18, env_steps=1_800_000, workers=2, steps_per_s=1800.0)
    assert p.eta_s == pytest.approx(500.0)
    # More workers than trials do not help; no probe, no ETA.
    assert Plan(1, 1, 3, 300_000, 8, 1000.0).eta_s == pytest.approx(300.0)
    assert Plan(1, 1, 3, 300_000, 2, None).eta_s is None


def test_make_plan_counts_and_sums_each_runs_units_at_the_probed_costs(monkeypatch):
    # One block (the race's first, 3 seeds = all of them) costs 1/500 s per learning step and
    # 0.5 s per evaluation episode: a trial is 1000 steps (2 s) + 2 evaluations of 1 episode
    # (1 s) = 3 s; 5 trials = 15 s of work, 2 workers → 7.5 s.
    costs = {LEARN: 1 / 500, WARMUP: 1 / 500, EVAL: 0.5}
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None, **kw: costs)
    p = make_plan(parse_spec(SPEC), workers=2)
    assert (p.groups, p.trials, p.seed_runs, p.env_steps) == (1, 5, 15, 15_000)
    assert p.phases == {"ad-ql": {LEARN: pytest.approx(10.0), EVAL: pytest.approx(5.0)}}
    assert p.work_s == pytest.approx(15.0) and p.eta_s == pytest.approx(7.5)
    # Seeds share the trial's CPU: the rate is the block's (15,000 seed-steps in 15 s), not
    # divided by the seed count (it was, which overstated the ETA 3×).
    assert p.steps_per_s == pytest.approx(1000.0)
    text = p.describe(parse_spec(SPEC))
    assert "5 trial(s) × 3 seed(s) = 15 runs" in text and "15,000 env steps" in text
    assert f"ETA ≈ {hms(7.5)}" in text
    assert "ad-ql: 0:00:15 (1,000 steps/s per trial) = learning steps 0:00:10, " \
           "eval episodes 0:00:05" in text


def test_the_eta_counts_dida_fits_the_probe_never_runs(monkeypatch):
    # T = 4000: T_E = 2000 (learning_starts 1000 → 999 warm-up, 1001 expert steps), then 2000
    # roll-out steps and fits at 3000 and 4000: ⌈3000/32⌉ + ⌈4000/32⌉ = 94 + 125 = 219
    # imitation steps; 2 evaluations of 1 episode. One trial (its 2 seeds one block), one worker.
    raw = {"name": "d", "algo": "dida", "envs": ["Pendulum-v1"], "delays": [2],
           "profile": "smoke", "profiles": {"smoke": {
               "total_steps": 4000, "eval_interval": 2000, "eval_episodes": 1, "seeds": 2,
               "hparams": {"learning_starts": 1000, "expert_fraction": 0.5}}}}
    costs = {WARMUP: 1e-4, LEARN: 1e-2, ROLLOUT: 1e-3, IMITATION: 0.1, EVAL: 1.0}
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None, **kw: costs)
    spec = parse_spec(raw)
    p = make_plan(spec, workers=1)
    assert p.phases["dida"] == pytest.approx(
        {WARMUP: 0.0999, LEARN: 10.01, ROLLOUT: 2.0, IMITATION: 21.9, EVAL: 2.0})
    assert p.eta_s == pytest.approx(0.0999 + 10.01 + 2.0 + 21.9 + 2.0)
    assert f"imitation steps {hms(21.9)}" in p.describe(spec)


def test_a_several_algorithm_plan_probes_each_algorithm(monkeypatch):
    # 2 groups × (2 + 1 candidates) ... ad-ql has Δτ 0, 1 (2 trials), a-ql one: 3 seeds ×
    # 1000 steps each → ad-ql 6000 steps at 1000/s = 6 s, a-ql 3000 at 100/s = 30 s; 2
    # workers → 18 s. (A block of 3 seeds at 1000 seed-steps/s: 3/1000 s a step.)
    costs = {"ad-ql": {LEARN: 3 / 1000, EVAL: 0.0}, "a-ql": {LEARN: 3 / 100, EVAL: 0.0}}
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None, **kw: costs[algo])
    raw = {**SPEC, "aux_delays": [0, 1]}
    raw.pop("algo")
    spec = parse_spec({**raw, "algos": ["ad-ql", "a-ql"]})
    p = make_plan(spec, workers=2)
    assert (p.groups, p.trials, p.env_steps) == (2, 3, 9000)
    per_algo = {k: v for k, v in p.rates.items() if isinstance(k, str)}
    assert per_algo == pytest.approx({"ad-ql": 1000.0, "a-ql": 100.0})
    assert p.work_s == pytest.approx(36.0)
    assert p.eta_s == pytest.approx(18.0)
    text = p.describe(spec)
    assert "ETA ≈ 0:00:18" in text
    assert "ad-ql: 0:00:06 (1,000 steps/s per trial)" in text
    assert "a-ql: 0:00:30 (100 steps/s per trial)" in text


# ---------------------------------------------------------------------------- the probe cache
def counting(costs):
    """A fake probe_costs that counts its calls by algorithm."""
    calls = []

    def fake(spec, steps, algo=None, **kw):
        calls.append(algo)
        return dict(costs)

    return fake, calls


def test_a_second_plan_takes_the_probe_from_the_cache(monkeypatch, tmp_path):
    from adrl.sweep.cost.plan import CACHED, MEASURED

    fake, calls = counting({LEARN: 1 / 500, WARMUP: 1 / 500, EVAL: 0.5})
    monkeypatch.setattr(plan_mod, "probe_costs", fake)
    spec = parse_spec(SPEC)
    first = make_plan(spec, workers=2)
    assert calls == ["ad-ql"] and (tmp_path / "probes.json").exists()
    assert [s.kind for s in first.sources.values()] == [MEASURED]
    again = make_plan(spec, workers=2)
    assert calls == ["ad-ql"]  # a hit: nothing probed
    assert [s.kind for s in again.sources.values()] == [CACHED]
    assert again.eta_s == pytest.approx(first.eta_s) and again.rates == first.rates
    text = again.describe(spec)
    assert "0 measured now" in text and "1 from the cache" in text
    assert "cached toy-tradeoff Δ=5 (probed" in text
    # Another profile of the same hyper-parameters is the same probe: its budget's length is
    # not in the key. Another block size is a miss.
    longer = parse_spec({**SPEC, "profiles": {"smoke": {**SPEC["profiles"]["smoke"],
                                                        "total_steps": 5000}}})
    make_plan(longer, workers=2)
    assert calls == ["ad-ql"]
    make_plan(parse_spec({**SPEC, "pruner": {"type": "race", "seeds_min": 2}}), workers=2)
    assert calls == ["ad-ql", "ad-ql"]


def test_a_corrupt_cache_is_ignored_with_one_line_and_rewritten(monkeypatch, tmp_path, capsys):
    path = tmp_path / "probes.json"
    path.write_text("{not json")
    fake, calls = counting({LEARN: 1 / 500, EVAL: 0.5})
    monkeypatch.setattr(plan_mod, "probe_costs", fake)
    make_plan(parse_spec(SPEC), workers=1)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "probe cache" in err[0] and "ignored" in err[0]
    assert calls == ["ad-ql"]
    import json

    assert len(json.loads(path.read_text())["entries"]) == 1
    # Malformed entries (no costs, NaN, a wrong type) are misses, silently.
    from adrl.sweep.cost.probe_cache import ProbeCache

    path.write_text('{"version": 1, "entries": {"a": {"costs": {"x": NaN}, "at": 0}, '
                    '"b": [1], "c": {"at": 0}}}')
    cache = ProbeCache(path)
    assert cache.get("a") is None and cache.get("b") is None and cache.get("c") is None
    assert capsys.readouterr().err == ""


def test_the_cache_is_written_atomically_and_merged(monkeypatch, tmp_path):
    import json

    from adrl.sweep.cost import probe_cache
    from adrl.sweep.cost.probe_cache import ProbeCache

    path = tmp_path / "sub" / "probes.json"
    cache = ProbeCache(path, now=lambda: 100.0)
    cache.put("k1", {LEARN: 0.1})
    cache.put("bad", {LEARN: math.nan})  # a failed probe is not kept
    cache.save()
    assert set(json.loads(path.read_text())["entries"]) == {"k1"}
    # Another plan saved meanwhile: both entries are kept.
    other = ProbeCache(path)
    other.put("k2", {LEARN: 0.2})
    cache.put("k3", {LEARN: 0.3})
    other.save()
    cache.save()
    assert set(json.loads(path.read_text())["entries"]) == {"k1", "k2", "k3"}
    # A write that fails half way leaves the old file whole and no temporary file.
    before = path.read_text()

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(probe_cache.os, "replace", broken)
    cache.put("k4", {LEARN: 0.4})
    cache.save()
    assert path.read_text() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["probes.json"]
    # Ages come from the entry's time; too old is a miss.
    late = ProbeCache(path, now=lambda: 100.0 + 3600)
    assert late.get("k1") == ({LEARN: 0.1}, pytest.approx(3600))
    assert ProbeCache(path, now=lambda: 1e12).get("k1") is None


def test_the_cache_lives_in_the_users_cache_dir(monkeypatch, tmp_path):
    from adrl.sweep.cost.probe_cache import cache_path

    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_path() == tmp_path / "adrl" / "probes.json"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_path() == plan_mod.Path.home() / ".cache" / "adrl" / "probes.json"
    monkeypatch.setenv(CACHE_ENV, "off")
    assert cache_path() is None


# ---------------------------------------------------------------- measured, cached, extrapolated
def test_the_plan_says_which_costs_it_measured_cached_and_extrapolated(monkeypatch):
    from adrl.sweep.cost.model import width_factor
    from adrl.sweep.cost.plan import CACHED, EXTRAPOLATED, MEASURED

    fake, calls = counting({LEARN: 1 / 500, EVAL: 0.5})
    monkeypatch.setattr(plan_mod, "probe_costs", fake)
    spec = parse_spec({**SPEC, "delays": [3, 5]})
    p = make_plan(spec, workers=2)
    assert calls == ["ad-ql"]  # one probe per algorithm: its first group
    d3, d5 = ("ad-ql", "toy-tradeoff", 3), ("ad-ql", "toy-tradeoff", 5)
    assert (p.sources[d3].kind, p.sources[d5].kind) == (MEASURED, EXTRAPOLATED)
    assert (p.sources[d5].env, p.sources[d5].delay) == ("toy-tradeoff", 3)
    # The width law: Δ=5's input is wider, its steps dearer, its block slower.
    f = width_factor("ad-ql", "toy-tradeoff", 5, "toy-tradeoff", 3)
    assert f < 1 and p.rates[d5] == pytest.approx(p.rates[d3] * f)
    text = p.describe(spec)
    assert "1 measured now" in text and "1 extrapolated by input width" in text
    assert "measured toy-tradeoff Δ=3 (probe " in text
    assert "extrapolated from toy-tradeoff Δ=3 by input width: toy-tradeoff Δ=5" in text
    # Next time the measured one comes from the cache; a spec of Δ=5 alone finds no entry of
    # its own and probes it (the cache keeps what was measured, not what was extrapolated).
    again = make_plan(spec, workers=2)
    assert (again.sources[d3].kind, again.sources[d5].kind) == (CACHED, EXTRAPOLATED)
    make_plan(parse_spec({**SPEC, "delays": [5]}), workers=2)
    assert calls == ["ad-ql", "ad-ql"]
    both = make_plan(spec, workers=2)
    assert (both.sources[d3].kind, both.sources[d5].kind) == (CACHED, CACHED)


def test_each_algorithm_not_cached_gets_a_share_of_the_plans_budget(monkeypatch):
    budgets = []

    def fake(spec, steps, algo=None, budget_s=None):
        budgets.append(budget_s)
        return {LEARN: 1 / 500, EVAL: 0.5}

    monkeypatch.setattr(plan_mod, "probe_costs", fake)
    raw = dict(SPEC)
    raw.pop("algo")
    spec = parse_spec({**raw, "algos": ["ad-ql", "a-ql", "random"]})
    clock = iter(range(0, 1000, 10))  # each wall() call: 10 s later (3 calls a probe)
    make_plan(spec, workers=1, budget_s=60.0, wall=lambda: float(next(clock)))
    # What is left over the algorithms left: 50 s / 3, 20 s / 2, then none: the floor.
    assert budgets == pytest.approx([50 / 3, 10.0, plan_mod.PROBE_FLOOR_S])
