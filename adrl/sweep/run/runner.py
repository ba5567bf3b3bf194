"""Run a sweep: per group a race (or one Tune experiment with an Optuna pruner); resume.

    spec → resolved once per group (adrl.sweep.spec.resolved: ε and score scale, trial
             configs, the plan's block rates), which everything below reads
    → race (the default), every (env, Δ, p, algo) group at once, each on its own
             (adrl.sweep.run.rounds): run_race(table) per group → its next round of segments,
             fed longest first to free workers (train_segment, 1 CPU each, rung
             checkpoints) → table → that group's run_race(table) … → per group: race.json
             + an Optuna study mirroring the table (adrl.sweep.store.answers)
    → otherwise, for each group:  StudySearch (OptunaSearch: grid over Δτ, or TPE with extra
             hyper-parameters) + OptunaPruningScheduler (a registered pruner; Δτ=0 protected)
             or Ray's ASHA → Tuner(train_candidate, 1 CPU per trial)
    → SweepMonitor (adrl.sweep.run.monitor): results table rows, live progress, trial states
    → results.parquet (atomic) + optuna.journal + tune/<group>/

Re-running the same command on the same directory resumes: finished groups are skipped; a race
replays its decisions from the table and trains only what is missing, from rung checkpoints;
otherwise finished trials are kept and interrupted ones restart from their last checkpoint
(Tune's ``Tuner.restore``). A different spec is refused before Ray starts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import sys
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import pandas as pd

from adrl.results import race_path, results_path
from adrl.sweep.cost.plan import Plan, make_plan
from adrl.sweep.run.cluster import SweepPreflightError
from adrl.sweep.run.monitor import MonitorProxy, SweepMonitor, best_aux_delays
from adrl.sweep.run.optuna_pruning import METRIC, STEP
from adrl.sweep.run.rounds import (
    SweepFailed,
    SweepInterrupted,
    SweepStorageError,
    done_mark,
    interrupted_line,
    run_races,
    storage_line,
)
from adrl.sweep.spec import Group, ResolvedSweep, SweepSpec, driver_sys_path, resolve_sweep
from adrl.sweep.store import answers as race_files
from adrl.sweep.store import layout
from adrl.work import hms

__all__ = ["SweepFailed", "SweepInterrupted", "SweepOutcome", "SweepPreflightError",
           "SweepStorageError", "all_failed", "ray_session", "repair_finished", "run_sweep"]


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
        SweepPreflightError: a node (or a trial's worker) cannot build the envs as the driver
            does (one line naming it and the cure; nothing recorded as failed).
        SweepFailed: every candidate of every group failed (no answer).
    """
    from adrl.sweep.store.lock import SweepLock

    sweep_dir = Path(sweep_dir).resolve()
    # One sweep per directory, from before the probe and Ray to the end (SweepLocked: one
    # line, nothing started). Reports do not take it: they only read the atomic table.
    with SweepLock(sweep_dir, stream):
        try:
            return _run_locked(spec, sweep_dir, workers, address, probe, stream, verbose,
                               progress_every_s)
        except OSError as err:
            problem = layout.storage_problem(err)
            if problem is None:
                raise
            raise SweepStorageError(storage_line(problem, sweep_dir)) from err


