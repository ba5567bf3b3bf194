"""What the race's tests share: a small budget, constant curves, hand-checkable settings."""

from __future__ import annotations

from adrl.sweep.decide.settings import RaceSettings

STEPS = [25, 50, 75, 100]  # evaluation steps of a 100-step budget


def legacy(**kw) -> RaceSettings:
    """The race with α split evenly over the looks, each pair on its own spread and futility
    from the first look: its numbers are small enough to check by hand, and the mechanism
    they check (rungs, blocks, pending work, futility) is the same under the defaults."""
    return RaceSettings(spending="bonferroni", holm=False, pool=False,
                        futility_min_seeds=2, futility_spread="point", **kw)


def curves(scores: dict[int, list[float]]) -> dict:
    """Constant curves: candidate → seed → step → that seed's score (at every step)."""
    return {c: {seed: dict.fromkeys(STEPS, v) for seed, v in enumerate(vals)}
            for c, vals in scores.items()}
