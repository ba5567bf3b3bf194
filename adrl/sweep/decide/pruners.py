"""Pruners by name: a pure-Optuna registry (no Ray), and the ``peer`` pruner.

Adding a pruner touches this module only: write a factory ``(args, budget) -> BasePruner`` and
:func:`register` it under a name; specs accept the name at once (``pruner: {type: NAME, ...}``,
its other keys are the factory's arguments) and the sweep's Tune glue
(``adrl.sweep.run.optuna_pruning.OptunaPruningScheduler``) asks it at every evaluation.
docs/pruners.md walks through an example.

Every entry says whether its decisions are *timing-independent*: the race (decisions on whole
rungs, see ``adrl.sweep.decide.race``), ``none`` and ``threshold`` (a rule on the trial's own
values) are. The other Optuna pruners decide when a trial reports, on whatever its peers have
reported by then, so worker count and machine load can change what they prune.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import optuna

from adrl.errors import ConfigError

# What the runner does with an entry: ask an Optuna pruner ("optuna"), run the race ("race"),
# use Ray's ASHAScheduler ("ray"), or prune nothing ("none").
KINDS = ("optuna", "race", "ray", "none")
Factory = Callable[[dict[str, Any], Any], "optuna.pruners.BasePruner | None"]


@dataclass(frozen=True)
class PrunerEntry:
    """One registered pruner.

    Attributes:
        name: the spec's ``pruner.type``.
        kind: one of :data:`KINDS`.
        factory: ``(arguments, budget) -> BasePruner`` (kind "optuna"), else None.
        warmup_arg: the factory argument that the spec's ``warmup`` fraction sets, in env
            steps (e.g. ``n_warmup_steps``); None if ``warmup`` does not apply.
        timing_independent: decisions are a pure function of (spec, seeds).
        summary: one line for docs and errors.
        compares_peers: the verdict depends on other trials' values (median, peer, ...), so
            the glue judges a candidate at step s only once the reference has reported s.
            A rule on the trial's own values alone (threshold) is judged at once, which makes
            its outcome independent of timing too.
    """

    name: str
    kind: str
    factory: Factory | None
    warmup_arg: str | None
    timing_independent: bool
    summary: str
    compares_peers: bool = True


REGISTRY: dict[str, PrunerEntry] = {}


def register(name: str, *, kind: str = "optuna", warmup_arg: str | None = None,
             timing_independent: bool = False, summary: str = "",
             compares_peers: bool = True) -> Callable[[Factory], Factory]:
    """Decorator: register ``factory`` under ``name`` (a name is registered once)."""
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r} must be one of {KINDS}")

    def add(factory: Factory) -> Factory:
        if name in REGISTRY:
            raise ValueError(f"pruner {name!r} is registered twice")
        REGISTRY[name] = PrunerEntry(name, kind, factory if kind == "optuna" else None,
                                     warmup_arg, timing_independent, summary, compares_peers)
        return factory
    return add


def names() -> tuple[str, ...]:
    """Registered pruner names, the race first (the default)."""
    return tuple(REGISTRY)


def entry(name: str) -> PrunerEntry:
    """The registry entry of ``name``.

    Raises:
        ConfigError: unknown name, listing the known ones.
    """
    if name not in REGISTRY:
        raise ConfigError(f"spec key 'pruner.type': {name!r} is unknown; choose {names()}")
    return REGISTRY[name]


def make_pruner(name: str, args: Mapping[str, Any],
                budget: Any) -> optuna.pruners.BasePruner | None:
    """The Optuna pruner a spec asks for (None for kinds race, ray and none).

    Resource-based pruners count *env steps*: defaults are ``min_resource = eval_interval``
    and ``max_resource = total_steps``. ``warmup`` (a fraction of the budget during which
    nobody is pruned: small Δτ learns faster but may end worse, so judging too early would
    favour it) sets the entry's ``warmup_arg``.

    Raises:
        ConfigError: unknown pruner or bad arguments, naming ``pruner.<arg>``.
    """
    e = entry(name)
    kwargs = dict(args)
    warmup = kwargs.pop("warmup", None)
    if warmup is not None:
        if isinstance(warmup, bool) or not isinstance(warmup, (int, float)) \
                or not 0.0 <= warmup < 1.0:
            raise ConfigError(f"spec key 'pruner.warmup'={warmup!r} must be a fraction in [0, 1)")
        if e.warmup_arg is None:
            raise ConfigError(f"spec key 'pruner.warmup' does not apply to pruner {name!r}")
        steps = int(warmup * budget.total_steps)
        if e.warmup_arg in ("min_resource", "grace_period"):
            steps = max(budget.eval_interval, steps)
        kwargs.setdefault(e.warmup_arg, steps)
    if e.kind == "ray":  # ASHA: check its arguments here, Ray builds it (runner)
        bad = sorted(set(kwargs) - {"grace_period", "reduction_factor"})
        if bad:
            raise ConfigError(f"spec key 'pruner' ({name}): unexpected keyword argument "
                              f"{bad[0]!r}")
        return None
    if e.factory is None:
        if e.kind == "none" and kwargs:  # nothing would read them: refuse, don't drop them
            raise ConfigError(f"spec key 'pruner' ({name}): takes no arguments, got "
                              f"{sorted(kwargs)}")
        return None
    try:
        return e.factory(kwargs, budget)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"spec key 'pruner' ({name}): {err}") from err


# ---------------------------------------------------------------------------- the registry
register("race", kind="race", timing_independent=True,
         summary="synchronous rungs, paired tests, adaptive seeds (adrl.sweep.decide.race)")(
    lambda args, budget: None)
register("none", kind="none", timing_independent=True, summary="run every candidate to the end")(
    lambda args, budget: None)


@register("median", warmup_arg="n_warmup_steps",
          summary="Optuna MedianPruner (compares with COMPLETE trials only)")
def _median(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    args.setdefault("n_startup_trials", 1)
    return optuna.pruners.MedianPruner(**args)


@register("percentile", warmup_arg="n_warmup_steps", summary="Optuna PercentilePruner")
def _percentile(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    args.setdefault("percentile", 25.0)
    args.setdefault("n_startup_trials", 1)
    return optuna.pruners.PercentilePruner(**args)


@register("peer", warmup_arg="n_warmup_steps",
          summary="below the percentile of every other trial's value at the same step")
def _peer(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    return PeerPercentilePruner(**args)


@register("successive-halving", warmup_arg="min_resource",
          summary="Optuna SuccessiveHalvingPruner over env steps")
def _successive_halving(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    args.setdefault("min_resource", budget.eval_interval)
    args.setdefault("reduction_factor", 2)
    return optuna.pruners.SuccessiveHalvingPruner(**args)


@register("hyperband", warmup_arg="min_resource", summary="Optuna HyperbandPruner over env steps")
def _hyperband(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    args.setdefault("min_resource", budget.eval_interval)
    args.setdefault("max_resource", budget.total_steps)
    args.setdefault("reduction_factor", 2)
    return optuna.pruners.HyperbandPruner(**args)


@register("threshold", summary="Optuna ThresholdPruner (lower/upper bounds)",
          timing_independent=True, compares_peers=False)
def _threshold(args: dict[str, Any], budget: Any) -> optuna.pruners.BasePruner:
    return optuna.pruners.ThresholdPruner(**args)


register("asha", kind="ray", warmup_arg="grace_period",
         summary="Ray Tune's ASHAScheduler (time attribute: env steps)")(
    lambda args, budget: None)


class PeerPercentilePruner(optuna.pruners.BasePruner):
    """Prune a trial that trails its peers at the same step for ``patience`` evaluations.

    At the trial's latest step s (after ``n_warmup_steps``), the peers are all *other* trials
    of the study with a value at s: complete, running and pruned ones alike (a pruned trial
    reached s before it was stopped). The trial is pruned when its value is worse than the
    ``percentile`` of the peers' values at s (50 = median; for a maximised study "worse"
    means below) at each of its last ``patience`` evaluation steps that had at least
    ``n_min_peers`` peers. ``patience`` > 1 keeps one noisy evaluation from condemning a
    candidate.

    Optuna's :class:`~optuna.pruners.PercentilePruner` uses completed trials only; in a sweep
    whose workers run candidates side by side that leaves the early candidates unjudged.

    Args:
        percentile: in [0, 100]; the trial must reach this percentile of its peers.
        n_warmup_steps: no verdict before this step.
        n_min_peers: the fewest peers a comparison needs (≥ 1).
        patience: consecutive trailing evaluations needed (≥ 1).
    """

    def __init__(self, percentile: float = 50.0, n_warmup_steps: int = 0, n_min_peers: int = 1,
                 patience: int = 1):
        checks = [("percentile", percentile, 0.0 <= float(percentile) <= 100.0, "in [0, 100]"),
                  ("n_warmup_steps", n_warmup_steps, int(n_warmup_steps) >= 0, ">= 0"),
                  ("n_min_peers", n_min_peers, int(n_min_peers) >= 1, ">= 1"),
                  ("patience", patience, int(patience) >= 1, ">= 1")]
        for name, value, ok, rule in checks:
            if isinstance(value, bool) or not ok:
                raise ValueError(f"{name}={value!r} must be {rule}")
        self.percentile = float(percentile)
        self.n_warmup_steps = int(n_warmup_steps)
        self.n_min_peers = int(n_min_peers)
        self.patience = int(patience)

    def prune(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> bool:
        own = trial.intermediate_values
        if not own or max(own) < self.n_warmup_steps:
            return False
        others = [t.intermediate_values for t in study.get_trials(deepcopy=False)
                  if t.number != trial.number]
        maximize = study.direction == optuna.study.StudyDirection.MAXIMIZE
        # A maximised study prunes below the percentile; a minimised one above 100 - it.
        q = self.percentile if maximize else 100.0 - self.percentile
        trailing = 0
        for step in sorted(own, reverse=True):  # the latest evaluations first
            if step < self.n_warmup_steps:
                break
            peers = [v[step] for v in others if step in v and math.isfinite(v[step])]
            if len(peers) < self.n_min_peers:
                continue  # nobody to compare with at this step: it neither counts nor resets
            bar = float(np.percentile(peers, q))
            if (own[step] < bar) if maximize else (own[step] > bar):
                trailing += 1
                if trailing >= self.patience:
                    return True
            else:
                return False
        return False
