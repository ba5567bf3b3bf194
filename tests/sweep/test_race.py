"""The race's decision rule (adrl.sweep.race): hand-checkable numbers, no Ray."""

from __future__ import annotations

import math

import pytest

from adrl.errors import ConfigError
from adrl.sweep.race import (
    RaceSettings,
    Work,
    paired_bounds,
    parse_race,
    run_race,
    rung_steps,
    seed_blocks,
    seeds_for_margin,
)

STEPS = [25, 50, 75, 100]  # evaluation steps of a 100-step budget


def curves(scores: dict[int, list[float]]) -> dict:
    """Constant curves: candidate → seed → step → that seed's score (at every step)."""
    return {c: {seed: dict.fromkeys(STEPS, v) for seed, v in enumerate(vals)}
            for c, vals in scores.items()}


def test_paired_bounds_by_hand():
    # diffs 1, 2, 3: mean 2, sd 1, t_{0.95, 2} = 2.919986 → half width 2.919986 / √3 = 1.68585
    lo, hi = paired_bounds([1.0, 2.0, 3.0], 0.05)
    assert lo == pytest.approx(2 - 1.685857, abs=1e-5)
    assert hi == pytest.approx(2 + 1.685857, abs=1e-5)
    assert paired_bounds([0.5, 0.5], 0.01) == (0.5, 0.5)  # identical differences
    with pytest.raises(ValueError):
        paired_bounds([1.0], 0.05)


def test_seed_blocks_stages_and_alpha_split():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.95, seeds_min=3, seeds_step=2, seeds_max=10)
    assert seed_blocks(s, range(12)) == [(0, 1, 2), (3, 4), (5, 6), (7, 8), (9,)]
    assert s.n_stages == 5
    assert s.alpha_per_look == pytest.approx(0.05 / 10)


def test_rungs_round_up_to_evaluations():
    s = RaceSettings(rungs=(0.25, 0.5, 1.0), seeds_min=2, seeds_max=2)
    assert rung_steps(s, [10 * i for i in range(1, 11)]) == [30, 50, 100]
    with pytest.raises(ConfigError, match="same evaluation"):
        rung_steps(RaceSettings(rungs=(0.8, 1.0), seeds_min=2, seeds_max=2), [50, 100])


@pytest.mark.parametrize("args, match", [
    ({"seeds_min": 1}, "seeds_min=1 must be >= 2"),
    ({"rungs": [0.5, 0.9]}, "ending with 1.0"),
    ({"rungs": [0.5, 0.25, 1.0]}, "ascending"),
    ({"confidence": 1.0}, "confidence"),
    ({"epsilon": -1}, "epsilon"),
    ({"seeds_max": 5}, "seeds_max'=5 must be <= the profile's seeds \\(4\\)"),
    ({"patience": 2}, "pruner.patience' is unknown"),
])
def test_parse_race_refuses_bad_settings_naming_the_key(args, match):
    with pytest.raises(ConfigError, match=match):
        parse_race(args, n_seeds=4)


def test_parse_race_defaults():
    s = parse_race({}, n_seeds=10)
    assert (s.seeds_min, s.seeds_max, s.rungs, s.confidence) == (3, 10, (0.5, 1.0), 0.95)


def test_clear_loser_dropped_at_the_first_rung_reference_only_at_the_last():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    # 2 stages × 2 rungs = 4 looks: α per look 0.025, t_{0.975, 1} = 12.706.
    # Δτ=1 vs the leader Δτ=2: diffs 5, 4.8 → mean 4.9, sd 0.1414, half 1.2706 → lo 3.63 > 0.
    data = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    res = run_race(s, [0, 1, 2], range(4), STEPS, data)
    assert res.finished and res.pending == ()
    assert res.dropped == {1: (0, 50), 0: (0, 100)}  # Δτ=0 (protected) goes on to the end
    assert res.best == 2 and res.plausible == (2,) and res.decisive
    assert res.env_steps == {0: 200, 1: 100, 2: 200}
    assert res.spend == pytest.approx(500 / (3 * 4 * 100))
    first = [x for x in res.looks if x.step == 50]
    assert [(x.aux, x.verdict) for x in first] == [(0, "protected"), (1, "drop")]
    assert first[1].lo == pytest.approx(4.9 - 12.7062 * math.sqrt(0.02) / math.sqrt(2), abs=1e-3)


def test_pending_work_is_what_the_next_look_lacks():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [0, 1, 2], range(4), STEPS, {})
    assert res.pending == tuple(Work(c, 0, (0, 1), 0, 50) for c in (0, 1, 2))
    # With the data up to the first rung only, Δτ=1 is dropped there and the others go on.
    full = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    half = {c: {seed: {k: v for k, v in steps.items() if k <= 50} for seed, steps in d.items()}
            for c, d in full.items()}
    res = run_race(s, [0, 1, 2], range(4), STEPS, half)
    assert res.pending == (Work(0, 0, (0, 1), 50, 100), Work(2, 0, (0, 1), 50, 100))
    assert not res.finished and res.dropped == {1: (0, 50)}


