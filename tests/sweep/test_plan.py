"""The plan printed before a sweep: counts and the ETA, in env steps summed over seeds."""

from __future__ import annotations

import math

import pytest

from adrl.sweep import plan as plan_mod
from adrl.sweep.plan import Plan, make_plan
from adrl.sweep.spec import parse_spec
from adrl.work import EVAL, IMITATION, KL, LEARN, ROLLOUT, WARMUP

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
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None: costs)
    p = make_plan(parse_spec(SPEC), workers=2)
    assert (p.groups, p.trials, p.seed_runs, p.env_steps) == (1, 5, 15, 15_000)
    assert p.phases == {"ad-ql": {LEARN: pytest.approx(10.0), EVAL: pytest.approx(5.0)}}
    assert p.work_s == pytest.approx(15.0) and p.eta_s == pytest.approx(7.5)
    # Seeds share the trial's CPU: the rate is the block's (15,000 seed-steps in 15 s), not
    # divided by the seed count (it was, which overstated the ETA 3×).
    assert p.steps_per_s == pytest.approx(1000.0)
    text = p.describe(parse_spec(SPEC))
    assert "5 trial(s) × 3 seed(s) = 15 runs" in text and "15,000 env steps" in text
    assert "ETA ≈ 0:00:07" in text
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
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None: costs)
    spec = parse_spec(raw)
    p = make_plan(spec, workers=1)
    assert p.phases["dida"] == pytest.approx(
        {WARMUP: 0.0999, LEARN: 10.01, ROLLOUT: 2.0, IMITATION: 21.9, EVAL: 2.0})
    assert p.eta_s == pytest.approx(0.0999 + 10.01 + 2.0 + 21.9 + 2.0)
    assert "imitation steps 0:00:21" in p.describe(spec)


def test_probe_measures_a_real_toy_run():
    rate = plan_mod.probe_throughput(parse_spec(SPEC), steps=300)
    assert math.isfinite(rate) and rate > 0


def test_a_several_algorithm_plan_probes_each_algorithm(monkeypatch):
    # 2 groups × (2 + 1 candidates) ... ad-ql has Δτ 0, 1 (2 trials), a-ql one: 3 seeds ×
    # 1000 steps each → ad-ql 6000 steps at 1000/s = 6 s, a-ql 3000 at 100/s = 30 s; 2
    # workers → 18 s. (A block of 3 seeds at 1000 seed-steps/s: 3/1000 s a step.)
    costs = {"ad-ql": {LEARN: 3 / 1000, EVAL: 0.0}, "a-ql": {LEARN: 3 / 100, EVAL: 0.0}}
    monkeypatch.setattr(plan_mod, "probe_costs", lambda spec, steps, algo=None: costs[algo])
    raw = {**SPEC, "aux_delays": [0, 1]}
    raw.pop("algo")
    spec = parse_spec({**raw, "algos": ["ad-ql", "a-ql"]})
    p = make_plan(spec, workers=2)
    assert (p.groups, p.trials, p.env_steps) == (2, 3, 9000)
    assert p.rates == pytest.approx({"ad-ql": 1000.0, "a-ql": 100.0})
    assert p.work_s == pytest.approx(36.0)
    assert p.eta_s == pytest.approx(18.0)
    text = p.describe(spec)
    assert "ETA ≈ 0:00:18" in text
    assert "ad-ql: 0:00:06 (1,000 steps/s per trial)" in text
    assert "a-ql: 0:00:30 (100 steps/s per trial)" in text


def test_the_probe_costs_every_kind_a_toy_run_does():
    costs = plan_mod.probe_costs(parse_spec(SPEC), steps=300)
    assert {LEARN, WARMUP, EVAL, ROLLOUT} <= set(costs)
    assert all(math.isfinite(c) and c > 0 for c in costs.values())


def test_the_probe_times_the_asked_algorithms_group(monkeypatch):
    import adrl.trial

    built = []

    class Spy(adrl.trial.Trial):
        def __init__(self, config, *args, **kwargs):
            built.append(config.algo)
            super().__init__(config, *args, **kwargs)

    monkeypatch.setattr(adrl.trial, "Trial", Spy)
    raw = dict(SPEC)
    raw.pop("algo")
    spec = parse_spec({**raw, "algos": ["ad-ql", "random"]})
    for algo in ("random", "ad-ql"):
        rate = plan_mod.probe_throughput(spec, steps=200, algo=algo)
        assert math.isfinite(rate) and rate > 0
    assert built == ["random", "ad-ql"]
    assert plan_mod.probe_throughput(spec, steps=200) > 0 and built[-1] == "ad-ql"


@pytest.mark.parametrize(("algo", "burst", "extra"), [
    ("dida", IMITATION, {"imitation_hidden": [8]}),
    ("vdpo", KL, {"embedding_dim": 8, "kl_freq": 1000}),
])
def test_the_probe_prices_the_bursts_a_short_run_never_reaches(algo, burst, extra):
    # A 400-step budget: DIDA's first fit (after step 300) and VDPO's first KL phase (step
    # 1000) are beyond the probe's window, yet both come out priced.
    raw = {"name": "b", "algo": algo, "envs": ["Pendulum-v1"], "delays": [2],
           "profile": "smoke", "profiles": {"smoke": {
               "total_steps": 400, "eval_interval": 200, "eval_episodes": 1, "seeds": 2,
               "hparams": {"hidden": [8, 8], "batch_size": 4, "learning_starts": 50,
                           **extra}}}}
    costs = plan_mod.probe_costs(parse_spec(raw), steps=100)
    assert burst in costs and math.isfinite(costs[burst]) and costs[burst] > 0
    assert all(math.isfinite(c) and c > 0 for c in costs.values())
