"""The race's settings: its knobs, validated once, and the schedule they fix (pure).

:class:`RaceSettings` holds the knobs of a spec's ``pruner: {type: race, ...}``, and
:func:`parse_race` reads them from the spec. With a spec's seeds and evaluation steps they fix
the race's schedule: the seed blocks (:func:`seed_blocks`), each rung's env step
(:func:`rung_steps`), the evaluations a seed's score averages (:func:`score_window`) and every
look the race can take (:meth:`RaceSettings.look_plan`). How the race runs on them:
:mod:`adrl.sweep.decide.race`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from adrl.compare import SPENDING, LookPlan
from adrl.errors import ConfigError

# Bartlett's p below which the look's spreads count as unlike (no pooling): a liberal bar, so
# pooling needs data that look alike rather than data that merely fail to look different.
POOL_HOMOGENEITY = 0.2

# Candidates are keyed by Δτ (None for algorithms without an auxiliary task).
Candidate = int | None


@dataclass(frozen=True)
class RaceSettings:
    """The race's knobs, validated once (spec key ``pruner: {type: race, ...}``).

    Attributes:
        rungs: ascending budget fractions in (0, 1], the last one 1.0.
        confidence: 1 − α over all looks (e.g. 0.95).
        epsilon: indifference margin in score units (return): a candidate within ε of the
            leader counts as just as good.
        seeds_min: seeds in the first block (≥ 2: a paired test needs two differences).
        seeds_step: seeds in every later block (≥ 1).
        seeds_max: seeds a candidate may get in this run (≥ seeds_min).
        seeds_cap: the seeds the race is planned for (≥ seeds_max; None: ``seeds_max``). α is
            spent over the information up to the cap, so a run that stops at ``seeds_max``
            below it spends less than α, and an extension to more seeds (up to the cap)
            continues the same plan: every earlier look keeps its level and its decisions, and
            the whole path errs at most α (docs/race.md, "Extending a race"). Futility and the
            seeds an open comparison needs are judged against the cap.
        window: evaluations averaged into a seed's score (None: those in the last 10 % of
            the budget, at least 1).
        protect: the candidate never dropped before the last rung (the report's reference).
        futility: give a contested candidate more seeds only while its comparison with the
            leader could close within ``seeds_max`` paired seeds at the current estimates
            (otherwise it stays plausible and the race stops spending on it).
        futility_min_seeds: futility may stop a comparison only once it has this many
            paired seeds (None: ``seeds_min``, i.e. from the first look on; the rough 3-seed
            spread is handled by ``futility_spread``).
        spending: how α is spread over the looks (:mod:`adrl.compare`): ``pocock`` (the
            default: Lan–DeMets Pocock type, the calibration's choice: early looks get enough
            α to drop clear losers before they cost seeds), ``obf`` (O'Brien–Fleming type:
            little early, most at the last look; more power at the end, more spend) or
            ``bonferroni`` (α / n_looks at every look).
        holm: Holm's step-down over the comparisons of one look (family-wise over the
            candidates); False tests each comparison at the look's level (per pair).
        futility_spread: the spread futility judges a comparison by: ``lower`` (default) its
            90 % lower confidence bound, so futility gives up only when even a smaller spread
            than seen could not close the comparison within ``seeds_max`` — a 3-seed spread is
            rough, and a clear loser keeps getting the seeds that drop it; ``point`` the
            spread as seen.
        epsilon_fraction: ε as a fraction of the group's score scale (spec ``epsilon: 2%``;
            :meth:`adrl.sweep.spec.SweepSpec.race_for` resolves it per group into
            ``epsilon``); None: ``epsilon`` is in return units as given.
        pool: pool the error variance over the look's candidates (seeds as blocks, a
            two-way layout; :func:`adrl.compare.pooled_tests`) where Bartlett's test finds
            their spreads alike; otherwise, and with False, each pair's own spread.
    """

    rungs: tuple[float, ...] = (0.5, 1.0)
    confidence: float = 0.95
    epsilon: float = 0.0
    seeds_min: int = 3
    seeds_step: int = 2
    seeds_max: int = 3
    window: int | None = None
    protect: Candidate = 0
    futility: bool = True
    futility_min_seeds: int | None = None
    spending: str = "pocock"
    holm: bool = True
    pool: bool = True
    epsilon_fraction: float | None = None
    futility_spread: str = "lower"
    seeds_cap: int | None = None

    def __post_init__(self) -> None:
        r = self.rungs
        if not r or any(not 0.0 < f <= 1.0 for f in r) or list(r) != sorted(set(r)) \
                or r[-1] != 1.0:
            raise ConfigError(f"pruner.rungs={list(r)} must be ascending fractions in (0, 1] "
                              "ending with 1.0")
        if not 0.5 <= self.confidence < 1.0:
            raise ConfigError(f"pruner.confidence={self.confidence} must be in [0.5, 1)")
        if not (math.isfinite(self.epsilon) and self.epsilon >= 0.0):
            raise ConfigError(f"pruner.epsilon={self.epsilon} must be a number >= 0")
        if self.seeds_min < 2:
            raise ConfigError(f"pruner.seeds_min={self.seeds_min} must be >= 2 "
                              "(a paired test needs two seeds)")
        if self.seeds_step < 1:
            raise ConfigError(f"pruner.seeds_step={self.seeds_step} must be >= 1")
        if self.seeds_max < self.seeds_min:
            raise ConfigError(f"pruner.seeds_max={self.seeds_max} must be >= "
                              f"seeds_min={self.seeds_min}")
        if self.seeds_cap is not None and self.seeds_cap < self.seeds_max:
            raise ConfigError(f"pruner.seeds_cap={self.seeds_cap} must be >= the seeds of "
                              f"this run (seeds_max={self.seeds_max}); to plan for more "
                              "seeds, raise the cap")
        if self.window is not None and self.window < 1:
            raise ConfigError(f"score.window={self.window} must be >= 1")
        if self.spending not in SPENDING:
            raise ConfigError(f"pruner.spending={self.spending!r} must be one of "
                              f"{list(SPENDING)}")
        if self.futility_spread not in ("lower", "point"):
            raise ConfigError(f"pruner.futility_spread={self.futility_spread!r} must be "
                              "'lower' or 'point'")
        if self.futility_min_seeds is not None and not \
                2 <= self.futility_min_seeds <= self.cap:
            raise ConfigError(f"pruner.futility_min_seeds={self.futility_min_seeds} must be "
                              f"in [2, seeds_cap={self.cap}]")

    @property
    def cap(self) -> int:
        """The seeds the race is planned for: ``seeds_cap``, else ``seeds_max``."""
        return self.seeds_cap if self.seeds_cap is not None else self.seeds_max

    @property
    def n_stages(self) -> int:
        """Seed blocks a candidate can get in this run: the first, then ``seeds_step`` at a
        time, up to ``seeds_max``."""
        return 1 + math.ceil((self.seeds_max - self.seeds_min) / self.seeds_step)

    @property
    def n_looks(self) -> int:
        """Every look the race is planned for (up to the cap): each rung of stage 0, the last
        rung of later stages."""
        return len(self.rungs) + math.ceil((self.cap - self.seeds_min) / self.seeds_step)

    @property
    def alpha(self) -> float:
        """The race's error budget, 1 − confidence, spread over its looks."""
        return 1.0 - self.confidence

    @property
    def min_seeds_for_futility(self) -> int:
        return self.futility_min_seeds if self.futility_min_seeds is not None else \
            self.seeds_min

    def look_plan(self, blocks: Sequence[Sequence[int]]) -> tuple[LookPlan, ...]:
        """Every look the race is planned for, with its information fraction: these seed
        blocks, then (below the cap) blocks of ``seeds_step`` up to ``seeds_cap``.

        Stage 0 looks at each rung (information: its seeds / the cap × the rung's budget
        fraction); stage j ≥ 1 at the full budget only (its cumulative seeds / the cap). A
        run's looks are a prefix of its cap's plan, whatever its ``seeds_max``.
        """
        lengths = [len(b) for b in blocks]
        total = sum(lengths)
        while total < self.cap:
            lengths.append(min(self.seeds_step, self.cap - total))
            total += lengths[-1]
        sizes = np.cumsum(lengths)
        n_all = float(sizes[-1])
        plan = [LookPlan(sizes[0] / n_all * f, f == self.rungs[-1]) for f in self.rungs]
        plan += [LookPlan(n / n_all, True) for n in sizes[1:]]
        return tuple(plan)


