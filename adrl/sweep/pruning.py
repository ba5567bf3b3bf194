"""Optuna pruning inside a Ray Tune run.

Ray's ``OptunaSearch`` creates its study with a ``NopPruner`` and tells every stopped trial
as COMPLETE. Two small pieces fix that:

* :class:`StudySearch` — ``OptunaSearch`` that reports intermediate values under the trial's
  *env step* (not Tune's iteration counter), tells a trial that stopped before the budget as
  PRUNED (FAIL when it errored), and tags each Optuna trial with its Tune trial id.
* :class:`OptunaPruningScheduler` — a Tune ``TrialScheduler``: on every result it writes the
  intermediate value into the Optuna trial and asks a real Optuna pruner (median, successive
  halving, hyperband, ...) whether to stop; STOP kills the trial's actor, so a pruned trial
  stops using CPU at the report that condemned it.
* :class:`PeerPercentilePruner` — an Optuna pruner that compares a trial with the values its
  *peers* reported at the same step, running trials included. Optuna's median/percentile
  pruners only look at COMPLETE trials, so on 2 workers the candidate launched beside the
  reference could never be judged (spec pruner type ``peer``).

Soundness rules (see docs/sweep.md):

* one study per (env, Δ, p, algo) group, so only like is compared with like;
* one Optuna trial per Δτ *candidate*, whose intermediate value at step s is the **mean over
  all its seeds** of the evaluation return at s (the trainable runs the seeds in lockstep) —
  the pruner never sees a single seed;
* the reference candidate Δτ=0 (BPQL-equivalent) is never pruned, and no trial is pruned at
  its final evaluation (it has finished; pruning would only hide a result).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any, cast

import numpy as np
import optuna
from optuna.trial import TrialState
from ray.tune.schedulers import FIFOScheduler, TrialScheduler
from ray.tune.search.optuna import OptunaSearch

from adrl.errors import ConfigError

METRIC = "score"
STEP = "step"


def make_pruner(name: str, args: Mapping[str, Any],
                budget: Any) -> optuna.pruners.BasePruner | None:
    """The Optuna pruner a spec asks for (None for ``asha``, which is Ray's own scheduler).

    Resource-based pruners count *env steps*: defaults are ``min_resource = eval_interval``
    and ``max_resource = total_steps``.

    Raises:
        ConfigError: unknown pruner or bad arguments, naming ``pruner.<arg>``.
    """
    p = optuna.pruners
    kwargs = dict(args)
    # `warmup`: the fraction of the budget during which nobody is pruned. Small Δτ learns
    # faster but may end worse, so judging too early would favour it.
    warmup = kwargs.pop("warmup", None)
    if warmup is not None:
        if isinstance(warmup, bool) or not isinstance(warmup, (int, float)) \
                or not 0.0 <= warmup < 1.0:
            raise ConfigError(f"spec key 'pruner.warmup'={warmup!r} must be a fraction in [0, 1)")
        steps = int(warmup * budget.total_steps)
        if name in ("median", "percentile", "peer"):
            kwargs.setdefault("n_warmup_steps", steps)
        elif name in ("successive-halving", "hyperband"):
            kwargs.setdefault("min_resource", max(budget.eval_interval, steps))
        elif name == "asha":
            kwargs.setdefault("grace_period", max(budget.eval_interval, steps))
    try:
        if name == "none":
            return p.NopPruner()
        if name == "median":
            kwargs.setdefault("n_startup_trials", 1)
            return p.MedianPruner(**kwargs)
        if name == "percentile":
            kwargs.setdefault("percentile", 25.0)
            kwargs.setdefault("n_startup_trials", 1)
            return p.PercentilePruner(**kwargs)
        if name == "peer":
            return PeerPercentilePruner(**kwargs)
        if name == "successive-halving":
            kwargs.setdefault("min_resource", budget.eval_interval)
            kwargs.setdefault("reduction_factor", 2)
            return p.SuccessiveHalvingPruner(**kwargs)
        if name == "hyperband":
            kwargs.setdefault("min_resource", budget.eval_interval)
            kwargs.setdefault("max_resource", budget.total_steps)
            kwargs.setdefault("reduction_factor", 2)
            return p.HyperbandPruner(**kwargs)
        if name == "threshold":
            return p.ThresholdPruner(**kwargs)
        if name == "asha":
            bad = sorted(set(kwargs) - {"grace_period", "reduction_factor"})
            if bad:
                raise TypeError(f"unexpected keyword argument {bad[0]!r}")
            return None
    except (TypeError, ValueError) as err:
        raise ConfigError(f"spec key 'pruner' ({name}): {err}") from err
    raise ConfigError(f"spec key 'pruner.type': {name!r} is unknown")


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


def report_value(study: optuna.Study, trial_id: int, value: float, step: int) -> bool:
    """Store the intermediate value of ``step`` (replacing an earlier one).

    A trial resumed from a checkpoint re-reports the steps after that checkpoint with new
    values (its episodes were cut); the latest value is the one the results table keeps, so
    Optuna keeps it too.

    Returns:
        Whether the value was written (not for finished trials or non-finite values).
    """
    storage = study._storage
    frozen = storage.get_trial(trial_id)
    if frozen.state.is_finished() or not math.isfinite(value) \
            or frozen.intermediate_values.get(step) == float(value):
        return False
    storage.set_trial_intermediate_value(trial_id, step, float(value))
    return True


class TuneGridSampler(optuna.samplers.GridSampler):
    """GridSampler that runs the reference first and never calls ``study.stop()``.

    * Grid points with ``first`` (default Δτ=0) come first, the rest in the seeded shuffled
      order: the reference is always needed in full, and an early complete reference gives
      the pruner something to compare the other candidates against.
    * ``study.stop()`` is only legal inside ``study.optimize``; Tune's ``num_samples``
      (= the grid size) already bounds the number of trials.
    """

    def __init__(self, search_space: Mapping[str, Any], seed: int | None = None,
                 first: tuple[str, Any] = ("aux_delay", 0)):
        super().__init__(search_space, seed=seed)
        if first[0] in self._param_names:
            i = self._param_names.index(first[0])
            self._all_grids.sort(key=lambda grid: grid[i] != first[1])  # stable

    def after_trial(self, study: optuna.Study, trial: Any, state: TrialState,
                    values: Any) -> None:
        return None


class StudySearch(OptunaSearch):
    """``OptunaSearch`` that records intermediate values by env step and tells PRUNED/FAIL.

    Args:
        total_steps: every trial's budget; a trial that ends before it was stopped early.
        **kwargs: passed to ``OptunaSearch`` (space, metric, mode, sampler, storage, ...).
    """

    def __init__(self, *, total_steps: int, **kwargs: Any):
        super().__init__(**kwargs)
        self.total_steps = total_steps

    def suggest(self, trial_id: str) -> dict | None:
        params = super().suggest(trial_id)
        ot = self._ot_trials.get(trial_id)
        if ot is not None:
            ot.set_user_attr("tune_trial_id", trial_id)
        return params

    def optuna_trial(self, trial_id: str) -> optuna.Trial | None:
        """The Optuna trial behind a Tune trial (None if unknown, e.g. after a crash)."""
        return self._ot_trials.get(trial_id)

    @property
    def study(self) -> optuna.Study:
        return cast(optuna.Study, self._ot_study)

    def on_trial_result(self, trial_id: str, result: dict) -> None:
        ot = self._ot_trials.get(trial_id)
        if ot is None or trial_id in self._completed_trials:
            return
        if METRIC in result and STEP in result:
            report_value(self.study, ot._trial_id, float(result[METRIC]), int(result[STEP]))

    def on_trial_complete(self, trial_id: str, result: dict | None = None,
                          error: bool = False) -> None:
        ot = self._ot_trials.get(trial_id)
        if ot is None or trial_id in self._completed_trials:
            return
        storage = self.study._storage
        if storage.get_trial(ot._trial_id).state.is_finished():
            self._completed_trials.add(trial_id)
            return
        if error or not result or METRIC not in result:
            state, value = TrialState.FAIL, None
        else:
            report_value(self.study, ot._trial_id, float(result[METRIC]), int(result[STEP]))
            if int(result[STEP]) < self.total_steps:
                state, value = TrialState.PRUNED, None  # Optuna keeps the last intermediate
            else:
                state, value = TrialState.COMPLETE, float(result[METRIC])
        self.study.tell(ot, value, state=state)
        self._completed_trials.add(trial_id)


class OptunaPruningScheduler(FIFOScheduler):
    """A Tune scheduler that asks an Optuna pruner whether each trial goes on.

    Args:
        searcher: the sweep's :class:`StudySearch` (owner of the Optuna study and trials).
        pruner: any Optuna pruner; it sees the study (same group only) and the trial's
            seed-aggregated intermediate values.
        total_steps: the budget; a trial is never pruned at its final evaluation.
        protect: ``(config key, value)`` of trials that always run to completion
            (default: the Δτ=0 reference).
    """

    def __init__(self, searcher: StudySearch, pruner: optuna.pruners.BasePruner,
                 total_steps: int, protect: tuple[str, Any] = ("aux_delay", 0)):
        super().__init__()
        self.searcher = searcher
        self.pruner = pruner
        self.total_steps = total_steps
        self.protect = protect
        self.pruned: dict[str, int] = {}  # tune trial id → step at which it was pruned
        self.pending: dict[str, list[int]] = {}  # steps waiting for the reference to report

    def on_trial_result(self, tune_controller: Any, trial: Any, result: dict) -> str:
        ot = self.searcher.optuna_trial(trial.trial_id)
        if ot is None or METRIC not in result or STEP not in result:
            return TrialScheduler.CONTINUE
        step = int(result[STEP])
        return self.decide(ot.study, ot._trial_id, trial.config, float(result[METRIC]), step,
                           key=trial.trial_id)

    def decide(self, study: optuna.Study, optuna_trial_id: int, config: Mapping[str, Any],
               value: float, step: int, key: str | None = None) -> str:
        """Record ``value`` at ``step`` for the Optuna trial, then CONTINUE or STOP.

        Split from :meth:`on_trial_result` so it can be driven with plain Optuna ask/tell.

        * The protected reference is shown to the pruner too (rung-based pruners such as
          successive halving only count trials they have seen) but is never stopped.
        * A candidate is judged at step s only once the reference has reported s (or has
          finished): a candidate that races ahead of the reference would otherwise be judged
          against nobody — and successive halving promotes whoever reaches a rung first.
          Deferred steps are judged, in order, at the candidate's next report.
        """
        key = key or str(optuna_trial_id)
        report_value(study, optuna_trial_id, value, step)
        frozen = study._storage.get_trial(optuna_trial_id)
        if frozen.state.is_finished():
            return TrialScheduler.CONTINUE
        key_name, protected_value = self.protect
        if config.get(key_name) == protected_value:
            self.pruner.prune(study, frozen)  # verdict ignored: the reference always runs
            return TrialScheduler.CONTINUE
        steps = [*self.pending.pop(key, []), step]
        if step >= self.total_steps:
            return TrialScheduler.CONTINUE  # a finished candidate is never pruned
        for i, s in enumerate(steps):
            if not self._reference_reached(study, s):
                self.pending[key] = steps[i:]
                break
            view = copy.copy(frozen)
            view.intermediate_values = {k: v for k, v in frozen.intermediate_values.items()
                                        if k <= s}
            if self.pruner.prune(study, view):
                study._storage.set_trial_user_attr(optuna_trial_id, "pruned_at_step", s)
                self.pruned[key] = s
                return TrialScheduler.STOP
        return TrialScheduler.CONTINUE

    def _reference_reached(self, study: optuna.Study, step: int) -> bool:
        """Whether every unfinished reference trial of the study has a value at ``step``."""
        key_name, protected_value = self.protect
        for t in study._storage.get_all_trials(study._study_id, deepcopy=False):
            if t.params.get(key_name) == protected_value and not t.state.is_finished() \
                    and step not in t.intermediate_values:
                return False
        return True

    def debug_string(self) -> str:
        return f"Optuna pruning with {type(self.pruner).__name__}"
