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
The pruners themselves (a name → factory registry, the ``peer`` pruner) are pure Optuna and
live in :mod:`adrl.sweep.decide.pruners`; this module is the Tune glue only.

Private attributes reached for (no public API offers them; ``tests/sweep/run/test_private_api.py``
fails loudly when a new Optuna or Ray version moves them):

* ``OptunaSearch._ot_trials`` / ``._ot_study`` / ``._completed_trials``: the Optuna trial
  behind a Tune trial id, and Tune's own bookkeeping of which ones it has told;
* ``Study._storage`` and ``Trial._trial_id``: replace an intermediate value a resumed trial
  re-reports (``Trial.report`` refuses a step twice), and read a trial's state by id;
* ``GridSampler._all_grids`` / ``._param_names``: order the grid so the reference runs first.

Soundness rules (see docs/sweep.md):

* one study per (env, Δ, p, algo) group, so only like is compared with like;
* one Optuna trial per Δτ *candidate*, whose intermediate value at step s is the **mean over
  all its seeds** of the evaluation return at s (the trainable runs the seeds as one block) —
  the pruner never sees a single seed;
* the reference candidate Δτ=0 (BPQL-equivalent) is never pruned, and no trial is pruned at
  its final evaluation (it has finished; pruning would only hide a result).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any, cast

import optuna
from optuna.trial import TrialState
from ray.tune.schedulers import FIFOScheduler, TrialScheduler
from ray.tune.search.optuna import OptunaSearch

# Keys of every Tune report of a trainable (adrl.sweep.run.trainable): the seed-mean return the
# pruner sees, and the env step it belongs to.
METRIC = "score"
STEP = "step"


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
        wait_for_reference: judge step s only once the reference has reported s (pruners
            that compare with peers); False for rules on a trial's own values alone.
    """

    def __init__(self, searcher: StudySearch, pruner: optuna.pruners.BasePruner,
                 total_steps: int, protect: tuple[str, Any] = ("aux_delay", 0),
                 wait_for_reference: bool = True):
        super().__init__()
        self.searcher = searcher
        self.pruner = pruner
        self.total_steps = total_steps
        self.protect = protect
        self.wait_for_reference = wait_for_reference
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
            if self.wait_for_reference and not self._reference_reached(study, s):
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
        for t in study.get_trials(deepcopy=False):
            if t.params.get(key_name) == protected_value and not t.state.is_finished() \
                    and step not in t.intermediate_values:
                return False
        return True

    def debug_string(self) -> str:
        return f"Optuna pruning with {type(self.pruner).__name__}"
