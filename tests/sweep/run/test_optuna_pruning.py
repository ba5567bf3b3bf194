"""The Optuna-pruner adapter, driven with plain Optuna ask/tell and hand-checkable values."""

from __future__ import annotations

import optuna
import pytest
from optuna.distributions import CategoricalDistribution
from optuna.trial import TrialState
from ray.tune.schedulers import TrialScheduler

from adrl.errors import ConfigError
from adrl.sweep.decide.pruners import make_pruner
from adrl.sweep.run.optuna_pruning import (
    OptunaPruningScheduler,
    StudySearch,
    TuneGridSampler,
    report_value,
)
from adrl.sweep.spec import Budget

optuna.logging.set_verbosity(optuna.logging.WARNING)
BUDGET = Budget("smoke", total_steps=300, eval_interval=100, eval_episodes=1)
CONT, STOP = TrialScheduler.CONTINUE, TrialScheduler.STOP


def _completed(study: optuna.Study, aux: int, curve: dict[int, float]) -> None:
    t = study.ask()
    t.set_user_attr("aux_delay", aux)
    for step, v in curve.items():
        t.report(v, step)
    study.tell(t, curve[max(curve)])


def _study() -> optuna.Study:
    return optuna.create_study(direction="maximize")


def _reference_and(study: optuna.Study, aux: int) -> tuple[optuna.Trial, optuna.Trial]:
    """Ask the Δτ=0 reference, then a candidate with Δτ = ``aux`` (both running)."""
    dist = {"aux_delay": CategoricalDistribution([0, 1, 2])}
    study.enqueue_trial({"aux_delay": 0})
    ref = study.ask(dist)
    study.enqueue_trial({"aux_delay": aux})
    return ref, study.ask(dist)


def test_median_pruner_stops_a_candidate_below_the_median_at_the_same_step():
    study = _study()
    _completed(study, 0, {100: 10.0, 200: 20.0, 300: 30.0})
    _completed(study, 1, {100: 6.0, 200: 12.0, 300: 18.0})
    sched = OptunaPruningScheduler(None, make_pruner("median", {}, BUDGET), 300)  # type: ignore
    good = study.ask()
    bad = study.ask()
    # Median of the completed trials at step 100 is (10 + 6) / 2 = 8.
    assert sched.decide(study, good._trial_id, {"aux_delay": 2}, 9.0, 100, key="g") == CONT
    assert sched.decide(study, bad._trial_id, {"aux_delay": 3}, 7.0, 100, key="b") == STOP
    assert sched.pruned == {"b": 100}
    assert study._storage.get_trial(bad._trial_id).intermediate_values == {100: 7.0}
    assert study._storage.get_trial(bad._trial_id).user_attrs["pruned_at_step"] == 100
    # At step 200 the median is 16; 15 is below it.
    assert sched.decide(study, good._trial_id, {"aux_delay": 2}, 15.0, 200) == STOP


def test_reference_aux_delay_zero_and_the_final_step_are_never_pruned():
    study = _study()
    _completed(study, 1, {100: 10.0, 200: 20.0, 300: 30.0})
    sched = OptunaPruningScheduler(None, make_pruner("threshold", {"lower": 1e9}, BUDGET), 300)  # type: ignore
    ref, other = study.ask(), study.ask()
    for step in (100, 200, 300):
        assert sched.decide(study, ref._trial_id, {"aux_delay": 0}, -5.0, step) == CONT
    # The intermediate values of the protected trial are still recorded for the report.
    assert study._storage.get_trial(ref._trial_id).intermediate_values == {
        100: -5.0, 200: -5.0, 300: -5.0}
    assert sched.decide(study, other._trial_id, {"aux_delay": 2}, -5.0, 300) == CONT
    assert sched.decide(study, other._trial_id, {"aux_delay": 2}, -5.0, 200) == STOP