def _run_locked(spec: SweepSpec, sweep_dir: Path, workers: int | None, address: str | None,
                probe: bool, stream: TextIO, verbose: bool,
                progress_every_s: float) -> SweepOutcome:
    from adrl.sweep.run import cluster

    driver_sys_path(spec.py_modules)
    checks = cluster.env_checks(spec)  # the driver's: spaces, fingerprints (ConfigError)
    designs = len(layout.design_changes(sweep_dir))
    layout.check_or_write_spec(sweep_dir, spec, checks)
    changed = layout.design_changes(sweep_dir)[designs:]
    from adrl.sweep.cost.model import model_rates
    from adrl.sweep.scale import write_references

    # Each group's facts (ε, score scale, trial configs) are asked of the spec here, once: the
    # run reads them from `resolved`, which takes the plan's rates once the plan is made.
    resolved = resolve_sweep(spec)
    # references.json: what the race's ε was resolved from; the report normalizes by it.
    write_references(sweep_dir, resolved.references())
    address = address or os.environ.get("RAY_ADDRESS") or None
    local_workers = workers or os.cpu_count() or 1
    plan = make_plan(spec, local_workers, probe=probe)
    resolved = resolved.with_rates(model_rates(spec, plan.rates))
    print(plan.describe(spec, resolved), file=stream, flush=True)
    t0 = time.perf_counter()
    monitor = SweepMonitor(resolved, sweep_dir, plan, stream, progress_every_s)
    if changed:
        print(f"[sweep] {reuse_line(resolved, monitor, changed[-1], plan.eta_s)}", file=stream,
              flush=True)
    for line in monitor.notices:  # what the resume found damaged or missing, and rebuilt
        print(f"[sweep] {line}", file=stream, flush=True)
    answers: dict[str, dict[str, Any]] = {}
    try:
        with ray_session(sweep_dir, workers, address, verbose, spec.py_modules) as n_cpus:
            n_workers = workers or n_cpus
            t_pre = time.perf_counter()
            nodes = cluster.preflight(spec, checks)  # SweepPreflightError: one line
            print(f"[sweep] pre-flight: {len(nodes)} node(s) build every env as the driver "
                  f"does ({time.perf_counter() - t_pre:.1f} s)", file=stream, flush=True)
            marked = [g for g in spec.groups if done_mark(sweep_dir, g).exists()]
            for line in repair_finished(resolved, marked, sweep_dir, monitor,
                                        redesigned=bool(changed)):
                print(f"[sweep] {line}", file=stream, flush=True)
            # After the repair, which un-marks a group its table cannot finish (a hole in
            # the log): that group is raced on, never kept with a row missing.
            todo = []
            for group in spec.groups:
                if done_mark(sweep_dir, group).exists():
                    print(f"[sweep] {group.key}: already finished, kept", file=stream)
                else:
                    todo.append(group)
            if spec.race is not None:
                answers.update(run_races(resolved, todo, sweep_dir, n_workers, monitor,
                                         verbose))
                todo = []
            for group in todo:
                mark = done_mark(sweep_dir, group)
                _run_group(resolved, group, sweep_dir, n_workers, monitor, verbose)
                finished = monitor.reconcile(group)
                monitor.flush()
                if finished < resolved[group.key].samples:  # Tune returned early: Ctrl-C
                    raise SweepInterrupted(interrupted_line(sweep_dir))
                _close_orphans(sweep_dir, group)
                mark.write_text("done\n")
    finally:
        monitor.close()  # TensorBoard writers
    monitor.flush()
    table = monitor.table()
    if all_failed(spec, sweep_dir, table):
        raise SweepFailed(f"every candidate of every group failed (see "
                          f"{layout.race_root(sweep_dir)}/*/failed.json and the trials' errors "
                          f"under {layout.tune_root(sweep_dir)}); no answer")
    best = best_aux_delays(table, window=resolved.window)
    if spec.race is not None:
        answers = race_files.read_answers(sweep_dir)
        best = {key: a["best"] for key, a in answers.items()}
        for a in answers.values():
            print(f"[sweep] {line_with_eta(a, resolved.rates)}", file=stream)
    else:
        for key, value in best.items():
            what = "no Δτ (one configuration)" if value is None else f"best Δτ = {value}"
            print(f"[sweep] {key}: {what}", file=stream)
    print(f"[sweep] results: {results_path(sweep_dir)}; Optuna: "
          f"{layout.journal_path(sweep_dir)}", file=stream, flush=True)
    return SweepOutcome(sweep_dir, table, best, plan, time.perf_counter() - t0,
                        dict(monitor.trial_stats), answers)


def line_with_eta(answer: Mapping[str, Any], rates: Mapping[Any, float]) -> str:
    """A stored answer's sentence, its offer to continue timed at ``rates`` (the plan's, of
    this run: timings are not stored in ``race.json``, which holds only what the trials
    decide)."""
    from adrl.results import answer_label, answer_text
    from adrl.sweep.cost.model import rate_for

    cont = answer.get("continue")
    if not cont:
        return str(answer["line"])
    try:
        rate = rate_for(rates, answer["algo"], answer["env"], answer["delay"])
    except (KeyError, ValueError):
        return str(answer["line"])
    label = answer_label(answer["env"], answer["delay"], answer["noise"], answer["algo"])
    return answer_text(label, {**answer, "continue": {**cont,
                                                      "eta_s": cont["env_steps"] / rate}})


