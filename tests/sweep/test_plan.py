"""The plan printed before a sweep: counts and the ETA, in env steps summed over seeds."""

from __future__ import annotations

import math

import pytest

from adrl.sweep import plan as plan_mod
from adrl.sweep.plan import Plan, make_plan
from adrl.sweep.spec import parse_spec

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


def test_make_plan_counts_and_keeps_the_probe_rate_per_trial(monkeypatch):
    monkeypatch.setattr(plan_mod, "probe_throughput", lambda spec, steps: 1500.0)
    p = make_plan(parse_spec(SPEC), workers=2)
    assert (p.groups, p.trials, p.seed_runs, p.env_steps) == (1, 5, 15, 15_000)
    # Seeds share the trial's CPU: the rate is not divided by the seed count (it was, which
    # overstated the ETA 3×).
    assert p.steps_per_s == 1500.0 and p.eta_s == pytest.approx(15_000 / (1500.0 * 2))
    text = p.describe(parse_spec(SPEC))
    assert "5 trial(s) × 3 seed(s) = 15 runs" in text and "15,000 env steps" in text
    assert "ETA ≈ 0:00:05" in text


def test_probe_measures_a_real_toy_run():
    rate = plan_mod.probe_throughput(parse_spec(SPEC), steps=300)
    assert math.isfinite(rate) and rate > 0
