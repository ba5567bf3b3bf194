"""``adrl sweep --check DIR``: do the table, the log, the journal, race.json and the rung
checkpoints of a sweep directory agree, and what would a resume repair?

The check changes nothing. It reads the directory as a resume would (:func:`gather`, the I/O)
and :func:`decide` — a pure function of those facts, tested by hand — turns it into one line
per finding. Levels: ``ok``; ``note`` (nothing wrong: e.g. a sweep is running now);
``repair`` (a resume fixes it by itself, and says so in one line); ``problem`` (a resume
cannot fix it: the line says what to do). The exit code is 0 when every finding is ``ok`` or
``note``, 1 otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adrl.results import RESULTS_FILE

# The values a row carries (what the table and the log must agree on).
ROW_VALUES = ("return_mean", "return_std", "return_count")
RowKey = tuple[str, str, int, int]


@dataclass(frozen=True)
class Finding:
    level: str  # "ok" | "note" | "repair" | "problem"
    text: str

    def line(self) -> str:
        return f"[check] {self.level}: {self.text}"


@dataclass
class GroupFacts:
    """One group as the check sees it.

    Attributes:
        key: the group key.
        race: the group races (else: Optuna-pruned trials).
        done: its done mark is there.
        race_finished: the race replayed on the rows finishes (None: not a race).
        answer: ``"ok"``, ``"missing"`` or ``"stale"`` — its race.json answer vs the replay.
        study: ``"ok"`` or ``"stale"`` — its Optuna study vs the table (finished races).
        missing_checkpoints: (Δτ, seeds, start, from) per pending segment whose rung
            checkpoint is gone: a resume re-trains ``from``..``start``.
    """

    key: str
    race: bool
    done: bool
    race_finished: bool | None = None
    answer: str = "ok"
    study: str = "ok"
    missing_checkpoints: list[tuple[Any, list[int], int, int]] = field(default_factory=list)


@dataclass
class Facts:
    """What :func:`gather` read (every field plain data, so :func:`decide` is testable)."""

    sweep_dir: str
    spec_problem: str | None = None
    running: str | None = None
    table: str = "ok"  # "ok" | "missing" | "damaged"
    table_error: str = ""
    table_rows: int = 0
    log_files: int = 0
    log_rows: int = 0
    torn: list[str] = field(default_factory=list)
    # Each hole of the log (adrl.sweep.store.log.holes), named, and what a resume does with
    # it: "table" (keeps the table's copy), "retrain", "covered" (its rows are elsewhere in
    # the log) or "lost" (an Optuna-pruned trial without a table copy).
    holes: list[tuple[str, str]] = field(default_factory=list)
    only_in_log: int = 0
    only_in_table: int = 0
    stale_in_table: int = 0
    differ: list[str] = field(default_factory=list)
    journal_torn: bool = False
    answers: str = "ok"  # "ok" | "damaged"
    groups: list[GroupFacts] = field(default_factory=list)


# ---------------------------------------------------------------------------- pure parts
def compare_rows(table: Mapping[RowKey, Mapping[str, Any]],
                 log: Mapping[RowKey, Mapping[str, Any]],
                 superseded: set[RowKey]) -> tuple[int, int, int, list[RowKey]]:
    """Table rows vs the compacted log.

    Returns:
        (rows only the log has, rows only the table has that no log record replaced, rows
        only the table has that a later log record replaced, keys in both whose values
        differ).
    """
    only_log = sum(1 for k in log if k not in table)
    only_table = sum(1 for k in table if k not in log and k not in superseded)
    stale = sum(1 for k in table if k not in log and k in superseded)
    differ = [k for k in table if k in log and not _same_values(table[k], log[k])]
    return only_log, only_table, stale, sorted(differ)


def _same_values(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    for c in ROW_VALUES:
        x, y = float(a[c]), float(b[c])
        if not (x == y or (math.isnan(x) and math.isnan(y))):
            return False
    return True


def decide(f: Facts) -> list[Finding]:
    """One finding per thing the check saw (see the module docstring for the levels)."""
    if f.spec_problem is not None:
        return [Finding("problem", f.spec_problem)]
    out: list[Finding] = []
    if f.running:
        out.append(Finding("note", f"a sweep is running here now ({f.running}): the files "
                           "change while it runs; check again when it has ended"))
    table = RESULTS_FILE
    if f.table != "ok":
        if f.log_rows:
            out.append(Finding("repair", f"{table} is {f.table}"
                               + (f" ({f.table_error})" if f.table_error else "")
                               + f": a resume rebuilds it from log/ ({f.log_rows} rows)"))
        elif f.table_rows == 0 and f.table == "missing" and not f.log_files:
            out.append(Finding("note", "no results yet (no table, no log)"))
        else:
            out.append(Finding("problem", f"{table} is {f.table} and log/ holds no rows to "
                               "rebuild it from; the returns are also in tb/ (TensorBoard), "
                               "else re-run into a new directory"))
    for text, action in f.holes:
        if action == "lost":
            out.append(Finding("problem", f"hole in log/, {text}: an Optuna-pruned trial "
                               f"cannot be re-trained to the same values and {table} has no "
                               "copy of it; its returns are also in tb/"))
            continue
        what = {"table": f"keeps {table}'s copy of it and logs it again",
                "covered": "sets the line aside (.damaged): its rows are elsewhere in log/",
                }.get(action, "re-trains it from the latest checkpoint before it (same "
                              "values)")
        out.append(Finding("repair", f"hole in log/, {text}: a resume {what}"))
    if f.table == "ok":
        if f.only_in_log:
            out.append(Finding("repair", f"{table} lacks {f.only_in_log} row(s) the log has "
                               "(the driver stopped before writing them): a resume adds them"))
        if f.only_in_table:
            out.append(Finding("repair", f"log/ lacks {f.only_in_table} row(s) of {table} "
                               "(a sweep made before the log, or a lost log file): a resume "
                               "keeps them and logs them again"))
        if f.stale_in_table:
            out.append(Finding("repair", f"{table} holds {f.stale_in_table} row(s) that a "
                               "restarted trial replaced in the log: a resume drops them"))
        if f.differ:
            out.append(Finding("repair", f"{len(f.differ)} row(s) differ between {table} and "
                               f"log/ (e.g. {f.differ[0]}): a resume takes the log's"))
    if f.journal_torn:
        out.append(Finding("repair", "optuna.journal ends in a cut record: a resume cuts it "
                           "after the last complete one (keeping a .damaged copy)"))
    if f.answers == "damaged":
        out.append(Finding("repair", "race.json is damaged: a resume rebuilds it from the "
                           "table"))
    for g in f.groups:
        if g.race and g.done and g.race_finished is False:
            out.append(Finding("repair", f"{g.key} is marked finished but its race on the "
                               "table is not: a resume races on"))
        if g.race and g.done and g.race_finished:
            if g.answer != "ok" and f.answers != "damaged":
                out.append(Finding("repair", f"race.json: the answer of {g.key} is {g.answer}:"
                                   " a resume rewrites it from the table"))
            if g.study != "ok":
                out.append(Finding("repair", f"optuna.journal: the study of {g.key} does not "
                                   "mirror the table: a resume rewrites it"))
        for aux, seeds, start, frm in g.missing_checkpoints:
            out.append(Finding("repair", f"{g.key}: Δτ={aux} seeds {seeds} resume from the "
                               f"checkpoint at step {start}, which is missing: a resume "
                               f"re-trains steps {frm}..{start} first (same values)"))
    if not any(x.level in ("repair", "problem") for x in out):
        out.append(Finding("ok", f"table ({f.table_rows} rows), log ({f.log_files} files), "
                           "journal, race.json and checkpoints agree"))
    return out


def exit_code(findings: list[Finding]) -> int:
    return 1 if any(x.level in ("repair", "problem") for x in findings) else 0


def spec_from_identity(name: str, identity: Mapping[str, Any]) -> Any:
    """The :class:`~adrl.sweep.spec.SweepSpec` a ``sweep.json`` identity describes.

    ``identity`` is ``SweepSpec.identity()`` (every field that decides results); the fields
    it leaves out (where trials run, how often Tune checkpoints) take their defaults.
    """
    from adrl.sweep.decide.settings import RaceSettings
    from adrl.sweep.spec import Budget, Group, SearchParam, SweepSpec

    d = dict(identity)
    d.pop("trial_values", None)  # the code's version of a trial's values (checked on resume)
    groups = tuple(Group(env=g["env"], delay=int(g["delay"]), noise=float(g["noise"]),
                         algo=g["algo"], aux_delays=tuple(g["aux_delays"]),
                         suggested_from=tuple(g.get("suggested_from", ())))
                   for g in d.pop("groups"))
    budget = Budget(**d.pop("budget"))
    search = tuple(SearchParam(**{**p, "values": tuple(p.get("values") or ())})
                   for p in d.pop("search", []))
    race = d.pop("race", None)
    settings = RaceSettings(**{**race, "rungs": tuple(race["rungs"])}) if race else None
    return SweepSpec(name=name, groups=groups, seeds=tuple(d.pop("seeds")), budget=budget,
                     search=search, race=settings, **d)


# ---------------------------------------------------------------------------- I/O
def gather(sweep_dir: Path) -> Facts:
    """Read a sweep directory as a resume would, writing nothing."""
    import io

    from adrl.results import ResultsError, read_table, results_path
    from adrl.sweep.store import layout, lock, log

    sweep_dir = Path(sweep_dir)
    facts = Facts(str(sweep_dir))
    spec_file = sweep_dir / layout.SPEC_FILE
    try:
        meta = json.loads(spec_file.read_text())
        spec = spec_from_identity(str(meta.get("name") or sweep_dir.name), meta["identity"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        facts.spec_problem = (f"{sweep_dir} is not a readable sweep directory ({spec_file.name}:"
                              f" {type(err).__name__}); nothing to check")
        return facts
    holder = lock.read_holder(sweep_dir)
    if holder is not None and lock.verdict_here(holder) in ("live", "elsewhere"):
        facts.running = lock.describe(holder)

    path = results_path(sweep_dir)
    table_rows: dict[RowKey, dict[str, Any]] = {}
    if not path.exists():
        facts.table = "missing"
    else:
        try:
            table = read_table(path)
        except ResultsError as err:
            facts.table = "damaged"
            facts.table_error = ("lacks required columns" if "lacks required" in str(err)
                                 else "not a readable Parquet file")
        else:
            from adrl.sweep.run.monitor import _row_group

            facts.table_rows = len(table)
            for row in table.to_dict("records"):
                table_rows[(_row_group(row), str(row["tune_trial_id"]), int(row["seed"]),
                            int(row["step"]))] = {str(k): v for k, v in row.items()}
    logged = log.read_log(sweep_dir)
    compacted = log.compact_log(logged)
    facts.log_files, facts.log_rows = len(logged.files), len(compacted.rows)
    from adrl.sweep.decide.settings import seed_blocks

    blocks = seed_blocks(spec.race, spec.seeds) if spec.race is not None else []
    for hole in log.holes(logged, sweep_dir, resolve_steps(spec)):
        if hole.seeds is None and hole.block is not None and hole.block < len(blocks):
            hole = dataclasses.replace(hole, seeds=tuple(blocks[hole.block]))
        keys = hole.keys()
        missing = [k for k in keys if k not in compacted.rows]
        action = ("covered" if keys and not missing
                  else "table" if facts.table == "ok" and keys
                  and all(k in table_rows for k in missing)
                  else "retrain" if spec.race is not None else "lost")
        facts.holes.append((hole.describe(), action))
    facts.torn = [f"{p.relative_to(sweep_dir).as_posix()}:{n}" for p, n in logged.torn]
    log_rows = {k: e for k, (_, e) in compacted.rows.items()}
    if facts.table == "ok":
        only_log, only_table, stale, differ = compare_rows(table_rows, log_rows,
                                                           compacted.superseded)
        facts.only_in_log, facts.only_in_table, facts.stale_in_table = only_log, only_table, stale
        facts.differ = [f"{k[0]} {k[1]} seed {k[2]} step {k[3]}" for k in differ]

    from adrl.sweep.cost.model import segments
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.run import rounds
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.store import answers as race_files

    facts.journal_torn = race_files.journal_torn(sweep_dir)
    try:
        answers = race_files.read_answers(sweep_dir)
    except ValueError:
        answers, facts.answers = {}, "damaged"
    from adrl.sweep.spec import resolve_sweep

    resolved = resolve_sweep(spec)
    monitor = SweepMonitor(resolved, sweep_dir, None, io.StringIO(), 1e9,  # type: ignore[arg-type]
                           readonly=True)
    for group in spec.groups:
        done = (layout.tune_root(sweep_dir) / group.key / layout.DONE_MARK).exists()
        g = GroupFacts(group.key, race=spec.race is not None, done=done)
        facts.groups.append(g)
        if spec.race is None:
            continue
        failed = frozenset(layout.read_failed(layout.race_root(sweep_dir) / group.key))
        settings = resolved[group.key].race
        assert settings is not None  # spec.race is set
        res = run_race(settings, group.aux_delays, spec.seeds, resolved.steps,
                       monitor.curves(group), failed)
        g.race_finished = res.finished
        if done and res.finished:
            monitor.set_race_states(group, res, failed)
            want = race_files.group_answer(resolved, group, res, monitor.curves(group))
            g.answer = ("missing" if group.key not in answers
                        else "ok" if race_files.same_answer(answers[group.key], want) else "stale")
            if not race_files.race_study_mirrors(sweep_dir, group, monitor.table(), res,
                                                 resolved):
                g.study = "stale"
        elif not done:
            for w in (p for pending in res.pending for p in segments(group, pending)):
                frm = rounds.checkpoint_gap(sweep_dir, group, w)
                if frm is not None:
                    g.missing_checkpoints.append((w.aux, list(w.seeds), w.start, frm))
    return facts


def resolve_steps(spec: Any) -> tuple[int, ...]:
    """Every trial's evaluation steps (the budget's)."""
    from adrl.results import eval_steps

    return tuple(eval_steps(spec.budget.total_steps, spec.budget.eval_interval))


def run_check(sweep_dir: Path) -> tuple[int, list[str]]:
    """Check a sweep directory: (exit code, the lines to print)."""
    findings = decide(gather(Path(sweep_dir)))
    return exit_code(findings), [f.line() for f in findings]
