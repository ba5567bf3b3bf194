"""benchmarks/bench_schedule.py's verdict on issue 23's target and its table, on made-up runs."""

from __future__ import annotations

import pytest

from adrl.sweep.cost.simulator import CriticalPath, Simulation
from tests.benchmarks import load


@pytest.fixture(scope="module")
def bench():
    return load("bench_schedule")


def sim(makespan: float, work: float, path: float, workers: int = 64) -> Simulation:
    return Simulation("per-group", workers, makespan, work, CriticalPath("g", (path,)), work)


def test_the_target_counts_as_met_or_as_shown_impossible(bench):
    h = 3600.0
    assert bench.reachable(sim(100 * h, 64 * 90 * h, 10 * h))  # 90 % busy: met
    # Critical path 269 h against 66 h of work per worker: at most 25 %, shown impossible.
    assert bench.reachable(sim(269 * h, 64 * 66 * h, 269 * h))
    # Reachable (bound = work / workers, 100 %) but missed at 50 %: a failure.
    assert not bench.reachable(sim(200 * h, 64 * 100 * h, 10 * h))


def test_a_table_row_shows_both_schedulers_and_the_bound(bench):
    h = 3600.0
    bar = Simulation("barrier", 8, 12 * h, 80 * h, CriticalPath("Ant", (5 * h, 4 * h)), 90 * h)
    new = Simulation("per-group", 8, 10 * h, 80 * h, CriticalPath("Ant", (5 * h, 4 * h)), 90 * h)
    text = bench.table([("spec", 8, bar, new)])
    assert "| spec | 8 | 12 h, 83 % | 10 h, 100 % | 9 h (Ant, 2 rounds) | 10 h | 10 h |" in text
