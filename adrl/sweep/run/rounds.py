"""The race's rounds on Ray: every group advances on its own.

    per unfinished group: run_race(table) → its pending segments = that group's next *round*
    → one Tune experiment per invocation, fed by :class:`RaceFeeder` (a Tune ``Searcher``):
      a free worker takes the longest ready segment of any group; when the last segment of a
      group's round has ended, that group's race is replayed on the table and its next round
      queued, or its answer written, while the other groups' segments keep running
    → per group: race.json + an Optuna study mirroring the table (:mod:`adrl.sweep.store.answers`)

Why this keeps a result a pure function of (spec, seeds): a group's race reads only the
results table's rows of that group (:func:`adrl.sweep.decide.race.run_race`), and it is replayed
only when *all* of its round has been written, so every group sees the same sequence of tables on
1 worker, 64 workers or after a kill -9; only *when* each round runs changes. A segment always
starts from a rung checkpoint, so a retried or resumed one retrains the same steps.

The bookkeeping (:class:`RaceRounds`) knows nothing of Ray: it is driven by "a worker is free"
and "this segment ended" events, which the Tune searcher forwards (and tests forward by hand).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from adrl.sweep.cost.model import segments
from adrl.sweep.run.monitor import MonitorProxy, SweepMonitor
from adrl.sweep.spec import Group, ResolvedSweep
from adrl.sweep.store import answers, layout

__all__ = ["RaceFeeder", "RaceRounds", "SweepFailed", "SweepInterrupted", "SweepStorageError",
           "chain_parts", "checkpoint_gap", "done_mark", "run_races", "storage_line"]


class SweepInterrupted(RuntimeError):
    """The sweep stopped before finishing (Ctrl-C); re-running the same command resumes."""


class SweepFailed(RuntimeError):
    """Every candidate of every group failed for good: the sweep has no answer (exit 1)."""


class SweepStorageError(RuntimeError):
    """The sweep directory cannot be written (full disk, quota, read-only): the sweep stopped
    with everything recorded so far intact; free space and re-run the same command."""


def storage_line(problem: str, sweep_dir: Path) -> str:
    """The one line a sweep stops with when its directory cannot be written."""
    return (f"cannot write the sweep directory ({problem}); the sweep stopped and everything "
            f"recorded so far is kept — free space in {sweep_dir}, then re-run the same "
            "command to resume")


def interrupted_line(sweep_dir: Path) -> str:
    return (f"sweep interrupted; state saved in {sweep_dir} — re-run the same command to "
            "resume")


def done_mark(sweep_dir: Path, group: Group) -> Path:
    """The file that marks a group finished (its answer and study written)."""
    return layout.tune_root(sweep_dir) / group.key / layout.DONE_MARK


@dataclass
class _Group:
    """One group's place in the race (driver state of this invocation only)."""

    group: Group
    order: int  # the group's index in the spec (ties in packing keep spec order)
    failed: set[Any]
    launched: set[Any] = field(default_factory=set)  # the round in flight or just ended
    running: int = 0  # segments of that round not yet ended
    rounds: int = 0  # rounds queued in this invocation
    stalled: bool = False  # a segment failed: decided after the experiment, with its error
    finished: bool = False