def reuse_line(resolved: ResolvedSweep, monitor: SweepMonitor, changed: list[str],
               eta_s: float | None = None) -> str:
    """What a new design of a race sweep reuses and what it may still train: the env steps
    its candidates and seeds hold in the log, against the new design's full grid (an upper
    bound: the race trains less), and that share of the plan's full-grid ETA (``eta_s``)."""
    stored = grid = 0
    for g in resolved.spec.groups:
        settings = resolved[g.key].race
        seeds = resolved.spec.seeds[: settings.seeds_max if settings is not None else None]
        curves = monitor.curves(g)
        total = resolved.steps[-1]
        grid += len(g.aux_delays) * len(seeds) * total
        stored += sum(max(curves.get(c, {}).get(s, {}) or [0]) for c in g.aux_delays
                      for s in seeds)
    left = max(grid - stored, 0)
    eta = f", ETA ≤ {hms(eta_s * left / grid)}" if eta_s and grid else ""
    return (f"a new design (changed: {', '.join(changed)}): it is replayed on the stored "
            f"trials, {stored:,} of its {grid:,} env steps at most are stored and reused; "
            f"at most {left:,} are left to train{eta} (the race trains only what its looks "
            "need)")


def all_failed(spec: SweepSpec, sweep_dir: Path, table: pd.DataFrame) -> bool:
    """Whether every candidate of every group failed for good (no answer anywhere): a race's
    ``failed.json`` holds all of its candidates; otherwise the group has no row of a trial
    that did not fail."""
    for group in spec.groups:
        if spec.race is not None:
            failed = layout.read_failed(layout.race_root(sweep_dir) / group.key)
            if not failed >= set(group.aux_delays):
                return False
            continue
        if table.empty:
            continue
        rows = table[(table["env"] == group.env) & (table["delay"] == group.delay)
                     & (table["noise"] == group.noise) & (table["algo"] == group.algo)]
        if (rows["trial_state"] != "FAILED").any():
            return False
    return True


@contextlib.contextmanager
def ray_session(sweep_dir: Path, workers: int | None, address: str | None,
                verbose: bool = False, py_modules: tuple[str, ...] = ()) -> Iterator[int]:
    """Start local Ray (temp dir under the sweep) or connect to ``address``; yield the CPUs.

    ``py_modules`` (the user's code) reach every worker through Ray's runtime env, locally and
    on a cluster (by address or ``ray://``). Local workers also inherit the driver's
    environment, ``PYTHONPATH`` included (made absolute: a worker starts elsewhere).
    A session that is already initialised (e.g. by a test fixture) is reused and left running.
    """
    import ray

    from adrl.sweep.run.cluster import runtime_env

    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "100")
    if not verbose:
        # A trial's error is the sweep's one line (a setup error) or "failed after N
        # retries (…)"; its traceback is in the trial's error file, not on the terminal.
        os.environ.setdefault("TUNE_PRINT_ALL_TRIAL_ERRORS", "0")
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
        env = runtime_env(py_modules)
        if env is not None:
            kwargs["runtime_env"] = env
        if address:
            ray.init(address=address, **kwargs)
        else:
            temp = layout.ray_temp_dir(sweep_dir)
            layout.reap_stale_ray(temp)  # agents left behind by a kill -9'd earlier driver
            with _absolute_pythonpath():
                ray.init(num_cpus=workers or os.cpu_count(), _temp_dir=str(temp), **kwargs)
        owned = True
    from adrl.sweep.run.stop import reinstall

    reinstall()  # ray.init put its SIGTERM handler (and abseil's native one) in place of ours
    try:
        yield max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if owned:
            ray.shutdown()
            if not address:
                layout.reap_stale_ray(layout.ray_temp_dir(sweep_dir))


