"""benchmarks/bench_extend.py: the extension policies, on the stored grids (quick) and by hand."""

from __future__ import annotations

from dataclasses import replace

import pytest

from adrl.sweep.decide.race import run_race
from adrl.sweep.decide.settings import RaceSettings
from tests.benchmarks import load


@pytest.fixture(scope="module")
def bench():
    return load("bench_extend")


@pytest.fixture(scope="module")
def quick(bench):
    """The quick mode on every stored fixture: a few random draws each."""
    runs = bench.main(draws=bench.QUICK_DRAWS, quick=True)
    assert runs, "no fixture stored"
    return runs


def test_capped_extension_gives_todays_answer(bench, quick):
    for r in quick:
        for kind, stops in r.stops.items():
            for i, st in enumerate(stops):
                today, capped = st["today"], st["capped"]
                where = f"{r.fixture.file} {kind} set {i}"
                # Only what the final design needed is trained: the last run's steps.
                assert capped.env_steps == sum(capped.result.env_steps.values()), where
                if capped.n == bench.CAP:
                    # At N = C the run is today's race (the same plan): the same result.
                    assert repr(capped.result) == repr(today.result), where
                    assert capped.trained == today.trained, where
                else:
                    # Stopped early, decisive: every look so far is a prefix of today's
                    # plan, so today's race stops at the same look with the same answer.
                    assert capped.result.decisive, where
                    assert bench.answer(capped.result) == bench.answer(today.result), where
                assert st["replanned"].runs == tuple(bench.schedule(r.settings, bench.CAP)
                                                     )[:len(st["replanned"].runs)], where


def test_capped_coverage(bench, quick):
    capped = bench.pooled([r.figures["random"]["capped"] for r in quick])
    assert capped.runs == len(quick) * bench.QUICK_DRAWS
    assert capped.coverage >= 0.95
    today = bench.pooled([r.figures["random"]["today"] for r in quick])
    assert (capped.covered, capped.spend) == (today.covered, pytest.approx(today.spend))
    assert capped.seeds_at_stop <= today.seeds_at_stop == bench.CAP


def test_pure(bench):
    fixture = bench.FIXTURES[1]  # the Δ=4 toy: the fastest stored grid
    a = bench.bench_fixture(fixture, draws=3, kinds=("random",))
    b = bench.bench_fixture(fixture, draws=3, kinds=("random",))
    assert a is not None and b is not None
    assert repr(a.stops) == repr(b.stops)
    assert a.figures == b.figures


# Hand case: Δτ = 1 trails Δτ = 0 by about 3 on every seed (paired differences below), two
# evaluations (steps 50, 100), the score is the last evaluation up to the rung.
BASE = [0.0, 4.0, 1.0, 6.0, 2.0, 5.0]
DIFF = [3.0, 2.0, 4.0, 3.0, 2.5, 3.5]
CURVES = {0: {s: {50: 10 + b, 100: 10 + b} for s, b in enumerate(BASE)},
          1: {s: {50: 10 + b - d, 100: 10 + b - d} for s, (b, d) in
              enumerate(zip(BASE, DIFF, strict=True))}}
SETTINGS = RaceSettings(rungs=(0.5, 1.0), epsilon=0.0, seeds_min=2, seeds_step=1, seeds_max=6)
SEEDS = list(range(6))


def test_hand_case_stops_at_first_decisive(bench):
    assert bench.schedule(SETTINGS, 6) == [2, 3, 4, 5, 6]

    def decisive(n: int, cap: int | None) -> bool:
        return run_race(replace(SETTINGS, seeds_max=n, seeds_cap=cap), [0, 1], SEEDS,
                        [50, 100], CURVES).decisive

    # Planned for 6 seeds, the race drops Δτ = 1 first on 4 seeds (2 and 3 do not).
    first = next(n for n in range(2, 7) if decisive(n, 6))
    assert first == 4
    st = bench.extend_policy(SETTINGS, [0, 1], SEEDS, [50, 100], CURVES, cap=6)
    assert (st.n, st.runs, st.result.decisive, st.result.plausible) == (4, (2, 3, 4), True,
                                                                         (0,))
    # Both candidates trained 4 seeds to the end: 800 env steps, the last run's.
    assert st.result.env_steps == {0: 400, 1: 400} and st.env_steps == 800
    # Re-planned for 3 seeds, the same 3 seeds already drop it: α spent afresh per run.
    assert not decisive(3, 6) and decisive(3, None)
    re = bench.extend_policy(SETTINGS, [0, 1], SEEDS, [50, 100], CURVES, cap=6, replan=True)
    assert (re.n, re.runs, re.result.decisive) == (3, (2, 3), True)
    # Today's race at 6 seeds gives the capped extension's answer.
    today = bench.today_policy(SETTINGS, [0, 1], SEEDS, [50, 100], CURVES, cap=6)
    assert bench.answer(today.result) == bench.answer(st.result)


def test_wilson(bench):
    lo, hi = bench.wilson(19, 20)
    assert lo == pytest.approx(0.7639, abs=1e-3) and hi == pytest.approx(0.9911, abs=1e-3)
    assert bench.wilson(10, 10)[1] == pytest.approx(1.0)