class RaceRounds:
    """Per-group rounds of the race, fed to free workers longest first (no Ray here).

    Args:
        resolved: the resolved sweep (race settings per group, seeds, evaluation steps).
        groups: the unfinished groups, in spec order.
        sweep_dir: the sweep directory (rung checkpoints, answers, failures, done marks).
        monitor: the live monitor (its table is what each race is replayed on).
        cost: a ``(group, work)`` segment's expected seconds, for packing only
            (:func:`adrl.sweep.cost.model.segment_cost`; default: its seed-steps).
    """

    def __init__(self, resolved: ResolvedSweep, groups: list[Group], sweep_dir: Path,
                 monitor: SweepMonitor, cost: Callable[[tuple[Group, Any]], float] | None = None):
        from adrl.sweep.cost.model import segment_cost

        self.resolved, self.spec = resolved, resolved.spec  # the spec: its plain fields
        self.sweep_dir, self.monitor = sweep_dir, monitor
        self.cost = cost or segment_cost(resolved.spec)
        self.steps = resolved.steps
        self.groups = {g.key: _Group(g, i, layout.read_failed(self._root(g)))
                       for i, g in enumerate(groups)}
        self.ready: list[tuple[int, int, Group, Any]] = []  # (group order, i, group, work)
        self.live: dict[str, tuple[str, Any]] = {}  # trial id → (group key, work)
        self.due: list[str] = [k for k in self.groups]  # groups to replay the race of
        self.answers: dict[str, dict[str, Any]] = {}

    def _root(self, group: Group) -> Path:
        return layout.race_root(self.sweep_dir) / group.key

    @property
    def stream(self) -> TextIO:
        return self.monitor.stream

    # ------------------------------------------------------------------------- events
    def next_segment(self, trial_id: str) -> dict[str, Any] | None:
        """The next segment for a free worker (a Tune config), or None if none is ready.

        Groups whose round has ended are advanced first (their next round joins the queue).
        """
        self._advance_due()
        if not self.ready:
            return None
        _, _, group, work = self.ready.pop(0)
        key = group.key
        self.live[trial_id] = (key, work)
        return {"work": {"group": key, "aux_delay": work.aux, "block": work.block,
                         "seeds": list(work.seeds), "start": work.start, "stop": work.stop}}

    def segment_ended(self, trial_id: str, error: bool) -> None:
        """A segment finished (or failed for good, after Tune's retries)."""
        key, _ = self.live.pop(trial_id)
        st = self.groups[key]
        st.running -= 1
        st.stalled = st.stalled or error
        if st.running == 0 and not st.stalled:
            self.due.append(key)

    def exhausted(self) -> bool:
        """Nothing runs, nothing is ready and no group can advance before the experiment
        ends (every group decided, or waiting for its failure to be recorded)."""
        self._advance_due()
        return not self.live and not self.ready

    def open_groups(self) -> list[_Group]:
        return [st for st in self.groups.values() if not st.finished]

    # ------------------------------------------------------------------------- the race
    def _advance_due(self) -> None:
        while self.due:
            self._advance(self.groups[self.due.pop(0)])

    def _parts(self, group: Group, works: Sequence[Any], curves: Any) -> list[Any]:
        """The segments that train ``works``: only the seeds whose rows in the segment's steps
        are not all in, each set of them that has a checkpoint at the segment's start as its
        own part (:func:`chain_parts`).

        A trial's values depend on its own seed only, so a seed trained in another block — by
        an earlier design of this directory, or alone while its checkpoint was rebuilt — is
        not trained again: a new design replayed on the stored trials trains only what it is
        missing."""
        def has_rows(aux: Any, seed: int, start: int, stop: int) -> bool:
            got = curves.get(aux, {}).get(seed, {})
            return all(s in got for s in self.steps if start < s <= stop)

        out = []
        for w in works:
            for p in segments(group, w):
                need = tuple(s for s in p.seeds if not has_rows(p.aux, s, p.start, p.stop))
                if need:
                    out.extend(chain_parts(self._root(group),
                                           dataclasses.replace(p, seeds=need)))
        return out

    def _advance(self, st: _Group) -> None:
        """Replay one group's race on the table: queue its next round, or write its answer."""
        from adrl.sweep.decide.confirm import confirm_work
        from adrl.sweep.decide.race import run_race

        group, resolved = st.group, self.resolved
        settings = resolved[group.key].race  # ε resolved from the group's score scale
        assert settings is not None  # rounds are the race's
        res = run_race(settings, group.aux_delays, self.spec.seeds, self.steps,
                       self.monitor.curves(group), frozenset(st.failed))
        curves = self.monitor.curves(group)
        # After the race, its answer's confirmation on fresh seeds (spec confirm_seeds).
        confirm = (confirm_work(res, resolved.confirm_seeds, settings.seeds_min, self.steps,
                                curves) if res.finished else ())
        if st.launched:
            # Every segment of the round just run ended without an error, so none of them
            # can still be pending; if one is, its rows never arrived (Tune stopped early).
            due = set(self._parts(group, (*res.pending, *confirm), curves))
            if due & {w for w in st.launched if w.aux not in st.failed}:
                raise SweepInterrupted(interrupted_line(self.sweep_dir))
            layout.prune_checkpoints(self._root(group))  # a round completed: older rungs done
        self.monitor.set_race_states(group, res, frozenset(st.failed))
        st.launched = set()
        if not res.finished or confirm:
            works = [from_checkpoint(self.sweep_dir, group, p, self.stream)
                     for p in self._parts(group, res.pending, curves)] or \
                self._parts(group, confirm, curves)
            st.launched, st.running = set(works), len(works)
            st.rounds += 1
            self._queue([(st.order, i, group, w) for i, w in enumerate(works)])
            what = "confirmation on fresh seeds" if res.finished else f"round {st.rounds}"
            print(f"[sweep] {group.key}: {what} — {len(works)} segment(s)",
                  file=self.stream, flush=True)
            return
        answer = answers.group_answer(resolved, group, res, curves)
        assert answer is not None  # no confirmation segment is missing
        self.answers[group.key] = answer
        answers.write_answer(self.sweep_dir, group.key, answer)
        self.monitor.flush()
        answers.write_race_study(self.sweep_dir, group, self.monitor.table(), res, resolved)
        # Decided: the chains whose seeds reached the budget go; a dropped candidate's keep
        # their latest rung, where an extended design would continue them.
        ids = {layout.candidate_id(c): c for c in group.aux_delays}
        total = self.steps[-1]
        layout.drop_checkpoints(self._root(group), lambda cand, seeds: cand in ids and not all(
            total in curves.get(ids[cand], {}).get(s, {}) for s in seeds))
        mark = done_mark(self.sweep_dir, group)
        mark.parent.mkdir(parents=True, exist_ok=True)
        mark.write_text("done\n")
        st.finished = True
        print(f"[sweep] {group.key}: decided after {st.rounds} round(s) in this run",
              file=self.stream, flush=True)

    def _queue(self, items: list[tuple[int, int, Group, Any]]) -> None:
        """Add ready segments; the queue is kept longest first, ties in spec order (group,
        then the race's order of its pending work), whenever they became ready."""
        from adrl.sweep.cost.model import longest_first

        ready = sorted(self.ready + items, key=lambda item: item[:2])
        self.ready = longest_first(ready, lambda item: self.cost((item[2], item[3])))

    def record_failures(self, failures: list[tuple[str, Any, str]]) -> None:
        """After an experiment: candidates whose segment failed for good (group key, Δτ,
        error name) leave their race (kept across resumes); their groups advance again in
        the next experiment."""
        for key, aux, why in failures:
            self.groups[key].failed.add(aux)
            print(f"[sweep] {key}: Δτ={aux} failed after {self.spec.retries} retries "
                  f"({why}); it leaves the race", file=self.stream, flush=True)
        for key in sorted({k for k, _, _ in failures}):
            layout.write_failed(self._root(self.groups[key].group), self.groups[key].failed)
        for st in self.groups.values():
            if st.stalled and st.running == 0:
                st.stalled = False
                self.due.append(st.group.key)


