"""benchmarks/bench_plan.py covers every shipped spec at its largest profile, without running."""

from __future__ import annotations

from tests.benchmarks import load


def test_every_shipped_spec_is_timed_at_its_largest_profile():
    bench = load("bench_plan")
    names = {p.stem for p in bench.shipped()}
    assert {"toy", "acrobot", "mujoco-stochastic", "mujoco-table1"} <= names
    assert {bench.largest_profile(p) for p in bench.shipped()} == {"paper"}
    assert bench.TARGET_S == 60.0
