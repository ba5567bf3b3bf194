"""The race's decision rule (adrl.sweep.decide.race): hand-checkable numbers, no Ray."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import t as student_t

from adrl.compare import paired_bounds, seeds_for_margin, sequential_levels, spent
from adrl.sweep.decide.answer import answer_line
from adrl.sweep.decide.race import Segment, run_race
from adrl.sweep.decide.settings import RaceSettings, seed_blocks
from tests.sweep.decide.race_testing import STEPS, curves, legacy


def test_paired_bounds_by_hand():
    # diffs 1, 2, 3: mean 2, sd 1, t_{0.95, 2} = 2.919986 → half width 2.919986 / √3 = 1.68585
    lo, hi = paired_bounds([1.0, 2.0, 3.0], 0.05)
    assert lo == pytest.approx(2 - 1.685857, abs=1e-5)
    assert hi == pytest.approx(2 + 1.685857, abs=1e-5)
    assert paired_bounds([0.5, 0.5], 0.01) == (0.5, 0.5)  # identical differences
    with pytest.raises(ValueError):
        paired_bounds([1.0], 0.05)


def test_clear_loser_dropped_at_the_first_rung_reference_only_at_the_last():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    # 2 rungs + 1 later block = 3 looks: α per look 0.1/3, t_{1−0.1/3, 1} = tan(π(½ − 0.1/3))
    # = 9.5144. Δτ=1 vs the leader Δτ=2: diffs 5, 4.8 → mean 4.9, sd 0.1414, half 0.9514 →
    # lo 3.949 > 0.
    data = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    res = run_race(s, [0, 1, 2], range(4), STEPS, data)
    assert res.finished and res.pending == ()
    assert res.dropped == {1: (0, 50), 0: (0, 100)}  # Δτ=0 (protected) goes on to the end
    assert res.best == 2 and res.plausible == (2,) and res.decisive
    assert res.env_steps == {0: 200, 1: 100, 2: 200}
    assert res.spend == pytest.approx(500 / (3 * 4 * 100))
    first = [x for x in res.looks if x.step == 50]
    assert [(x.aux, x.verdict) for x in first] == [(0, "protected"), (1, "drop")]
    assert first[1].lo == pytest.approx(4.9 - 9.51436 * math.sqrt(0.02) / math.sqrt(2), abs=1e-4)


def test_pending_work_is_what_the_next_look_lacks():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [0, 1, 2], range(4), STEPS, {})
    assert res.pending == tuple(Segment(c, 0, (0, 1), 0, 50) for c in (0, 1, 2))
    # With the data up to the first rung only, Δτ=1 is dropped there and the others go on.
    full = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    half = {c: {seed: {k: v for k, v in steps.items() if k <= 50} for seed, steps in d.items()}
            for c, d in full.items()}
    res = run_race(s, [0, 1, 2], range(4), STEPS, half)
    assert res.pending == (Segment(0, 0, (0, 1), 50, 100), Segment(2, 0, (0, 1), 50, 100))
    assert not res.finished and res.dropped == {1: (0, 50)}


def test_contested_candidate_gets_a_second_block_then_settles_within_epsilon():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=1.0, seeds_min=2, seeds_step=2,
                     seeds_max=4)
    # diffs (leader − other) 0.2, 0, 0.2, 0; α per look 0.1/3. Stage 0: mean 0.1, sd 0.1414,
    # half 9.5144 · 0.1 = 0.9514 → hi 1.051 > ε: contested. Stage 1 (4 seeds): sd 0.11547,
    # t_{1−0.1/3, 3} = 2.8213 → half 0.1629, hi 0.263 <= ε: settled — both plausible, and
    # that is a decisive answer. The second block trains straight to the end: no look at 50.
    # (Δτ 1 and 2 here: no protected reference.) Within ε is only claimed at the last rung.
    data = curves({1: [9.8, 10.0, 9.8, 10.0], 2: [10.0, 10.0, 10.0, 10.0]})
    res = run_race(s, [1, 2], range(4), STEPS, data)
    verdicts = [(x.stage, x.step, x.verdict) for x in res.looks]
    assert verdicts == [(0, 50, "keep"), (0, 100, "keep"), (1, 100, "settle")]
    assert res.looks[-1].hi == pytest.approx(0.1 + 2.82130 * 0.11547 / 2, abs=1e-4)
    assert res.plausible == (1, 2) and res.best == 2 and res.decisive
    assert res.seeds_used == {1: (0, 1, 2, 3), 2: (0, 1, 2, 3)}
    assert res.spend == 1.0 and res.seeds_needed is None


def test_undecided_when_seeds_run_out_says_how_many_would_do():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
                     seeds_max=4, futility=False)
    data = curves({0: [9.8, 10.0, 9.8, 10.0], 1: [10.0, 10.0, 10.0, 10.0]})
    res = run_race(s, [0, 1], range(4), STEPS, data)
    assert res.finished and not res.decisive and res.plausible == (0, 1)
    # Need t_{1−0.1/3, n−1} · 0.11547 / √n < 0.1: n = 6 gives 0.1101, n = 7 gives 0.0976.
    assert res.seeds_needed == 7
    assert seeds_for_margin(0.1, 0.11547, 0.0, 0.1 / 3) == 7
    assert seeds_for_margin(0.0, 1.0, 0.0, 0.025) is None  # a true tie at ε = 0: never


def test_decisions_ignore_extra_data_and_insertion_order():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    data = curves({0: [5.0, 5.2, 1, 1, 1, 1], 1: [5.0, 5.2, 9, 9], 2: [10.0, 10.0, 3, 3]})
    shuffled = {c: dict(reversed(list(data[c].items()))) for c in (2, 0, 1)}
    a = run_race(s, [0, 1, 2], range(4), STEPS, data)
    b = run_race(s, [0, 1, 2], range(4), STEPS, shuffled)
    assert a == b and a.dropped == {1: (0, 50), 0: (0, 100)}
    assert a.seeds_used[2] == (0, 1)  # seeds 2, 3 exist in the data but were never needed


def test_a_failed_candidate_leaves_the_race():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    data = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    res = run_race(s, [0, 1, 2], range(4), STEPS, data, failed=frozenset({2}))
    assert 2 not in res.plausible and res.env_steps[2] == 0
    assert res.best in (0, 1)


def test_leader_tie_goes_to_the_smaller_aux_delay():
    s = legacy(rungs=(1.0,), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=2)
    res = run_race(s, [0, 3, 5], range(2), STEPS, curves({0: [1, 2], 3: [4, 5], 5: [5, 4]}))
    assert res.best == 3  # 3 and 5 tie on the mean (4.5)


def test_when_every_candidate_failed_the_race_ends_undecided():
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [0, 1], range(4), STEPS, {}, failed=frozenset({0, 1}))
    assert res.finished and res.plausible == () and not res.decisive and res.best is None
    # one left: it is trained, and it is the (decisive) answer
    data = curves({1: [1.0, 2.0]})
    res = run_race(s, [0, 1], range(4), STEPS, data, failed=frozenset({0}))
    assert res.plausible == (1,) and res.decisive and res.best == 1


def test_a_later_block_never_drops_on_a_mid_budget_score():
    # The calibration bench's case: Δτ=2 learns slowly (60 at mid-budget, 80 at the end), Δτ=1
    # fast (70 → 79). At stage 0's last rung they are inseparable on 2 seeds; with 4 seeds at
    # mid-budget Δτ=2 would look clearly worse. Later blocks are judged at the end only, so
    # Δτ=2, the better candidate at the budget asked about, stays plausible.
    steps = [10 * i for i in range(1, 11)]
    noise = [0.0, 0.6, -0.4, 0.3]

    def curve(mid: float, end: float) -> dict[int, float]:
        return {t: (mid if t <= 50 else end) for t in steps}

    data = {0: {s: curve(30 + noise[s], 30 + noise[s]) for s in range(4)},
            1: {s: curve(70 + noise[s], 79 + 2 * noise[s]) for s in range(4)},
            2: {s: curve(60 - noise[s], 80 - 2 * noise[s]) for s in range(4)}}
    s = legacy(rungs=(0.5, 1.0), epsilon=0.0, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [0, 1, 2], range(4), steps, data)
    assert 2 in res.plausible and res.dropped.get(2) is None
    assert all(x.step == 100 for x in res.looks if x.stage > 0)


def test_futility_stops_spending_on_a_comparison_more_seeds_cannot_close():
    # Stage 0 (2 seeds): diffs 0.2, 0 → mean 0.1, sd 0.1414. At ε = 0 and α 0.1/3 a paired
    # test needs t_{1−α, n−1} · 0.1414 / √n < 0.1, i.e. 9–10 seeds (n = 8: 0.1085) — more than
    # seeds_max = 4: the second block cannot decide it, so the race stops after stage 0.
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
                     seeds_max=4)
    data = curves({1: [9.8, 10.0, 9.8, 10.0], 2: [10.0, 10.0, 10.0, 10.0]})
    res = run_race(s, [1, 2], range(4), STEPS, data)
    assert res.finished and not res.decisive and res.plausible == (1, 2)
    assert res.seeds_used == {1: (0, 1), 2: (0, 1)} and res.spend == pytest.approx(0.5)
    assert res.seeds_needed is not None and res.seeds_needed > 8
    # A comparison the next block can close gets it: diffs 0.2, 0.0 with ε = 1 close at n = 4.
    s1 = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=1.0, seeds_min=2,
                      seeds_step=2, seeds_max=4)
    res1 = run_race(s1, [1, 2], range(4), STEPS, data)
    assert res1.seeds_used == {1: (0, 1, 2, 3), 2: (0, 1, 2, 3)} and res1.decisive


def test_a_candidate_left_open_by_futility_keeps_the_answer_undecided():
    # Δτ=2 leads (10 on every seed). Δτ=1 trails by 0.2, 0 → futile at ε = 0 (needs 9–10
    # paired seeds > seeds_max 4), so it gets no second block; Δτ=3 trails by 2, 1.5 → the
    # second block can close it (3 seeds would) and drops it. Δτ=1 was never shown within ε:
    # plausible {1, 2}, not decisive, with the seeds the open comparison would need.
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
                     seeds_max=4)
    data = curves({1: [9.8, 10.0, 9.8, 10.0], 2: [10.0] * 4, 3: [8.0, 8.5, 8.0, 8.5]})
    res = run_race(s, [1, 2, 3], range(4), STEPS, data)
    assert res.dropped == {3: (1, 100)} and res.plausible == (1, 2)
    assert res.seeds_used[1] == (0, 1) and res.seeds_used[3] == (0, 1, 2, 3)
    assert not res.decisive and res.seeds_needed is not None and res.seeds_needed > 8


def test_a_lone_configuration_runs_every_seed_block_to_the_end():
    # A baseline (no Δτ) or a single Δτ has nothing to race: it is a table row and gets all
    # seeds_max seeds, every block at once, straight to the end (no rung), never fewer.
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [None], range(4), STEPS, {})
    assert res.pending == (Segment(None, 0, (0, 1), 0, 100), Segment(None, 1, (2, 3), 0, 100))
    first = {None: {seed: dict.fromkeys(STEPS, 1.0) for seed in (0, 1)}}
    res = run_race(s, [None], range(4), STEPS, first)
    assert not res.finished and res.pending == (Segment(None, 1, (2, 3), 0, 100),)
    gone = run_race(s, [None], range(4), STEPS, first, failed=frozenset({None}))
    assert gone.finished and gone.plausible == () and not gone.decisive
    assert answer_line("g", gone, s) == ("g: No Δτ to choose, and it failed: no score (see its "
                                         "trials' errors).")
    both = {None: {seed: dict.fromkeys(STEPS, float(seed)) for seed in range(4)}}
    res = run_race(s, [None], range(4), STEPS, both)
    assert res.finished and res.pending == () and res.seeds_used == {None: (0, 1, 2, 3)}
    assert res.env_steps == {None: 400} and res.spend == 1.0
    assert res.best is None and res.plausible == (None,) and res.decisive
    assert res.scores == {None: pytest.approx(1.5)}
    line = answer_line("Ant-v4 Δ=25 a-sac", res, s)
    assert line == ("Ant-v4 Δ=25 a-sac: No Δτ to choose: nothing compared (score 1.50 over 4 "
                    "seeds). 100 % of the full grid's env steps.")
    res = run_race(s, [3], range(4), STEPS, {3: both[None]})  # one Δτ: the same
    assert res.finished and res.seeds_used == {3: (0, 1, 2, 3)} and res.best == 3
    assert answer_line("g", res, s).startswith("g: Δτ = 3, the only candidate: nothing compared")


# ------------------------------------------------------- the defaults: spending, Holm, pool


def test_looks_spend_alpha_by_the_spending_function():
    # rungs 0.5/1, seeds 3 + 2 up to 7: looks at information 3/7 · 0.5 (mid-budget), then
    # 3/7, 5/7, 7/7 at the full budget.
    s = RaceSettings(rungs=(0.5, 1.0), seeds_min=3, seeds_step=2, seeds_max=7)
    plan = s.look_plan(seed_blocks(s, range(7)))
    assert [p.info for p in plan] == pytest.approx([1.5 / 7, 3 / 7, 5 / 7, 1.0])
    assert [p.final for p in plan] == [False, True, True, True]
    levels = sequential_levels(plan, 0.05, "pocock")
    assert levels[0] == pytest.approx(spent(1.5 / 7, 0.05, "pocock"))
    # Pocock spends evenly-ish; OBF keeps nearly all for the last look; both beat α / 4 there.
    obf = sequential_levels(plan, 0.05, "obf")
    assert obf[-1] > levels[-1] > 0.05 / 4 and obf[0] < 1e-4 < levels[0]
    # The race tests at those levels: a lone comparison's bound uses the look's level.
    data = curves({1: [7.0, 8.0, 9.0, 8.5, 8.0, 7.5, 9.0], 2: [10.0] * 7})
    res = run_race(replace(s, pool=False), [1, 2], range(7), STEPS, data)
    first_final = next(x for x in res.looks if x.step == 100)
    d = [3.0, 2.0, 1.0]
    half = student_t.isf(levels[1], 2) * float(np.std(d, ddof=1)) / math.sqrt(3)
    assert first_final.lo == pytest.approx(2.0 - half)


def test_holm_steps_down_over_one_looks_comparisons():
    # One look at α = 0.1. Paired p-values: Δτ=1 0.0511 (diffs 1, 2, 0.6), Δτ=2 0.0814
    # (diffs 1, 1.8, 0.2). Per pair both are below 0.1 and dropped; Holm tests the smaller at
    # 0.1/2 = 0.05 — it fails, so neither is dropped.
    data = curves({1: [9.0, 8.0, 9.4], 2: [9.0, 8.2, 9.8], 3: [10.0, 10.0, 10.0]})
    s = RaceSettings(rungs=(1.0,), confidence=0.9, seeds_min=3, seeds_max=3,
                     spending="bonferroni", pool=False)
    assert run_race(s, [1, 2, 3], range(3), STEPS, data).dropped == {}
    per_pair = run_race(replace(s, holm=False), [1, 2, 3], range(3), STEPS, data)
    assert per_pair.dropped == {1: (0, 100), 2: (0, 100)}


def test_pooled_variance_drops_where_one_pair_cannot():
    # Leader 4 = (10, 12, 11); each other candidate trails by 2 on average with differences
    # (2, 3, 1), (3, 1, 2), (1, 2, 3). Per pair: sd 1 on 2 df, T = 3.464, p = 0.0370. Pooled
    # (seeds as blocks): residual SS 6 on 6 df, σ² = 1, sd of a difference √2, T = 2.449 on
    # 6 df, p = 0.0249. At α = 0.03 only the pooled look drops them.
    lead = [10.0, 12.0, 11.0]
    gaps = {1: [2, 3, 1], 2: [3, 1, 2], 3: [1, 2, 3]}
    data = curves({c: [v - g for v, g in zip(lead, gs, strict=True)] for c, gs in gaps.items()}
                  | {4: lead})
    s = RaceSettings(rungs=(1.0,), confidence=0.97, seeds_min=3, seeds_max=3,
                     spending="bonferroni", holm=False)
    pooled = run_race(s, [1, 2, 3, 4], range(3), STEPS, data)
    assert pooled.dropped == {1: (0, 100), 2: (0, 100), 3: (0, 100)}
    assert [x.sd for x in pooled.looks] == pytest.approx([math.sqrt(2)] * 3)
    assert student_t.sf(2 / (math.sqrt(2) / math.sqrt(3)), 6) == pytest.approx(0.0249, abs=1e-4)
    alone = run_race(replace(s, pool=False), [1, 2, 3, 4], range(3), STEPS, data)
    assert alone.dropped == {} and {x.sd for x in alone.looks} == {1.0}


def test_futility_waits_for_enough_seeds_to_judge_the_spread():
    # The futility test's case: at 2 seeds the comparison looks hopeless (9–10 seeds needed),
    # but a spread judged on 2 seeds is too rough to give up on: with futility_min_seeds = 4
    # it gets its second block.
    data = curves({1: [9.8, 10.0, 9.8, 10.0], 2: [10.0, 10.0, 10.0, 10.0]})
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
               seeds_max=4)
    assert run_race(s, [1, 2], range(4), STEPS, data).seeds_used[1] == (0, 1)
    waited = run_race(replace(s, futility_min_seeds=4), [1, 2], range(4), STEPS, data)
    assert waited.seeds_used[1] == (0, 1, 2, 3)


def test_futility_judges_a_rough_spread_at_its_lower_bound():
    # Stage 0 (2 seeds): diffs 0.2, 0 → mean 0.1, sd 0.1414; ε = 0, α 0.1/4 per look (rungs
    # 0.5/1 and blocks 2 + 2 + 2: 4 looks). At the spread as seen a paired test needs more than
    # seeds_max = 6 seeds (t_{1−α, n−1} · 0.1414 / √n < 0.1 first at n = 11): futile, stop.
    # At its 90 % lower bound, 0.1414 · √(1 / χ²_{0.9, 1}) = 0.0860, n = 6 would do
    # (2.571 · 0.0860 / √6 = 0.090): the comparison gets its next block.
    data = curves({1: [9.8, 10.0, 9.8, 10.0, 9.8, 10.0], 2: [10.0] * 6})
    s = legacy(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
               seeds_max=6)
    assert run_race(s, [1, 2], range(6), STEPS, data).seeds_used[1] == (0, 1)
    lower = run_race(replace(s, futility_spread="lower"), [1, 2], range(6), STEPS, data)
    assert len(lower.seeds_used[1]) > 2