def _feeder_class() -> type:
    """:class:`RaceFeeder`, built on first use so this module imports without Ray."""
    from ray.tune.search import Searcher

    class _RaceFeeder(Searcher):
        """Tune searcher that hands out the race's segments as workers free up."""

        def __init__(self, rounds: RaceRounds):
            super().__init__()
            self.rounds = rounds
            self.error: BaseException | None = None

        def set_search_properties(self, metric: str | None, mode: str | None,
                                  config: dict[str, Any], **spec: Any) -> bool:
            return True  # the configs are the segments themselves; nothing to search

        def suggest(self, trial_id: str) -> dict[Any, Any] | None:  # or Searcher.FINISHED
            finished: Any = Searcher.FINISHED  # a str sentinel the stubs do not declare
            if self.error is not None:
                return finished
            try:
                config = self.rounds.next_segment(trial_id)
                if config is None and self.rounds.exhausted():
                    return finished
            except BaseException as err:
                self.error = err  # Tune would wrap it; stop feeding, let running ones end
                return finished
            return config

        def on_trial_complete(self, trial_id: str, result: dict[str, Any] | None = None,
                              error: bool = False) -> None:
            if trial_id in self.rounds.live:
                self.rounds.segment_ended(trial_id, error)

    return _RaceFeeder