@contextlib.contextmanager
def _absolute_pythonpath() -> Iterator[None]:
    """``PYTHONPATH`` with absolute entries while local Ray starts (its processes inherit it;
    ``PYTHONPATH=.`` must mean the driver's directory on every worker, wherever it starts)."""
    old = os.environ.get("PYTHONPATH")
    if old:
        os.environ["PYTHONPATH"] = os.pathsep.join(
            os.path.abspath(p) if p else p for p in old.split(os.pathsep))
    try:
        yield
    finally:
        if old is not None:
            os.environ["PYTHONPATH"] = old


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
        from adrl.sweep.run.optuna_pruning import TuneGridSampler

        return TuneGridSampler({"aux_delay": list(group.aux_delays)}, seed=spec.sampler_seed)
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=spec.sampler_seed)
    return optuna.samplers.TPESampler(seed=spec.sampler_seed)


def _run_group(resolved: ResolvedSweep, group: Group, sweep_dir: Path, workers: int,
               monitor: SweepMonitor, verbose: bool) -> None:
    from ray import tune

    from adrl.sweep.decide.pruners import entry, make_pruner
    from adrl.sweep.run import cluster
    from adrl.sweep.run.optuna_pruning import OptunaPruningScheduler, StudySearch
    from adrl.sweep.run.trainable import train_candidate

    spec = resolved.spec
    root = layout.tune_root(sweep_dir)
    exp_dir = root / group.key
    # A setup error is noted, not stopped at (a stop would end the other trials as if
    # finished, and Tune's restore would not resume them): it ends the sweep after the fit.
    watch, _ = cluster.SetupErrorWatch(str(sweep_dir), stop=False)
    cluster.clear_setup_error(str(sweep_dir))
    trainable = tune.with_resources(
        tune.with_parameters(train_candidate, spec=spec, group=group), dict(spec.resources))
    monitor.start_group(group)
    if tune.Tuner.can_restore(str(exp_dir)):
        print(f"[sweep] {group.key}: resuming from {exp_dir}", file=monitor.stream, flush=True)
        with _pre_move_names():
            tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                       resume_errored=False, restart_errored=False)
    else:
        searcher = StudySearch(
            space=_search_space(spec, group), metric=METRIC, mode="max",
            sampler=_sampler(spec, group), study_name=group.key,
            storage=layout.open_storage(sweep_dir), total_steps=spec.budget.total_steps)
        # optuna-dashboard shows what the study is
        for k, v in race_files.study_attrs(spec, group).items():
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
                                        num_samples=resolved[group.key].samples,
                                        max_concurrent_trials=workers,
                                        # a fresh actor per trial re-imports torch & co.
                                        reuse_actors=True),
            run_config=tune.RunConfig(
                name=group.key, storage_path=str(root),
                failure_config=tune.FailureConfig(max_failures=spec.retries),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                callbacks=[MonitorProxy(str(sweep_dir)), watch],
                verbose=1 if verbose else 0,
            ),
        )
    grid = tuner.fit()
    line = cluster.seen_setup_error(str(sweep_dir)) or next(
        (cluster.is_setup_error(grid[i].error) for i in range(len(grid))
         if cluster.is_setup_error(grid[i].error)), None)
    if line is not None:
        raise cluster.SweepPreflightError(line)


