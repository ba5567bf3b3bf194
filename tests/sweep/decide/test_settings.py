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
    with pytest.raises(ConfigError, match=r"futility_min_seeds=12 must be in \[2, seeds_max=10\]"):
        parse_race({"futility_min_seeds": 12}, n_seeds=10)
    with pytest.raises(ConfigError, match=r"pruner\.holm"):
        parse_race({"holm": "yes"}, n_seeds=10)