def RaceFeeder(rounds: RaceRounds) -> Any:
    """A Tune ``Searcher`` feeding ``rounds``' segments to free workers."""
    return _feeder_class()(rounds)


def run_races(resolved: ResolvedSweep, groups: list[Group], sweep_dir: Path, workers: int,
              monitor: SweepMonitor, verbose: bool) -> dict[str, dict[str, Any]]:
    """Race the groups, each advancing on its own, on ``workers`` concurrent segments.

    One Tune experiment runs them all (``tune/_race/runNNN``, one per invocation; a resume
    starts a new one and replays every race on the table). A segment that fails for good
    takes its candidate out of the race after the experiment, and the groups it held up go
    on in a next one. Ready segments are packed longest first at the groups' block rates
    (``resolved.rates``, the plan's), or by their seed-steps where a group has none.

    Returns:
        Per group key decided in this invocation, its answer (also merged into race.json).

    Raises:
        SweepInterrupted: Ctrl-C (Tune returned with segments unfinished).
        SweepStorageError: the sweep directory cannot be written.
    """
    from ray import tune

    from adrl.sweep.cost.model import segment_cost
    from adrl.sweep.run import cluster
    from adrl.sweep.run.trainable import train_segment

    spec = resolved.spec
    rounds = RaceRounds(resolved, groups, sweep_dir, monitor,
                        segment_cost(spec, resolved.rates))
    exp_root = layout.tune_root(sweep_dir) / layout.RACE_ROUNDS
    trainable = tune.with_resources(
        tune.with_parameters(train_segment, spec=spec, sweep_dir=str(sweep_dir)),
        dict(spec.resources))
    while True:
        rounds.exhausted()  # advance every due group (decided ones write their answers)
        if not rounds.open_groups():
            break
        feeder = RaceFeeder(rounds)
        # A trial that cannot build its env (import / setup error) stops the experiment at
        # once; it is the cluster's problem, never the candidate's failure.
        watch, stopper = cluster.SetupErrorWatch(str(sweep_dir))
        cluster.clear_setup_error(str(sweep_dir))
        exp_root.mkdir(parents=True, exist_ok=True)
        name = f"run{sum(1 for _ in exp_root.glob('run*')):03d}"
        tuner = tune.Tuner(
            trainable,
            tune_config=tune.TuneConfig(search_alg=feeder, num_samples=-1,
                                        max_concurrent_trials=workers, reuse_actors=True),
            run_config=tune.RunConfig(
                name=name, storage_path=str(exp_root),
                failure_config=tune.FailureConfig(max_failures=spec.retries), stop=stopper,
                callbacks=[MonitorProxy(str(sweep_dir)), watch], verbose=1 if verbose else 0))
        grid = tuner.fit()
        monitor.flush()
        setup = cluster.seen_setup_error(str(sweep_dir)) or next(
            (line for line in (cluster.is_setup_error(grid[i].error) for i in range(len(grid)))
             if line is not None), None)
        if setup is not None:  # before the feeder's error: the stop left segments unended
            raise cluster.SweepPreflightError(setup)
        if feeder.error is not None:
            raise feeder.error
        failures: list[tuple[str, Any, str]] = []
        for i in range(len(grid)):
            r = grid[i]
            if r.error is None:
                continue
            problem = layout.storage_problem(r.error)
            if problem is not None:  # the disk, not the candidate: stop, resume later
                raise SweepStorageError(storage_line(problem, sweep_dir))
            work = (r.config or {})["work"]
            failures.append((work["group"], work["aux_delay"], type(r.error).__name__))
        if rounds.live:  # segments handed out that never ended: Tune stopped (Ctrl-C)
            raise SweepInterrupted(interrupted_line(sweep_dir))
        if not failures and rounds.open_groups():
            raise SweepInterrupted(interrupted_line(sweep_dir))
        rounds.record_failures(failures)
    return rounds.answers