def test_peer_pruner_judges_beside_a_running_reference():
    # Optuna's median pruner sees no COMPLETE trial here and lets everybody run; the peer
    # pruner compares with the running reference's value at the same step.
    study = _study()
    ref, cand = _reference_and(study, 1)
    median = OptunaPruningScheduler(None, make_pruner("median", {}, BUDGET), 300)  # type: ignore
    peer = OptunaPruningScheduler(None, make_pruner("peer", {}, BUDGET), 300)  # type: ignore
    assert peer.decide(study, ref._trial_id, {"aux_delay": 0}, 10.0, 100) == CONT
    assert median.decide(study, cand._trial_id, {"aux_delay": 1}, 4.0, 100) == CONT
    assert peer.decide(study, cand._trial_id, {"aux_delay": 1}, 4.0, 100) == STOP


def test_peer_pruner_percentile_patience_and_warmup():
    study = _study()
    # Peers at step 100: 10, 20, 30 (one complete, one pruned, one running).
    _completed(study, 0, {100: 10.0, 200: 12.0, 300: 14.0})
    pruned = study.ask()
    pruned.report(20.0, 100)
    study.tell(pruned, state=TrialState.PRUNED)
    running = study.ask()
    running.report(30.0, 100)
    running.report(30.0, 200)
    # Median of the peers at 100 is 20; at 200 the peers are 12 and 30: median 21.
    t = study.ask()
    t.report(19.0, 100)
    frozen = study._storage.get_trial(t._trial_id)
    assert make_pruner("peer", {}, BUDGET).prune(study, frozen)
    assert not make_pruner("peer", {"percentile": 25}, BUDGET).prune(study, frozen)  # bar 15
    assert not make_pruner("peer", {"warmup": 0.5}, BUDGET).prune(study, frozen)  # before 150
    assert not make_pruner("peer", {"n_min_peers": 4}, BUDGET).prune(study, frozen)
    # patience 2: trailing at 100 alone is not enough; at 100 and 200 it is.
    patient = make_pruner("peer", {"patience": 2}, BUDGET)
    assert not patient.prune(study, frozen)
    t.report(22.0, 200)
    assert not patient.prune(study, study._storage.get_trial(t._trial_id))  # 22 > 21
    t2 = study.ask()
    t2.report(19.0, 100)
    t2.report(20.0, 200)
    assert patient.prune(study, study._storage.get_trial(t2._trial_id))
    with pytest.raises(ConfigError, match=r"pruner.*patience"):
        make_pruner("peer", {"patience": 0}, BUDGET)


def test_successive_halving_counts_env_steps():
    study = _study()
    # min_resource = eval_interval = 100 steps, reduction factor 2: rung 0 at step 100 keeps
    # the top half of the trials that reached it.
    pruner = make_pruner("successive-halving", {}, BUDGET)
    sched = OptunaPruningScheduler(None, pruner, 300)  # type: ignore
    a, b = study.ask(), study.ask()
    assert sched.decide(study, a._trial_id, {"aux_delay": 1}, 5.0, 100) == CONT
    assert sched.decide(study, b._trial_id, {"aux_delay": 2}, 1.0, 100) == STOP


def test_a_candidate_racing_ahead_of_the_reference_is_judged_once_it_has_reported():
    study = _study()
    ref, other = _reference_and(study, 2)
    sched = OptunaPruningScheduler(None, make_pruner("successive-halving", {}, BUDGET), 300)  # type: ignore
    # The candidate reaches rung 0 (step 100) first: alone there, halving would promote it.
    assert sched.decide(study, other._trial_id, {"aux_delay": 2}, 1.0, 100, key="o") == CONT
    assert sched.pending == {"o": [100]}
    # The reference reports 5.0 at step 100 (recorded by the pruner, never stopped) ...
    assert sched.decide(study, ref._trial_id, {"aux_delay": 0}, 5.0, 100, key="r") == CONT
    # ... so at its next report the candidate is judged at step 100: 1.0 < 5.0, not top half.
    assert sched.decide(study, other._trial_id, {"aux_delay": 2}, 1.5, 200, key="o") == STOP
    assert sched.pruned == {"o": 100} and sched.pending == {}