# ε when a spec names none: 2 % of the group's score scale (delay-free − random return, from
# the paper's references or a toy's exact solver), so "as good" means the same on Ant as on
# Pendulum; a spec gives return units (epsilon: 5) or another share (epsilon: 1%).
DEFAULT_EPSILON = "2%"


def parse_race(args: Mapping[str, Any], n_seeds: int, window: int | None = None) -> RaceSettings:
    """Race settings from the spec's ``pruner`` arguments.

    Args:
        args: ``pruner`` mapping less ``type`` (rungs, confidence, epsilon, seeds_min,
            seeds_step, seeds_max).
        n_seeds: seeds the spec's profile lists (the default and the cap of ``seeds_max``).
        window: the spec's ``score.window``.

    Raises:
        ConfigError: naming ``pruner.<key>``.
    """
    allowed = {"rungs", "confidence", "epsilon", "seeds_min", "seeds_step", "seeds_max",
               "seeds_cap", "futility", "futility_min_seeds", "futility_spread", "spending",
               "holm", "pool"}
    bad = sorted(set(args) - allowed)
    if bad:
        raise ConfigError(f"spec key 'pruner.{bad[0]}' is unknown for the race; "
                          f"allowed {sorted(allowed)}")

    def number(key: str, default: float) -> float:
        value = args.get(key, default)
        if key == "epsilon" and isinstance(value, str):
            return 0.0  # a fraction of the scale (below), resolved per group
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be a number")
        return float(value)

    def integer(key: str, default: int) -> int:
        value = args.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be an integer")
        return value

    rungs = args.get("rungs", [0.5, 1.0])
    if not isinstance(rungs, (list, tuple)) or not all(
            isinstance(f, (int, float)) and not isinstance(f, bool) for f in rungs):
        raise ConfigError(f"spec key 'pruner.rungs'={rungs!r} must be a list of fractions")
    seeds_max = integer("seeds_max", n_seeds)
    if seeds_max > n_seeds:
        raise ConfigError(f"spec key 'pruner.seeds_max'={seeds_max} must be <= the profile's "
                          f"seeds ({n_seeds})")
    # The plan's shape (first block, later blocks) follows the cap, so a run of fewer seeds
    # under one cap is a prefix of the same plan (an extension continues it).
    cap = integer("seeds_cap", seeds_max) if args.get("seeds_cap") is not None else seeds_max
    seeds_min = integer("seeds_min", min(3, cap))
    return RaceSettings(
        rungs=tuple(float(f) for f in rungs), confidence=number("confidence", 0.95),
        epsilon=number("epsilon", 0.0), seeds_min=seeds_min,
        seeds_step=integer("seeds_step", max(1, min(seeds_min, cap - seeds_min) or 1)),
        seeds_max=seeds_max, seeds_cap=None if args.get("seeds_cap") is None else cap,
        window=window, futility=_flag("futility", args),
        futility_min_seeds=(None if args.get("futility_min_seeds") is None
                            else integer("futility_min_seeds", 0)),
        spending=str(args.get("spending", "pocock")), holm=_flag("holm", args),
        pool=_flag("pool", args), futility_spread=str(args.get("futility_spread", "lower")),
        epsilon_fraction=_fraction(args.get("epsilon", DEFAULT_EPSILON)))