def from_checkpoint(sweep_dir: Path, group: Group, work: Any, stream: TextIO) -> Any:
    """The work itself, or, when the rung checkpoint it starts from is gone, the segment
    that re-creates it.

    A segment restores its block at ``start``; if that checkpoint was deleted (or never
    written: a copied directory without ``race/``), the block is re-trained from its latest
    earlier checkpoint (or from 0) up to ``start``, restoring and saving at the same rungs as
    the first time, so the re-trained rows and the checkpoint are the same as before. The
    next round then runs the original segment.
    """
    prev = checkpoint_gap(sweep_dir, group, work)
    if prev is None:
        return work
    print(f"[sweep] {group.key}: Δτ={work.aux} seeds {list(work.seeds)}: the checkpoint at "
          f"step {work.start} is missing; re-training steps {prev}..{work.start} to rebuild it "
          "(same values)", file=stream, flush=True)
    return dataclasses.replace(work, start=prev, stop=work.start)


def checkpoint_gap(sweep_dir: Path, group: Group, work: Any) -> int | None:
    """None if ``work`` (a segment: :func:`adrl.sweep.cost.model.segments`) can start (from
    0, or its seeds' checkpoint at its start is there); else the step of the latest earlier
    checkpoint of its seeds (0: none) to re-train from."""
    from adrl.sweep.run.trainable import segment_checkpoint

    if work.start == 0:
        return None
    root = layout.race_root(sweep_dir) / group.key
    ckpt = segment_checkpoint(root, work.aux, work.seeds, work.start)
    if (ckpt / "trial.pt").exists():
        return None
    return max((s for s in layout.chain_steps(ckpt.parent) if s < work.start), default=0)


def chain_parts(root: Path, work: Any) -> list[Any]:
    """``work`` split along the checkpoint chains it can start from: each chain of its
    candidate with a checkpoint at ``work.start`` whose seeds are all in ``work`` (largest
    first) is a part; the seeds left are one part (rebuilt from their latest checkpoint,
    :func:`from_checkpoint`). At step 0, or when its own seeds have a chain, ``work`` itself."""
    from adrl.sweep.run.trainable import segment_checkpoint

    if work.start == 0 or (segment_checkpoint(root, work.aux, work.seeds, work.start)
                           / "trial.pt").exists():
        return [work]
    cand = layout.candidate_id(work.aux)
    chains = sorted((seeds for c, seeds, chain in layout.checkpoint_chains(root)
                     if c == cand and work.start in layout.chain_steps(chain)
                     and set(seeds) <= set(work.seeds)), key=lambda t: (-len(t), t))
    left, parts = list(work.seeds), []
    for seeds in chains:
        if set(seeds) <= set(left):
            parts.append(dataclasses.replace(work, seeds=tuple(s for s in work.seeds
                                                               if s in seeds)))
            left = [s for s in left if s not in seeds]
    if left:
        parts.append(dataclasses.replace(work, seeds=tuple(left)))
    return parts