def repair_finished(resolved: ResolvedSweep, groups: list[Group], sweep_dir: Path,
                    monitor: SweepMonitor, redesigned: bool = False) -> list[str]:
    """Bring a finished group's derived files back in line with the table (on resume).

    A race is a pure function of the table, so each finished race is replayed: its rows take
    the race's states again (a table rebuilt from the log has none), its ``race.json`` answer
    is rewritten if missing, damaged or different, and its Optuna study (a mirror of the
    table) is rewritten if it does not mirror it (e.g. a truncated journal). An
    Optuna-pruned group's states come from its study.

    With ``redesigned`` (the spec is a new design of the race), a finished group is replayed
    the same way: its new answer is written (the old one kept in its ``history``), or, where
    the new design needs more training, the group races on.

    Returns:
        One line per repair made.
    """
    from adrl.sweep.decide.race import run_race

    notes: list[str] = []
    if race_files.journal_torn(sweep_dir):
        kept = race_files.repair_journal(sweep_dir)
        notes.append(f"{layout.journal_path(sweep_dir).name} ended in a cut record: kept "
                     f"{kept} complete line(s), the damaged file is beside it (.damaged)")
    try:
        stored: dict[str, Any] | None = race_files.read_answers(sweep_dir)
    except ValueError:
        path = race_path(sweep_dir)
        os.replace(path, path.with_name(path.name + ".damaged"))
        stored = None
        notes.append(f"{path.name} was damaged: rebuilt from the table (the damaged file is "
                     "beside it, .damaged)")
    damaged = stored is None
    if resolved.spec.race is None:
        for group in groups:
            monitor.reconcile(group)
        return notes
    fixed_answers, fixed_studies = [], []
    for group in groups:
        failed = frozenset(layout.read_failed(layout.race_root(sweep_dir) / group.key))
        settings = resolved[group.key].race
        assert settings is not None  # spec.race is set
        res = run_race(settings, group.aux_delays, resolved.spec.seeds, resolved.steps,
                       monitor.curves(group), failed)
        answer = (race_files.group_answer(resolved, group, res, monitor.curves(group))
                  if res.finished else None)
        if answer is None:  # marked done, yet the table cannot finish its race (or confirm)
            notes.append(f"{group.key}: the new design needs more training: racing on"
                         if redesigned else
                         f"{group.key}: marked finished but its race is not: racing on")
            done_mark(sweep_dir, group).unlink(missing_ok=True)
            continue
        monitor.set_race_states(group, res, failed)
        if stored is None or not race_files.same_answer(stored.get(group.key), answer):
            race_files.write_answer(sweep_dir, group.key, answer, base=stored or {})
            stored = race_files.read_answers(sweep_dir)
            fixed_answers.append(group.key)
        if not race_files.race_study_mirrors(sweep_dir, group, monitor.table(), res, resolved):
            race_files.write_race_study(sweep_dir, group, monitor.table(), res, resolved)
            fixed_studies.append(group.key)
    if fixed_answers and redesigned:
        notes.append(f"{race_path(sweep_dir).name}: the new design's answer of "
                     f"{', '.join(fixed_answers)}, from the stored trials alone (the earlier "
                     "answer kept under its history)")
    elif fixed_answers and not damaged:
        notes.append(f"{race_path(sweep_dir).name}: rewrote the answer of "
                     f"{', '.join(fixed_answers)} from the table")
    if fixed_studies:
        notes.append(f"{layout.journal_path(sweep_dir).name}: rewrote the study of "
                     f"{', '.join(fixed_studies)} from the table")
    monitor.flush()
    return notes


def _close_orphans(sweep_dir: Path, group: Group) -> None:
    """Mark Optuna trials left RUNNING by a killed driver (never known to Tune) as FAIL."""
    import optuna
    from optuna.trial import TrialState

    study = optuna.load_study(study_name=group.key, storage=layout.open_storage(sweep_dir))
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        # No public API sets a user attr on a trial we hold no Trial object of; the storage
        # does (tests/sweep/run/test_private_api.py watches it).
        study._storage.set_trial_user_attr(t._trial_id, "orphaned", True)
        study.tell(t.number, state=TrialState.FAIL)


PRE_MOVE_NAMES = {
    "adrl.sweep.pruning": "adrl.sweep.run.optuna_pruning",
    "adrl.sweep.monitor": "adrl.sweep.run.monitor",
    "adrl.sweep.cluster": "adrl.sweep.run.cluster",
}
"""Modules that Tune's ``tuner.pkl`` names by path, from before sweep/ had rooms (issue 33):
an Optuna-pruner group interrupted then resumes instead of failing to unpickle."""


@contextlib.contextmanager
def _pre_move_names() -> Iterator[None]:
    """Old module paths resolve to their new modules while ``Tuner.restore`` unpickles."""
    import importlib

    added = [old for old in PRE_MOVE_NAMES if old not in sys.modules]
    for old in added:
        sys.modules[old] = importlib.import_module(PRE_MOVE_NAMES[old])
    try:
        yield
    finally:
        for old in added:
            sys.modules.pop(old, None)
