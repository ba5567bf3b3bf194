"""Run a sweep: per group a race (or one Tune experiment with an Optuna pruner); resume.

    spec → race (the default), every (env, Δ, p, algo) group at once:
             run_race(table) per unfinished group → their pending segments → one Tune round
             of train_segment (1 CPU each, ``workers`` concurrent, rung checkpoints) → table
             → run_race(table) … → per group: race.json + an Optuna study mirroring the table
    → otherwise, for each group:  StudySearch (OptunaSearch: grid over Δτ, or TPE with extra
             hyper-parameters) + OptunaPruningScheduler (a registered pruner; Δτ=0 protected)
             or Ray's ASHA → Tuner(train_candidate, 1 CPU per trial)
    → SweepMonitor (adrl.sweep.monitor): results table rows, live progress, trial states
    → results.parquet (atomic) + optuna.journal + tune/<group>/

Re-running the same command on the same directory resumes: finished groups are skipped; a race
replays its decisions from the table and trains only what is missing, from rung checkpoints;
otherwise finished trials are kept and interrupted ones restart from their last checkpoint
(Tune's ``Tuner.restore``). A different spec is refused before Ray starts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import pandas as pd

from adrl.results import (
    eval_steps,
    race_path,
    results_path,
)
from adrl.sweep import store
from adrl.sweep.monitor import MonitorProxy, SweepMonitor, best_aux_delays
from adrl.sweep.plan import Plan, make_plan
from adrl.sweep.pruning import METRIC, STEP
from adrl.sweep.spec import Group, SweepSpec
from adrl.sweep.trainable import candidate_id


class SweepInterrupted(RuntimeError):
    """The sweep stopped before finishing (Ctrl-C); re-running the same command resumes."""


class SweepStorageError(RuntimeError):
    """The sweep directory cannot be written (full disk, quota, read-only): the sweep stopped
    with everything recorded so far intact; free space and re-run the same command."""


def _storage_line(problem: str, sweep_dir: Path) -> str:
    return (f"cannot write the sweep directory ({problem}); the sweep stopped and everything "
            f"recorded so far is kept — free space in {sweep_dir}, then re-run the same "
            "command to resume")


@dataclass(frozen=True)
class SweepOutcome:
    """What a finished sweep leaves behind.

    Attributes:
        sweep_dir: the sweep directory.
        table: the results table (also at ``results_path(sweep_dir)``).
        best: per group key, the Δτ of the best completed candidate (IQM of its seeds' final
            returns, the report's rule).
        plan: the plan printed before launching.
        wall_s: seconds the sweep ran in this invocation.
        trial_stats: per Tune trial id of this invocation: ``wall_s`` and ``cpu_s`` of its
            trainable process, ``env_steps`` (all seeds) at its last report.
        answers: with the race, per group key its answer (``race.json``: best, plausible,
            decisive, confidence, epsilon, seeds and env steps per candidate, spend).
    """

    sweep_dir: Path
    table: pd.DataFrame
    best: dict[str, Any]
    plan: Plan
    wall_s: float
    trial_stats: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)
    answers: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


def run_sweep(spec: SweepSpec, sweep_dir: str | Path, *, workers: int | None = None,
              address: str | None = None, probe: bool = True, stream: TextIO = sys.stderr,
              verbose: bool = False, progress_every_s: float = 10.0) -> SweepOutcome:
    """Run (or resume) a sweep into ``sweep_dir``.

    Args:
        spec: a validated spec.
        sweep_dir: the sweep directory (created; a re-run resumes it).
        workers: concurrent trials (default: all local cores, or the cluster's CPUs).
        address: an existing Ray cluster (default: ``RAY_ADDRESS`` if set, else local Ray).
        probe: time a short run before launching for the ETA.
        stream: where the plan and progress lines go.
        verbose: let Ray's own logs through.
        progress_every_s: seconds between progress lines.

    Raises:
        ConfigError: the directory holds a different sweep.
        SweepInterrupted: stopped by Ctrl-C (state saved; re-run to resume).
    """
    from adrl.sweep.lock import SweepLock

    sweep_dir = Path(sweep_dir).resolve()
    # One sweep per directory, from before the probe and Ray to the end (SweepLocked: one
    # line, nothing started). Reports do not take it: they only read the atomic table.
    with SweepLock(sweep_dir, stream):
        try:
            return _run_locked(spec, sweep_dir, workers, address, probe, stream, verbose,
                               progress_every_s)
        except OSError as err:
            problem = store.storage_problem(err)
            if problem is None:
                raise
            raise SweepStorageError(_storage_line(problem, sweep_dir)) from err


def _run_locked(spec: SweepSpec, sweep_dir: Path, workers: int | None, address: str | None,
                probe: bool, stream: TextIO, verbose: bool,
                progress_every_s: float) -> SweepOutcome:
    store.check_or_write_spec(sweep_dir, spec)
    address = address or os.environ.get("RAY_ADDRESS") or None
    local_workers = workers or os.cpu_count() or 1
    plan = make_plan(spec, local_workers, probe=probe)
    print(plan.describe(spec), file=stream, flush=True)
    t0 = time.perf_counter()
    monitor = SweepMonitor(spec, sweep_dir, plan, stream, progress_every_s)
    for line in monitor.notices:  # what the resume found damaged or missing, and rebuilt
        print(f"[sweep] {line}", file=stream, flush=True)
    answers: dict[str, dict[str, Any]] = {}
    try:
        with ray_session(sweep_dir, workers, address, verbose) as n_cpus:
            n_workers = workers or n_cpus
            todo = []
            for group in spec.groups:
                if _done_mark(sweep_dir, group).exists():
                    print(f"[sweep] {group.key}: already finished, kept", file=stream)
                else:
                    todo.append(group)
            for line in repair_finished(spec, [g for g in spec.groups if g not in todo],
                                        sweep_dir, monitor):
                print(f"[sweep] {line}", file=stream, flush=True)
            if spec.race is not None:
                answers.update(_run_races(spec, todo, sweep_dir, n_workers, monitor, verbose))
                todo = []
            for group in todo:
                done_mark = _done_mark(sweep_dir, group)
                _run_group(spec, group, sweep_dir, n_workers, monitor, verbose)
                finished = monitor.reconcile(group)
                monitor.flush()
                if finished < spec.samples(group):  # Tune returned early: Ctrl-C
                    raise SweepInterrupted(
                        f"sweep interrupted; state saved in {sweep_dir} — re-run the same "
                        "command to resume")
                _close_orphans(sweep_dir, group)
                done_mark.write_text("done\n")
    finally:
        monitor.close()  # TensorBoard writers
    monitor.flush()
    table = monitor.table()
    best = best_aux_delays(table, window=spec.window)
    if spec.race is not None:
        answers = read_answers(sweep_dir)
        best = {key: a["best"] for key, a in answers.items()}
        for a in answers.values():
            print(f"[sweep] {a['line']}", file=stream)
    else:
        for key, value in best.items():
            what = "no Δτ (one configuration)" if value is None else f"best Δτ = {value}"
            print(f"[sweep] {key}: {what}", file=stream)
    print(f"[sweep] results: {results_path(sweep_dir)}; Optuna: "
          f"{store.journal_path(sweep_dir)}", file=stream, flush=True)
    return SweepOutcome(sweep_dir, table, best, plan, time.perf_counter() - t0,
                        dict(monitor.trial_stats), answers)


@contextlib.contextmanager
def ray_session(sweep_dir: Path, workers: int | None, address: str | None,
                verbose: bool = False) -> Iterator[int]:
    """Start local Ray (temp dir under the sweep) or connect to ``address``; yield the CPUs.

    A session that is already initialised (e.g. by a test fixture) is reused and left running.
    """
    import ray

    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "100")
    if not verbose:
        warnings.filterwarnings("ignore", module="ray")
        logging.getLogger("ray").setLevel(logging.ERROR)
        logging.getLogger("ray.tune").setLevel(logging.ERROR)
        logging.getLogger("optuna").setLevel(logging.WARNING)
    owned = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = dict(
            include_dashboard=False,
            log_to_driver=verbose,
            logging_level=logging.INFO if verbose else logging.ERROR,
            configure_logging=True,
        )
        if address:
            ray.init(address=address, **kwargs)
        else:
            temp = store.ray_temp_dir(sweep_dir)
            store.reap_stale_ray(temp)  # agents left behind by a kill -9'd earlier driver
            ray.init(num_cpus=workers or os.cpu_count(), _temp_dir=str(temp), **kwargs)
        owned = True
    try:
        yield max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if owned:
            ray.shutdown()
            if not address:
                store.reap_stale_ray(store.ray_temp_dir(sweep_dir))


def _search_space(spec: SweepSpec, group: Group) -> dict[str, Any]:
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    space: dict[str, Any] = {"aux_delay": CategoricalDistribution(list(group.aux_delays))}
    for p in spec.search:
        if p.type == "choice":
            space[p.name] = CategoricalDistribution(list(p.values))
        elif p.type == "int":
            space[p.name] = IntDistribution(int(p.low or 0), int(p.high or 0))
        else:
            space[p.name] = FloatDistribution(float(p.low or 0.0), float(p.high or 0.0),
                                              log=p.type == "loguniform")
    return space


def _sampler(spec: SweepSpec, group: Group) -> Any:
    import optuna

    if spec.sampler == "grid":
        from adrl.sweep.pruning import TuneGridSampler

        return TuneGridSampler({"aux_delay": list(group.aux_delays)}, seed=spec.sampler_seed)
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=spec.sampler_seed)
    return optuna.samplers.TPESampler(seed=spec.sampler_seed)


def _run_group(spec: SweepSpec, group: Group, sweep_dir: Path, workers: int,
               monitor: SweepMonitor, verbose: bool) -> None:
    from ray import tune

    from adrl.sweep.pruners import entry, make_pruner
    from adrl.sweep.pruning import OptunaPruningScheduler, StudySearch
    from adrl.sweep.trainable import train_candidate

    root = store.tune_root(sweep_dir)
    exp_dir = root / group.key
    trainable = tune.with_resources(
        tune.with_parameters(train_candidate, spec=spec, group=group), dict(spec.resources))
    monitor.start_group(group)
    if tune.Tuner.can_restore(str(exp_dir)):
        print(f"[sweep] {group.key}: resuming from {exp_dir}", file=monitor.stream, flush=True)
        tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                   resume_errored=False, restart_errored=False)
    else:
        searcher = StudySearch(
            space=_search_space(spec, group), metric=METRIC, mode="max",
            sampler=_sampler(spec, group), study_name=group.key,
            storage=store.open_storage(sweep_dir), total_steps=spec.budget.total_steps)
        for k, v in study_attrs(spec, group).items():  # optuna-dashboard shows what it is
            searcher.study.set_user_attr(k, v)
        pruner = make_pruner(spec.pruner, spec.pruner_args, spec.budget)
        kind = entry(spec.pruner).kind
        scheduler: Any
        if kind == "ray":  # ASHA
            from ray.tune.schedulers import ASHAScheduler

            warm = int(float(spec.pruner_args.get("warmup", 0.0)) * spec.budget.total_steps)
            scheduler = ASHAScheduler(
                time_attr=STEP, metric=METRIC, mode="max", max_t=spec.budget.total_steps,
                grace_period=int(spec.pruner_args.get(
                    "grace_period", max(spec.budget.eval_interval, warm))),
                reduction_factor=float(spec.pruner_args.get("reduction_factor", 2)))
        elif pruner is None or kind == "none":
            scheduler = None
        else:
            scheduler = OptunaPruningScheduler(
                searcher, pruner, spec.budget.total_steps,
                wait_for_reference=entry(spec.pruner).compares_peers)
        tuner = tune.Tuner(
            trainable,
            tune_config=tune.TuneConfig(search_alg=searcher, scheduler=scheduler,
                                        num_samples=spec.samples(group),
                                        max_concurrent_trials=workers,
                                        # a fresh actor per trial re-imports torch & co.
                                        reuse_actors=True),
            run_config=tune.RunConfig(
                name=group.key, storage_path=str(root),
                failure_config=tune.FailureConfig(max_failures=spec.retries),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                callbacks=[MonitorProxy(str(sweep_dir))],
                verbose=1 if verbose else 0,
            ),
        )
    tuner.fit()


# ---------------------------------------------------------------------------- the race
def _done_mark(sweep_dir: Path, group: Group) -> Path:
    return store.tune_root(sweep_dir) / group.key / store.DONE_MARK


def _run_races(spec: SweepSpec, groups: list[Group], sweep_dir: Path, workers: int,
               monitor: SweepMonitor, verbose: bool) -> dict[str, dict[str, Any]]:
    """Race the groups side by side: replay each race on the table, train what they ask for,
    repeat.

    Each round is one Tune experiment over the pending work of every unfinished group (seed
    block × candidate, rung to rung), so a many-group sweep (a method table) keeps every
    worker busy; nothing waits while holding a CPU: a segment ends at its rung and the next
    round starts from the checkpoints it left. Each race (:func:`adrl.sweep.race.run_race`)
    reads only the results table and its own group's rows, so its decisions do not depend on
    the other groups, the worker count or interruptions: a re-run recomputes the same
    decisions and trains only what is missing.

    Returns:
        Per finished group key, its answer (also merged into ``race.json``).
    """
    from ray import tune

    from adrl.sweep.race import run_race
    from adrl.sweep.trainable import train_segment

    steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
    exp_root = store.tune_root(sweep_dir) / store.RACE_ROUNDS
    trainable = tune.with_resources(
        tune.with_parameters(train_segment, spec=spec, sweep_dir=str(sweep_dir)),
        dict(spec.resources))
    failed = {g.key: store.read_failed(store.race_root(sweep_dir) / g.key) for g in groups}
    launched: dict[str, set[Any]] = {g.key: set() for g in groups}  # the round just run
    answers: dict[str, dict[str, Any]] = {}
    open_groups = list(groups)
    while open_groups:
        pending: list[tuple[Group, Any]] = []
        for group in list(open_groups):
            ckpt_root = store.race_root(sweep_dir) / group.key
            settings = spec.race_for(group)  # ε resolved from the group's score scale
            res = run_race(settings, group.aux_delays, spec.seeds, steps,
                           monitor.curves(group), frozenset(failed[group.key]))
            if launched[group.key]:
                # A segment of the round just run that is still pending did not finish and
                # did not fail: Tune returned early (Ctrl-C). Its rung checkpoints stay.
                if set(res.pending) & {w for w in launched[group.key]
                                       if w.aux not in failed[group.key]}:
                    raise SweepInterrupted(
                        f"sweep interrupted; state saved in {sweep_dir} — re-run the same "
                        "command to resume")
                store.prune_checkpoints(ckpt_root)  # a round completed: older rungs are done
            monitor.set_race_states(group, res, frozenset(failed[group.key]))
            launched[group.key] = set()  # filled below with what this round launches
            if not res.finished:
                pending.extend((group, w) for w in res.pending)
                continue
            answers[group.key] = answer = race_answer(group, res, settings)
            write_answer(sweep_dir, group.key, answer)
            monitor.flush()
            _write_race_study(sweep_dir, group, monitor.table(), res, spec)
            store.drop_checkpoints(ckpt_root)  # decided: no segment will start again
            _done_mark(sweep_dir, group).parent.mkdir(parents=True, exist_ok=True)
            _done_mark(sweep_dir, group).write_text("done\n")
            open_groups.remove(group)
        monitor.flush()
        if not pending:
            break
        pending = [(g, _from_checkpoint(sweep_dir, g, w, monitor.stream)) for g, w in pending]
        for g, w in pending:
            launched[g.key].add(w)
        grid = [{"group": g.key, "aux_delay": w.aux, "block": w.block, "seeds": list(w.seeds),
                 "start": w.start, "stop": w.stop} for g, w in pending]
        exp_root.mkdir(parents=True, exist_ok=True)
        name = f"round{sum(1 for _ in exp_root.glob('round*')):03d}"
        tuner = tune.Tuner(
            trainable, param_space={"work": tune.grid_search(grid)},
            tune_config=tune.TuneConfig(num_samples=1, max_concurrent_trials=workers,
                                        reuse_actors=True),
            run_config=tune.RunConfig(
                name=name, storage_path=str(exp_root),
                failure_config=tune.FailureConfig(max_failures=spec.retries),
                callbacks=[MonitorProxy(str(sweep_dir))], verbose=1 if verbose else 0))
        grid_result = tuner.fit()
        monitor.flush()
        for i in range(len(grid_result)):
            r = grid_result[i]
            problem = store.storage_problem(r.error) if r.error is not None else None
            if problem is not None:  # the disk, not the candidate: stop, resume later
                raise SweepStorageError(_storage_line(problem, sweep_dir))
        for i in range(len(grid_result)):
            r = grid_result[i]
            if r.error is not None:
                work = (r.config or {})["work"]
                failed[work["group"]].add(work["aux_delay"])
                print(f"[sweep] {work['group']}: Δτ={work['aux_delay']} failed after "
                      f"{spec.retries} retries ({type(r.error).__name__}); it leaves the race",
                      file=monitor.stream)
        for key in {g.key for g, _ in pending}:
            store.write_failed(store.race_root(sweep_dir) / key, failed[key])
    return answers


def _from_checkpoint(sweep_dir: Path, group: Group, work: Any, stream: TextIO) -> Any:
    """The work itself, or, when the rung checkpoint it starts from is gone, the segment
    that re-creates it.

    A segment restores its block at ``start``; if that checkpoint was deleted (or never
    written: a copied directory without ``race/``), the block is re-trained from its latest
    earlier checkpoint (or from 0) up to ``start``, restoring and saving at the same rungs as
    the first time, so the re-trained rows and the checkpoint are the same as before. The
    next round then runs the original segment.
    """
    prev = checkpoint_gap(sweep_dir, group.key, work)
    if prev is None:
        return work
    print(f"[sweep] {group.key}: Δτ={work.aux} seeds {list(work.seeds)}: the checkpoint at "
          f"step {work.start} is missing; re-training steps {prev}..{work.start} to rebuild it "
          "(same values)", file=stream, flush=True)
    return dataclasses.replace(work, start=prev, stop=work.start)


def checkpoint_gap(sweep_dir: Path, group_key: str, work: Any) -> int | None:
    """None if ``work`` can start (from 0, or its rung checkpoint is there); else the step
    of the latest earlier checkpoint of its block (0: none) to re-train from."""
    from adrl.sweep.trainable import segment_checkpoint

    if work.start == 0:
        return None
    root = store.race_root(sweep_dir) / group_key
    if (segment_checkpoint(root, work.aux, work.block, work.start) / "trial.pt").exists():
        return None
    earlier = [int(p.parent.name[4:]) for p in
               segment_checkpoint(root, work.aux, work.block, 0).parent.glob("step*/trial.pt")
               if p.parent.name[4:].isdigit() and int(p.parent.name[4:]) < work.start]
    return max(earlier, default=0)


def repair_finished(spec: SweepSpec, groups: list[Group], sweep_dir: Path,
                    monitor: SweepMonitor) -> list[str]:
    """Bring a finished group's derived files back in line with the table (on resume).

    A race is a pure function of the table, so each finished race is replayed: its rows take
    the race's states again (a table rebuilt from the log has none), its ``race.json`` answer
    is rewritten if missing, damaged or different, and its Optuna study (a mirror of the
    table) is rewritten if it does not mirror it (e.g. a truncated journal). An
    Optuna-pruned group's states come from its study.

    Returns:
        One line per repair made.
    """
    from adrl.sweep.race import run_race

    notes: list[str] = []
    if journal_torn(sweep_dir):
        kept = repair_journal(sweep_dir)
        notes.append(f"{store.journal_path(sweep_dir).name} ended in a cut record: kept "
                     f"{kept} complete line(s), the damaged file is beside it (.damaged)")
    try:
        stored: dict[str, Any] | None = read_answers(sweep_dir)
    except ValueError:
        path = race_path(sweep_dir)
        os.replace(path, path.with_name(path.name + ".damaged"))
        stored = None
        notes.append(f"{path.name} was damaged: rebuilt from the table (the damaged file is "
                     "beside it, .damaged)")
    damaged = stored is None
    if spec.race is None:
        for group in groups:
            monitor.reconcile(group)
        return notes
    steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
    fixed_answers, fixed_studies = [], []
    for group in groups:
        failed = frozenset(store.read_failed(store.race_root(sweep_dir) / group.key))
        settings = spec.race_for(group)
        res = run_race(settings, group.aux_delays, spec.seeds, steps, monitor.curves(group),
                       failed)
        if not res.finished:  # marked done, yet the table cannot finish its race
            notes.append(f"{group.key}: marked finished but its race is not: racing on")
            _done_mark(sweep_dir, group).unlink(missing_ok=True)
            continue
        monitor.set_race_states(group, res, failed)
        answer = race_answer(group, res, settings)
        if stored is None or stored.get(group.key) != answer:
            write_answer(sweep_dir, group.key, answer, base=stored or {})
            stored = read_answers(sweep_dir)
            fixed_answers.append(group.key)
        if not race_study_mirrors(sweep_dir, group, monitor.table(), res, spec):
            _write_race_study(sweep_dir, group, monitor.table(), res, spec)
            fixed_studies.append(group.key)
    if fixed_answers and not damaged:
        notes.append(f"{race_path(sweep_dir).name}: rewrote the answer of "
                     f"{', '.join(fixed_answers)} from the table")
    if fixed_studies:
        notes.append(f"{store.journal_path(sweep_dir).name}: rewrote the study of "
                     f"{', '.join(fixed_studies)} from the table")
    monitor.flush()
    return notes


def race_answer(group: Group, res: Any, settings: Any) -> dict[str, Any]:
    """The JSON-able answer of a finished race (what ``race.json`` holds per group)."""
    from adrl.sweep.race import answer_line, answer_record

    label = (f"{group.env} Δ={group.delay}" + (f" p={group.noise:g}" if group.noise else "")
             + f" {group.algo}")
    return {"env": group.env, "delay": group.delay, "noise": group.noise, "algo": group.algo,
            **answer_record(res, settings), "line": answer_line(label, res, settings)}


def read_answers(sweep_dir: Path) -> dict[str, dict[str, Any]]:
    path = race_path(sweep_dir)
    return json.loads(path.read_text()) if path.exists() else {}


def write_answer(sweep_dir: Path, key: str, answer: dict[str, Any],
                 base: dict[str, dict[str, Any]] | None = None) -> None:
    """Merge one group's answer into ``race.json`` (atomically); ``base``: the answers to
    merge into instead of the file's (when the file is damaged)."""
    answers = dict(base) if base is not None else read_answers(sweep_dir)
    answers[key] = answer
    path = race_path(sweep_dir)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(answers, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def study_attrs(spec: SweepSpec, group: Group) -> dict[str, Any]:
    """What a group's Optuna study carries as user attrs (optuna-dashboard shows them)."""
    return {"env": group.env, "delay": group.delay, "noise": group.noise, "algo": group.algo,
            "total_steps": spec.budget.total_steps, "profile": spec.budget.profile,
            "pruner": spec.pruner, "sweep": spec.name,
            "env_kwargs": dict(spec.env_kwargs)}


def _write_race_study(sweep_dir: Path, group: Group, table: pd.DataFrame, res: Any,
                      spec: SweepSpec) -> None:
    """Mirror the finished race into the group's Optuna study (public API only).

    One Optuna trial per (candidate, seed block): its intermediate values are the block's
    seed means per step; COMPLETE when the block ran the whole budget, PRUNED when the race
    stopped it earlier, FAIL for a failed candidate. Written once, from the table, when the
    race ends (a re-run rewrites it), so the study never disagrees with the table.
    """
    import optuna
    from optuna.distributions import BaseDistribution, CategoricalDistribution
    from optuna.trial import TrialState, create_trial

    storage = store.open_storage(sweep_dir)
    with contextlib.suppress(KeyError):
        optuna.delete_study(study_name=group.key, storage=storage)
    study = optuna.create_study(study_name=group.key, storage=storage, direction="maximize")
    for k, v in study_attrs(spec, group).items():
        study.set_user_attr(k, v)
    dist: dict[str, BaseDistribution] = {
        "aux_delay": CategoricalDistribution(list(group.aux_delays))}
    for t in _race_trials(group, table, res, spec):
        state = {"COMPLETE": TrialState.COMPLETE, "PRUNED": TrialState.PRUNED,
                 "FAIL": TrialState.FAIL}[t["state"]]
        study.add_trial(create_trial(
            params={"aux_delay": t["aux"]}, distributions=dist, value=t["value"], state=state,
            intermediate_values=t["intermediate"],
            user_attrs=t["attrs"]))


def _race_trials(group: Group, table: pd.DataFrame, res: Any,
                 spec: SweepSpec) -> list[dict[str, Any]]:
    """The Optuna trials mirroring a finished race: one per (candidate, seed block) with
    rows; COMPLETE when the block ran the whole budget, PRUNED when the race stopped it
    earlier, FAIL for a failed candidate."""
    from adrl.sweep.race import seed_blocks

    rows = table[(table["env"] == group.env) & (table["delay"] == group.delay)
                 & (table["noise"] == group.noise) & (table["algo"] == group.algo)]
    total = int(rows["total_steps"].max()) if not rows.empty else 0
    out = []
    for aux in group.aux_delays:
        tid = candidate_id(aux)
        for b, block in enumerate(seed_blocks(spec.race, spec.seeds)):
            part = rows[(rows["tune_trial_id"] == tid) & rows["seed"].isin(block)]
            if part.empty:
                continue
            means = part.groupby("step")["return_mean"].mean()
            states = set(part["trial_state"])
            attrs = {"tune_trial_id": tid, "block": b, "seeds": list(block),
                     "plausible": aux in res.plausible}
            value: float | None
            if "FAILED" in states:
                state, value = "FAIL", None
            elif int(part["step"].max()) >= total and "PRUNED" not in states:
                state, value = "COMPLETE", float(means.iloc[-1])
            else:
                state, value = "PRUNED", None
            out.append({"aux": aux, "state": state, "value": value, "attrs": attrs,
                        "intermediate": {int(k): float(v)  # type: ignore[call-overload]
                                         for k, v in means.items()}})
    return out


def race_study_mirrors(sweep_dir: Path, group: Group, table: pd.DataFrame, res: Any,
                       spec: SweepSpec) -> bool:
    """Whether a finished race's Optuna study holds exactly the trials the table implies."""
    import optuna

    try:
        study = optuna.load_study(study_name=group.key, storage=store.open_storage(sweep_dir))
    except KeyError:
        return False

    def key(aux: Any, state: str, value: Any, attrs: dict[str, Any],
            inter: dict[int, float]) -> str:
        return json.dumps([aux, state, value, attrs, sorted(inter.items())], sort_keys=True,
                          default=str)

    want = sorted(key(t["aux"], t["state"], t["value"], t["attrs"], t["intermediate"])
                  for t in _race_trials(group, table, res, spec))
    have = sorted(key(t.params.get("aux_delay"), t.state.name, t.value, dict(t.user_attrs),
                      {int(k): float(v) for k, v in t.intermediate_values.items()})
                  for t in study.get_trials(deepcopy=False))
    return want == have


def journal_torn(sweep_dir: Path) -> bool:
    """Whether the Optuna journal ends in an incomplete or unreadable record."""
    path = store.journal_path(sweep_dir)
    if not path.exists() or path.stat().st_size == 0:
        return False
    return _journal_prefix(path.read_bytes()) < path.stat().st_size


def _journal_prefix(data: bytes) -> int:
    """Bytes of the longest prefix of complete, parseable journal lines."""
    end = 0
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            json.loads(line)
        except ValueError:
            break
        end += len(line)
    return end


def repair_journal(sweep_dir: Path) -> int:
    """Cut the journal after its last complete record (Optuna skips a cut last line, but the
    next append would be glued to it); the damaged file is kept as ``.damaged``.

    Returns:
        How many complete lines were kept.
    """
    import shutil

    path = store.journal_path(sweep_dir)
    data = path.read_bytes()
    end = _journal_prefix(data)
    shutil.copyfile(path, path.with_name(path.name + ".damaged"))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_bytes(data[:end])
    os.replace(tmp, path)
    return data[:end].count(b"\n")


def _close_orphans(sweep_dir: Path, group: Group) -> None:
    """Mark Optuna trials left RUNNING by a killed driver (never known to Tune) as FAIL."""
    import optuna
    from optuna.trial import TrialState

    study = optuna.load_study(study_name=group.key, storage=store.open_storage(sweep_dir))
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        # No public API sets a user attr on a trial we hold no Trial object of; the storage
        # does (tests/sweep/test_private_api.py watches it).
        study._storage.set_trial_user_attr(t._trial_id, "orphaned", True)
        study.tell(t.number, state=TrialState.FAIL)
