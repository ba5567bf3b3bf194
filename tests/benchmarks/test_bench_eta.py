"""benchmarks/bench_eta.py's cases hold what the issue asks of them, without running them: every
family, S ≥ 10 % of the budget, and in S a few evaluations, a DAgger fit, KL phases."""

from __future__ import annotations

import pytest

from adrl.algos import ALGOS
from adrl.sweep.spec import parse_spec
from adrl.work import EVAL, IMITATION, KL, LEARN, trial_work
from tests.benchmarks import load


@pytest.fixture(scope="module")
def bench():
    return load("bench_eta")


def test_every_family_is_measured_on_a_tenth_of_its_budget_or_more(bench):
    names = {c.name for c in bench.CASES}
    assert {ALGOS[n].family for n in names} >= {"tabular", "dqn", "sac"}
    assert {"dcac", "dida", "vdpo"} <= names
    for case in bench.CASES:
        spec = parse_spec(case.spec)
        group = spec.groups[0]
        config = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
        work = trial_work(config, case.measured_steps)
        assert case.measured_steps >= 0.1 * config.total_steps, case.name
        assert work[LEARN] > 0 and work[EVAL] >= 2 * config.eval_episodes, case.name
        if case.name == "dida":
            assert work[IMITATION] > 0
        if case.name == "vdpo":
            assert work[KL] >= 2 * config.hparams.kl_freq