def _fraction(value: Any) -> float | None:
    """``"2%"`` → 0.02; a number (return units) → None."""
    if not isinstance(value, str):
        return None
    text = value.strip()
    try:
        if not text.endswith("%"):
            raise ValueError(text)
        frac = float(text[:-1]) / 100.0
    except ValueError:
        raise ConfigError(f"spec key 'pruner.epsilon'={value!r} must be a number (return "
                          "units) or a percentage of the score scale, e.g. 2%") from None
    if not (math.isfinite(frac) and 0.0 <= frac < 1.0):
        raise ConfigError(f"spec key 'pruner.epsilon'={value!r} must be in [0%, 100%)")
    return frac


def _flag(key: str, args: Mapping[str, Any]) -> bool:
    value = args.get(key, True)
    if not isinstance(value, bool):
        raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be true or false")
    return value


# ---------------------------------------------------------------------------- schedule facts
def seed_blocks(settings: RaceSettings, seeds: Sequence[int]) -> list[tuple[int, ...]]:
    """The seed ids of each block: ``seeds_min`` first, then ``seeds_step`` at a time."""
    pool = list(seeds)[: settings.seeds_max]
    blocks = [tuple(pool[: settings.seeds_min])]
    for start in range(settings.seeds_min, len(pool), settings.seeds_step):
        blocks.append(tuple(pool[start: start + settings.seeds_step]))
    return blocks


def rung_steps(settings: RaceSettings, eval_steps: Sequence[int]) -> list[int]:
    """Each rung's env step: the first evaluation at or after its fraction of the budget."""
    total = eval_steps[-1]
    out: list[int] = []
    for f in settings.rungs:
        step = next(s for s in eval_steps if s >= f * total - 1e-9)
        if out and step == out[-1]:
            raise ConfigError(f"pruner.rungs: fraction {f} falls on the same evaluation "
                              f"(step {step}) as the rung before; space them out")
        out.append(step)
    return out


def score_window(settings: RaceSettings, eval_steps: Sequence[int]) -> int:
    """Evaluations per score: ``window``, else those in the last 10 % of the budget (≥ 1)."""
    if settings.window is not None:
        return settings.window
    total = eval_steps[-1]
    return max(1, sum(1 for s in eval_steps if s > 0.9 * total))