def test_contested_candidate_gets_a_second_block_then_settles_within_epsilon():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, epsilon=1.0, seeds_min=2, seeds_step=2,
                     seeds_max=4)
    # diffs (leader Δτ=1 − Δτ=0) 0.2, 0, 0.2, 0. Stage 0: mean 0.1, sd 0.1414, half 1.2706 →
    # hi 1.37 > ε: contested. Stage 1 (4 seeds): sd 0.11547, t_{0.975, 3} = 3.1824 →
    # half 0.1837, hi 0.284 <= ε: settled — both plausible, and that is a decisive answer.
    # (Δτ 1 and 2 here: no protected reference.) Within ε is only claimed at the last rung.
    data = curves({1: [9.8, 10.0, 9.8, 10.0], 2: [10.0, 10.0, 10.0, 10.0]})
    res = run_race(s, [1, 2], range(4), STEPS, data)
    verdicts = [(x.stage, x.step, x.verdict) for x in res.looks]
    assert verdicts == [(0, 50, "keep"), (0, 100, "keep"), (1, 50, "keep"), (1, 100, "settle")]
    assert res.looks[-1].hi == pytest.approx(0.1 + 3.18245 * 0.11547 / 2, abs=1e-4)
    assert res.plausible == (1, 2) and res.best == 2 and res.decisive
    assert res.seeds_used == {1: (0, 1, 2, 3), 2: (0, 1, 2, 3)}
    assert res.spend == 1.0 and res.seeds_needed is None


def test_undecided_when_seeds_run_out_says_how_many_would_do():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, epsilon=0.0, seeds_min=2, seeds_step=2,
                     seeds_max=4)
    data = curves({0: [9.8, 10.0, 9.8, 10.0], 1: [10.0, 10.0, 10.0, 10.0]})
    res = run_race(s, [0, 1], range(4), STEPS, data)
    assert res.finished and not res.decisive and res.plausible == (0, 1)
    # Need t_{0.975, n−1} · 0.11547 / √n < 0.1: n = 7 gives 0.107, n = 8 gives 0.0966.
    assert res.seeds_needed == 8
    assert seeds_for_margin(0.1, 0.11547, 0.0, 0.025) == 8
    assert seeds_for_margin(0.0, 1.0, 0.0, 0.025) is None  # a true tie at ε = 0: never


def test_decisions_ignore_extra_data_and_insertion_order():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    data = curves({0: [5.0, 5.2, 1, 1, 1, 1], 1: [5.0, 5.2, 9, 9], 2: [10.0, 10.0, 3, 3]})
    shuffled = {c: dict(reversed(list(data[c].items()))) for c in (2, 0, 1)}
    a = run_race(s, [0, 1, 2], range(4), STEPS, data)
    b = run_race(s, [0, 1, 2], range(4), STEPS, shuffled)
    assert a == b and a.dropped == {1: (0, 50), 0: (0, 100)}
    assert a.seeds_used[2] == (0, 1)  # seeds 2, 3 exist in the data but were never needed


def test_a_failed_candidate_leaves_the_race():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    data = curves({0: [5.0, 5.2], 1: [5.0, 5.2], 2: [10.0, 10.0]})
    res = run_race(s, [0, 1, 2], range(4), STEPS, data, failed=frozenset({2}))
    assert 2 not in res.plausible and res.env_steps[2] == 0
    assert res.best in (0, 1)


def test_leader_tie_goes_to_the_smaller_aux_delay():
    s = RaceSettings(rungs=(1.0,), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=2)
    res = run_race(s, [0, 3, 5], range(2), STEPS, curves({0: [1, 2], 3: [4, 5], 5: [5, 4]}))
    assert res.best == 3  # 3 and 5 tie on the mean (4.5)


def test_when_every_candidate_failed_the_race_ends_undecided():
    s = RaceSettings(rungs=(0.5, 1.0), confidence=0.9, seeds_min=2, seeds_step=2, seeds_max=4)
    res = run_race(s, [0, 1], range(4), STEPS, {}, failed=frozenset({0, 1}))
    assert res.finished and res.plausible == () and not res.decisive and res.best is None
    # one left: it is trained, and it is the (decisive) answer
    data = curves({1: [1.0, 2.0]})
    res = run_race(s, [0, 1], range(4), STEPS, data, failed=frozenset({0}))
    assert res.plausible == (1,) and res.decisive and res.best == 1
