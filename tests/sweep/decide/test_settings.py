"""The race's settings (adrl.sweep.decide.settings): parsing, seed blocks, rungs, looks."""

from __future__ import annotations

import pytest

from adrl.compare import sequential_levels
from adrl.errors import ConfigError
from adrl.sweep.decide.settings import parse_race, rung_steps, seed_blocks
from tests.sweep.decide.race_testing import legacy


def test_seed_blocks_stages_and_alpha_split():
    s = legacy(rungs=(0.5, 1.0), confidence=0.95, seeds_min=3, seeds_step=2, seeds_max=10)
    assert seed_blocks(s, range(12)) == [(0, 1, 2), (3, 4), (5, 6), (7, 8), (9,)]
    assert s.n_stages == 5
    # every rung of stage 0, then the last rung of each later block: 2 + 4 looks
    assert s.n_looks == 6
    levels = sequential_levels(s.look_plan(seed_blocks(s, range(12))), s.alpha, "bonferroni")
    assert levels == pytest.approx([0.05 / 6] * 6)


def test_rungs_round_up_to_evaluations():
    s = legacy(rungs=(0.25, 0.5, 1.0), seeds_min=2, seeds_max=2)
    assert rung_steps(s, [10 * i for i in range(1, 11)]) == [30, 50, 100]
    with pytest.raises(ConfigError, match="same evaluation"):
        rung_steps(legacy(rungs=(0.8, 1.0), seeds_min=2, seeds_max=2), [50, 100])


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


def test_parse_race_new_defaults_and_their_errors():
    s = parse_race({}, n_seeds=10)
    assert (s.spending, s.holm, s.pool, s.min_seeds_for_futility, s.futility_spread) == (
        "pocock", True, True, 3, "lower")
    with pytest.raises(ConfigError, match=r"pruner\.futility_spread='upper' must be"):
        parse_race({"futility_spread": "upper"}, n_seeds=10)
    assert parse_race({"futility_min_seeds": 3}, n_seeds=10).min_seeds_for_futility == 3
    with pytest.raises(ConfigError, match=r"pruner\.spending='even' must be one of"):
        parse_race({"spending": "even"}, n_seeds=10)
    with pytest.raises(ConfigError, match=r"futility_min_seeds=12 must be in \[2, seeds_cap=10\]"):
        parse_race({"futility_min_seeds": 12}, n_seeds=10)
    with pytest.raises(ConfigError, match=r"pruner\.holm"):
        parse_race({"holm": "yes"}, n_seeds=10)


# ---------------------------------------------------------------------------- the seed cap
def test_a_run_below_its_cap_is_a_prefix_of_the_caps_plan():
    """Information is spent up to the cap: the looks of a 4-seed run under cap 10 are the
    first looks of the 10-seed run's plan, at the same information and the same levels."""
    from adrl.sweep.decide.settings import RaceSettings

    short = RaceSettings(seeds_min=3, seeds_step=1, seeds_max=4, seeds_cap=10)
    full = RaceSettings(seeds_min=3, seeds_step=1, seeds_max=10, seeds_cap=10)
    assert short.cap == full.cap == 10 and short.n_looks == full.n_looks == 9
    plan_short = short.look_plan(seed_blocks(short, range(10)))
    plan_full = full.look_plan(seed_blocks(full, range(10)))
    assert plan_short == plan_full
    assert [p.info for p in plan_full][:3] == pytest.approx([0.15, 0.3, 0.4])
    assert sequential_levels(plan_short, 0.05, "pocock") == \
        sequential_levels(plan_full, 0.05, "pocock")
    # Without a cap the plan is the run's own (as before the cap existed): 4 seeds spend all α.
    own = RaceSettings(seeds_min=3, seeds_step=1, seeds_max=4)
    assert own.cap == 4 and [p.info for p in own.look_plan(seed_blocks(own, range(4)))
                             ] == pytest.approx([0.375, 0.75, 1.0])


def test_parse_race_shapes_the_plan_by_the_cap_and_refuses_a_cap_below_the_run():
    capped = parse_race({"seeds_cap": 40}, n_seeds=6)
    assert (capped.seeds_min, capped.seeds_step, capped.seeds_max, capped.cap) == (3, 3, 6, 40)
    # the same cap, more seeds now: the same shape (an extension continues the plan)
    more = parse_race({"seeds_cap": 40}, n_seeds=12)
    assert (more.seeds_min, more.seeds_step, more.cap) == (3, 3, 40)
    assert parse_race({}, n_seeds=6).seeds_cap is None and parse_race({}, n_seeds=6).cap == 6
    with pytest.raises(ConfigError, match=r"pruner\.seeds_cap=4 must be >= the seeds of this "
                                          r"run \(seeds_max=6\)"):
        parse_race({"seeds_cap": 4}, n_seeds=6)
    with pytest.raises(ConfigError, match=r"pruner\.seeds_max=2 must be >= seeds_min=3"):
        parse_race({"seeds_cap": 40}, n_seeds=2)  # the first look needs the cap's first block


def test_an_extension_within_the_cap_keeps_every_earlier_look():
    """The race on the same data, run to 4 seeds and to 10 under one cap: every look the
    4-seed run took is the 10-seed run's look, verdict and bounds alike."""
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.decide.settings import RaceSettings
    from tests.sweep.decide.race_testing import STEPS, curves

    data = curves({0: [59.36, 61.66, 59.68, 61.39, 61.62, 60.95, 59.1, 59.45, 60.83, 62.21],
                   1: [60.87, 62.37, 60.33, 61.35, 61.9, 61.09, 60.26, 60.08, 60.54, 61.22],
                   2: [50.0, 52.0, 49.0, 51.0, 50.5, 48.0, 52.5, 51.0, 50.0, 49.5]})
    kw = {"seeds_min": 3, "seeds_step": 1, "seeds_cap": 10, "epsilon": 0.1}
    four = run_race(RaceSettings(seeds_max=4, **kw), [0, 1, 2], range(10), STEPS, data)
    ten = run_race(RaceSettings(seeds_max=10, **kw), [0, 1, 2], range(10), STEPS, data)
    assert four.finished and not four.decisive and ten.decisive  # 4 seeds could not tell
    assert len(ten.looks) > len(four.looks) > 0
    assert ten.looks[: len(four.looks)] == four.looks
    assert 2 in four.dropped and four.dropped[2] == ten.dropped[2]
    # Re-planned (no cap: each run planned for its own seeds) the 4-seed looks differ.
    own = run_race(RaceSettings(seeds_max=4, **{**kw, "seeds_cap": None}), [0, 1, 2],
                   range(10), STEPS, data)
    assert [x.lo for x in own.looks] != [x.lo for x in four.looks]