def test_report_value_keeps_the_latest_value_of_a_step():
    study = _study()
    t = study.ask()
    assert report_value(study, t._trial_id, 1.0, 100)
    assert not report_value(study, t._trial_id, 1.0, 100)
    assert report_value(study, t._trial_id, 2.0, 100)  # re-reported after a resume
    assert not report_value(study, t._trial_id, float("nan"), 200)
    assert study._storage.get_trial(t._trial_id).intermediate_values == {100: 2.0}


def test_study_search_tells_complete_pruned_and_failed():
    search = StudySearch(space={"aux_delay": CategoricalDistribution([0, 1, 2])},
                         metric="score", mode="max", sampler=TuneGridSampler(
                             {"aux_delay": [2, 1, 0]}, seed=0), total_steps=300)
    configs = {tid: search.suggest(tid) for tid in ("a", "b", "c")}
    assert configs["a"] == {"aux_delay": 0}  # the reference runs first
    assert sorted(c["aux_delay"] for c in configs.values()) == [0, 1, 2]  # grid exhausted once
    search.on_trial_result("a", {"score": 3.0, "step": 100})
    search.on_trial_complete("a", {"score": 4.0, "step": 300})
    search.on_trial_result("b", {"score": 1.0, "step": 100})
    search.on_trial_complete("b", {"score": 1.0, "step": 100})  # stopped early: pruned
    search.on_trial_complete("c", None, error=True)
    by_tid = {t.user_attrs["tune_trial_id"]: t for t in search.study.trials}
    assert by_tid["a"].state == TrialState.COMPLETE and by_tid["a"].value == 4.0
    assert by_tid["a"].intermediate_values == {100: 3.0, 300: 4.0}
    assert by_tid["b"].state == TrialState.PRUNED and by_tid["b"].intermediate_values == {100: 1.0}
    assert by_tid["c"].state == TrialState.FAIL


def test_warmup_is_a_fraction_of_the_budget():
    assert make_pruner("median", {"warmup": 0.5}, BUDGET)._n_warmup_steps == 150
    assert make_pruner("successive-halving", {"warmup": 0.5}, BUDGET)._min_resource == 150
    assert make_pruner("successive-halving", {"warmup": 0.1}, BUDGET)._min_resource == 100
    with pytest.raises(ConfigError, match=r"pruner\.warmup"):
        make_pruner("median", {"warmup": 1.5}, BUDGET)


def test_make_pruner_rejects_bad_arguments():
    assert make_pruner("asha", {"grace_period": 10}, BUDGET) is None
    with pytest.raises(ConfigError, match="pruner"):
        make_pruner("hyperband", {"bogus": 1}, BUDGET)
    with pytest.raises(ConfigError, match="pruner"):
        make_pruner("asha", {"bogus": 1}, BUDGET)


def test_a_rule_on_own_values_is_judged_without_waiting_for_the_reference():
    # The reference has reported nothing yet. A peer-comparing scheduler defers the
    # candidate's step 100; one built for the threshold rule (compares_peers=False) judges it
    # at once, so its verdict cannot depend on how far the reference got.
    dist = {"aux_delay": CategoricalDistribution([0, 1, 2])}
    for wait, want in ((True, CONT), (False, STOP)):
        study = _study()
        study.enqueue_trial({"aux_delay": 0})
        study.ask(dist)  # the reference, running, no value yet
        cand = study.ask()
        sched = OptunaPruningScheduler(None, make_pruner("threshold", {"lower": 1.0}, BUDGET),  # type: ignore[arg-type]
                                       300, wait_for_reference=wait)
        assert sched.decide(study, cand._trial_id, {"aux_delay": 2}, 0.5, 100) == want
