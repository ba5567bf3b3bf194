"""The driver-side sink of a sweep: every Tune result becomes results-table rows.

:class:`SweepMonitor` holds the table being written (atomically, at every result, so a driver
killed at any moment leaves every step a resume will not redo), each trial's state, the live
progress line and the "best Δτ so far"; :class:`MonitorProxy` is the Tune callback that feeds
it. The race reads the stored returns back from it (:meth:`SweepMonitor.curves`) and sets the
trial states it decided (:meth:`SweepMonitor.set_race_states`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, TextIO

import pandas as pd
from ray.tune import Callback

from adrl.results import (
    COLUMNS,
    GROUP_KEYS,
    OPTIONAL_COLUMNS,
    ResultsError,
    default_window,
    diagnostic_columns,
    empty_table,
    group_key,
    interquartile_mean,
    metric_column,
    rank_candidates,
    read_table,
    results_path,
    seed_score,
    write_table,
)
from adrl.sweep.cost.plan import Plan
from adrl.sweep.run.optuna_pruning import STEP
from adrl.sweep.run.trainable import candidate_params
from adrl.sweep.spec import Group, ResolvedSweep
from adrl.sweep.store import layout, log
from adrl.sweep.store.layout import candidate_id

# Beyond adrl.results.COLUMNS (documented there; kept by conform): the candidate id and the
# env constructor arguments; diagnostics follow them.
EXTRA_COLUMNS = OPTIONAL_COLUMNS

# A row of the table is keyed by (group key, tune_trial_id, seed, step): a race candidate's id
# (``dt<Δτ>``) repeats in every group of the sweep, so the group is part of every key.
RowKey = tuple[str, str, int, int]


def row_trial_id(group: str, tid: str, seed: int) -> str:
    """The table's ``trial_id`` of one seed of a candidate: unique over the whole sweep."""
    return f"{group}/{tid}-s{seed}"


def _row_group(row: dict[Any, Any]) -> str:
    return group_key(row["env"], row["delay"], row["noise"], row["algo"])


def _float(value: Any) -> float:
    return math.nan if value is None or pd.isna(value) else float(value)




_ACTIVE: dict[str, SweepMonitor] = {}


class SweepMonitor:
    """Driver-side sink for every Tune result: table rows, trial states, progress lines.

    It reads each group's facts (trial configs, seed blocks) from ``resolved`` and the spec's
    plain fields (name, budget, seeds, env arguments) from ``resolved.spec``.
    """

    def __init__(self, resolved: ResolvedSweep, sweep_dir: Path, plan: Plan, stream: TextIO,
                 every_s: float, readonly: bool = False):
        from adrl.provenance import git_commit, package_versions

        self.resolved, self.spec = resolved, resolved.spec
        self.sweep_dir, self.plan, self.stream = sweep_dir, plan, stream
        self.every_s = every_s
        self.version = package_versions().get("adrl") or ""
        self.commit = git_commit() or ""
        self.rows: dict[RowKey, dict[Any, Any]] = {}
        self.states: dict[tuple[str, str], str] = {}  # (group key, tune_trial_id) → state
        self.trial_stats: dict[str, dict[str, float]] = {}
        self._hparams: dict[tuple[str, str], str] = {}  # per (group, candidate): JSON
        self._groups = {g.key: g.group for g in resolved.groups}
        self.group: Group | None = None
        self._last_write = self._last_print = 0.0
        self._t0 = time.perf_counter()
        self._steps0: int | None = None
        # Each racing group's latest state (groups race side by side), for progress lines.
        self._races: dict[str, tuple[Group, Any]] = {}
        # Diagnostic columns in order of first appearance, and one TensorBoard writer per
        # (group, candidate, seed): <sweep>/tb/<group>/dt<Δτ>-s<seed>/.
        self.metric_columns: dict[str, None] = {}
        self._boards: dict[tuple[str, str, int], Any] = {}
        # What the resume found and repaired (printed by the runner, one line each).
        self.notices: list[str] = []
        # readonly (``adrl sweep --check``): read the directory as a resume would, write
        # nothing; ``lost`` then holds the table rows a resume would log again.
        self.readonly = readonly
        self.lost: dict[RowKey, dict[Any, Any]] = {}
        self.log_read: log.LogRead | None = None
        self.holes: list[log.Hole] = []  # what the log lacks or holds damaged, named
        self.table_problem: str | None = None
        self._load()
        if not readonly:
            _ACTIVE[str(sweep_dir)] = self

    # ---------------------------------------------------------------- resume: log + table
    def _load(self) -> None:
        """Rows from the write-ahead log (the source of truth), states from the old table.

        The table, when readable, gives the trial states (decided by the driver, not logged)
        and any rows the log lacks (a sweep made before the log existed, or a lost log file):
        those are kept and logged now. A missing or damaged table is rebuilt from the log.
        """
        path = results_path(self.sweep_dir)
        old: dict[RowKey, dict[Any, Any]] = {}
        damaged = None
        if path.exists():
            try:
                table = read_table(path)
            except ResultsError as err:
                self.table_problem = str(err)
                damaged = "unreadable" if "cannot read" in str(err) else "lacks columns"
            else:
                self.metric_columns.update(dict.fromkeys(diagnostic_columns(table)))
                for row in table.to_dict("records"):
                    gk, tid = _row_group(row), str(row["tune_trial_id"])
                    # Tables written before group-unique ids held "dt0-s1": renamed on
                    # resume so one trial never carries two ids.
                    row["trial_id"] = row_trial_id(gk, tid, int(row["seed"]))
                    old[(gk, tid, int(row["seed"]), int(row["step"]))] = row
        logged = self.log_read = log.read_log(self.sweep_dir)
        self.holes = log.holes(logged, self.sweep_dir, self.resolved.steps)
        if self.holes:
            named = "; ".join(h.describe() for h in self.holes[:4])
            self.notices.append(f"log/ has {len(self.holes)} hole(s) ({named}"
                                f"{'; …' if len(self.holes) > 4 else ''}): the table's copy "
                                "is kept where it has one, else a race re-trains that work "
                                "from the latest checkpoint before it (same values)")
            if not self.readonly:  # the damaged lines are set aside (.damaged copies)
                log.drop_damaged_lines(logged)
        compacted = log.compact_log(logged)
        unknown = 0
        for key, (record, entry) in compacted.rows.items():
            if key[0] not in self._groups:
                unknown += 1
                continue
            row = self._row(self._groups[key[0]], record, entry)
            if key in old:
                row["trial_state"] = old[key]["trial_state"]
            self.rows[key] = row
        if unknown:
            self.notices.append(f"ignored {unknown} log row(s) of groups not in this spec")
        # Rows only the table has, and that no later log record replaced: keep and log them.
        lost = {k: r for k, r in old.items() if k not in self.rows
                and k not in compacted.superseded and k[0] in self._groups}
        self.lost = lost
        if lost:
            for k, r in sorted(lost.items()):
                self.rows[k] = r
            if not self.readonly:
                self._relog(lost, compacted)
            self.notices.append(f"the log lacked {len(lost)} row(s) of {path.name}; kept "
                                "them and logged them again")
        if damaged is not None or (not path.exists() and self.rows):
            what = f"damaged ({damaged})" if damaged is not None else "missing"
            self.notices.append(f"{path.name} was {what}: rebuilt {len(self.rows)} row(s) "
                                f"from {log.LOG_DIR}/ ({len(logged.files)} file(s))")
        for key, row in self.rows.items():
            self.states[key[:2]] = str(row["trial_state"])

    def _relog(self, rows: dict[RowKey, dict[Any, Any]], compacted: Any) -> None:
        """Log table rows the log lacks, after the last record of their series (or first), as
        fills (``"fill": true``): a fill never replaces the series' later steps."""
        for (gk, tid, seed, step), row in sorted(rows.items()):
            aux = None if pd.isna(row["aux_delay"]) else int(row["aux_delay"])
            entry = {"seed": seed, "return_mean": float(row["return_mean"]),
                     "return_std": float(row["return_std"]),
                     "return_count": int(row["return_count"]), "wall_s": float(row["wall_s"]),
                     "random_return_mean": _float(row.get("random_return_mean")),
                     "random_return_std": _float(row.get("random_return_std")),
                     "metrics": {c: float(row[c]) for c in self.metric_columns
                                 if c in row and not pd.isna(row[c])}}
            # The searched hyper-parameters of the trial, from its resolved ones.
            hp = json.loads(str(row["hparams"])) if isinstance(row["hparams"], str) else {}
            extra = {p.name: hp[p.name] for p in self.spec.search if p.name in hp}
            record = log.make_record(
                group=gk, candidate=tid, aux_delay=aux, extra=extra, block=None, step=step,
                seeds=[entry], adrl_version=str(row["adrl_version"]),
                git_commit=str(row["git_commit"]))
            record["fill"] = True
            target = compacted.last_file.get((gk, tid, seed)) or \
                log.log_root(self.sweep_dir) / gk / f"{log.TABLE_PREFIX}{tid}.jsonl"
            log.append(target, record)

    # ---------------------------------------------------------------- Tune events
    def start_group(self, group: Group) -> None:
        self.group = group

    def on_result(self, trial: Any, result: dict[str, Any]) -> None:
        if "record" in result:
            # A race segment: logged (and fsynced) by the trainable before it reported.
            record = json.loads(result["record"])
            self.group = self._groups[str(record["group"])]
        elif "seeds" in result and self.group is not None:
            # A trial of an Optuna-pruned group: logged here, before the table is written.
            aux, extra = candidate_params(trial.config)
            record = log.make_record(
                group=self.group.key, candidate=trial.trial_id, aux_delay=aux, extra=extra,
                block=None, step=int(result[STEP]), seeds=json.loads(result["seeds"]),
                adrl_version=self.version, git_commit=self.commit)
            log.append(log.trial_log(self.sweep_dir, self.group.key, trial.trial_id), record)
        else:
            return
        self.ingest(record, live=True)
        self.trial_stats[trial.trial_id] = {"wall_s": float(result.get("trial_wall_s", math.nan)),
                                 "cpu_s": float(result.get("trial_cpu_s", math.nan)),
                                 "env_steps": float(result.get("env_steps", 0))}
        if "candidate" not in result:  # race states are set by the race, per seed block
            self._set_state(str(record["candidate"]), "RUNNING")
        self.tick()

    def ingest(self, record: dict[str, Any], live: bool = False) -> None:
        """Apply one log record to the rows (what compaction does, record by record).

        Args:
            record: a :mod:`adrl.sweep.store.log` record.
            live: it just arrived (also written to TensorBoard).
        """
        gk, tid, step = str(record["group"]), str(record["candidate"]), int(record["step"])
        group = self._groups[gk]
        seeds = {int(rec["seed"]) for rec in record["seeds"]}
        # A trial restarted from a checkpoint re-reports later steps: drop its stale rows.
        for key in log.stale_keys(self.rows, gk, tid, seeds, step):
            del self.rows[key]
        for rec in record["seeds"]:
            row = self._row(group, record, rec)
            if live:
                self._board(group, tid, record.get("aux_delay"), int(rec["seed"])).write(
                    step, rec["return_mean"], rec["return_std"], rec.get("metrics", {}))
            self.rows[(gk, tid, int(rec["seed"]), step)] = row

    def _row(self, group: Group, record: dict[str, Any], rec: dict[str, Any]) -> dict[Any, Any]:
        """One table row: a seed's entry of a log record, in its group's context."""
        gk, tid, step = group.key, str(record["candidate"]), int(record["step"])
        aux = record.get("aux_delay")
        if (gk, tid) not in self._hparams:  # a searched trial's config is built once
            self._hparams[(gk, tid)] = json.dumps(dataclasses.asdict(self.resolved[gk].config(
                aux, dict(record.get("extra") or {})).hparams),
                sort_keys=True)
        diag = {metric_column(k): float(v) for k, v in rec.get("metrics", {}).items()}
        self.metric_columns.update(dict.fromkeys(diag))
        return {
            "sweep": self.spec.name, "env": group.env, "delay": group.delay,
            "aux_delay": aux, "noise": group.noise, "algo": group.algo,
            "seed": int(rec["seed"]), "trial_id": row_trial_id(gk, tid, int(rec["seed"])),
            "step": step,
            "return_mean": rec["return_mean"], "return_std": rec["return_std"],
            "return_count": rec["return_count"], "total_steps": self.spec.budget.total_steps,
            "trial_state": "RUNNING", "wall_s": rec["wall_s"], "hparams": self._hparams[(gk, tid)],
            # What trained the row, as its record says ("" where that was not a git checkout);
            # this run's version only for records written before the keys.
            "adrl_version": record.get("adrl_version", self.version),
            "git_commit": record.get("git_commit", self.commit), "tune_trial_id": tid,
            "env_kwargs": json.dumps(dict(self.spec.env_kwargs), sort_keys=True),
            "random_return_mean": _float(rec.get("random_return_mean")),
            "random_return_std": _float(rec.get("random_return_std")),
            **diag,
        }

    def _board(self, group: Group, tid: str, aux: Any, seed: int) -> Any:
        from adrl.tb import TB_DIR, ScalarWriter

        key = (group.key, tid, seed)
        if key not in self._boards:
            run = f"{candidate_id(aux)}-s{seed}"
            self._boards[key] = ScalarWriter(self.sweep_dir / TB_DIR / group.key / run)
        return self._boards[key]

    def close(self) -> None:
        """Close the TensorBoard writers (the table is flushed by :meth:`flush`)."""
        for board in self._boards.values():
            board.close()
        self._boards.clear()

    # ---------------------------------------------------------------- the race
    def curves(self, group: Group) -> dict[Any, dict[int, dict[int, float]]]:
        """The group's stored returns as the race reads them: Δτ → seed → step → return."""
        out: dict[Any, dict[int, dict[int, float]]] = {}
        for key, row in self.rows.items():
            if key[0] != group.key:
                continue
            aux = None if pd.isna(row["aux_delay"]) else int(row["aux_delay"])
            out.setdefault(aux, {}).setdefault(int(row["seed"]), {})[int(row["step"])] = \
                float(row["return_mean"])
        return out

    def set_race_states(self, group: Group, res: Any, failed: frozenset[Any]) -> None:
        """Each (candidate, seed)'s rows take its seed block's state in the race."""
        total_steps = self.spec.budget.total_steps
        state_of: dict[tuple[str, int], str] = {}
        for b, block in enumerate(self.resolved[group.key].blocks):
            for aux in group.aux_delays:
                reached = res.block_reached.get((aux, b), 0)
                if aux in failed:
                    state = "FAILED"
                elif reached >= total_steps:
                    state = "COMPLETE"
                elif aux in res.dropped or res.finished:
                    state = "PRUNED"
                else:
                    state = "RUNNING"
                for seed in block:
                    state_of[(candidate_id(aux), seed)] = state
        fresh = set(self.resolved.confirm_seeds)  # never raced: their own state
        for (gk, tid, seed, _), row in self.rows.items():
            if gk == group.key and (tid, seed) in state_of:
                row["trial_state"] = state_of[(tid, seed)]
            elif gk == group.key and seed in fresh:
                row["trial_state"] = "CONFIRM"
        self._races[group.key] = (group, res)

    def on_end(self, trial: Any, failed: bool) -> None:
        """A trial stopped: its state is whatever the Optuna study recorded (the truth)."""
        if "work" in trial.config:  # a race segment: the race sets the states
            self.flush()
            return
        state = self._optuna_states().get(trial.trial_id)
        if state is None:
            state = "FAILED" if failed else "RUNNING"
        self._set_state(trial.trial_id, state)
        self.flush()

    def reconcile(self, group: Group) -> int:
        """Set every trial's table state from the group's Optuna study.

        Returns:
            How many of the group's trials have finished (COMPLETE, PRUNED or FAILED).
        """
        self.group = group
        states = self._optuna_states()
        for tid, state in states.items():
            self._set_state(tid, state)
        return sum(state != "RUNNING" for state in states.values())

    def _optuna_states(self) -> dict[str, str]:
        """Tune trial id → table state, from the current group's study in the journal."""
        import optuna

        if self.group is None:
            return {}
        try:
            study = optuna.load_study(study_name=self.group.key,
                                      storage=layout.open_storage(self.sweep_dir))
        except KeyError:  # the study does not exist yet
            return {}
        names = {"COMPLETE": "COMPLETE", "PRUNED": "PRUNED", "FAIL": "FAILED"}
        out = {}
        for t in study.get_trials(deepcopy=False):
            tid = t.user_attrs.get("tune_trial_id")
            if tid is not None and not t.user_attrs.get("orphaned"):
                out[str(tid)] = names.get(t.state.name, "RUNNING")
        return out

    # ---------------------------------------------------------------- output
    def _set_state(self, tid: str, state: str) -> None:
        """The current group's trial ``tid`` (a Tune trial id) is now in ``state``."""
        gk = self.group.key if self.group is not None else ""
        self.states[(gk, tid)] = state
        for key, row in self.rows.items():
            if key[:2] == (gk, tid):
                row["trial_state"] = state

    def table(self) -> pd.DataFrame:
        if not self.rows:
            return empty_table().assign(**{c: pd.Series(dtype=t) for c, t in EXTRA_COLUMNS.items()})
        df = pd.DataFrame(list(self.rows.values()))
        if "env_kwargs" not in df:  # rows of a table written before the column existed
            df["env_kwargs"] = "{}"
        df["env_kwargs"] = df["env_kwargs"].fillna("{}")
        for c in ("random_return_mean", "random_return_std"):
            if c not in df:
                df[c] = math.nan
        df = df.sort_values(["env", "delay", "noise", "algo", "aux_delay", "tune_trial_id",
                             "seed", "step"], kind="stable", na_position="first")
        metrics = list(self.metric_columns)
        for c in metrics:
            if c not in df:
                df[c] = float("nan")
        out = df[[*COLUMNS, *EXTRA_COLUMNS, *metrics]].astype(
            {**EXTRA_COLUMNS, **dict.fromkeys(metrics, "float64")})
        return out.reset_index(drop=True)

    def flush(self) -> None:
        write_table(self.table(), results_path(self.sweep_dir))
        self._last_write = time.perf_counter()

    def tick(self) -> None:
        # Written at every result, before Tune registers the result's checkpoint: a driver
        # killed at any moment leaves a table holding every step a resume will not redo.
        self.flush()
        now = time.perf_counter()
        if now - self._last_print >= self.every_s:
            self._last_print = now
            print(self.progress_line(), file=self.stream, flush=True)

    def progress_line(self) -> str:
        counts = {s: 0 for s in ("RUNNING", "COMPLETE", "PRUNED", "FAILED")}
        for state in self.states.values():
            counts[state] = counts.get(state, 0) + 1
        steps = sum(int(r["step"]) for r in self._latest_rows())
        if self._steps0 is None:
            self._steps0 = steps
        elapsed = time.perf_counter() - self._t0
        rate = (steps - self._steps0) / max(elapsed, 1e-9)
        left = max(self.plan.env_steps - steps, 0)
        eta = f"{left / rate / 60:.1f} min" if rate > 0 else "?"
        if self._races:
            # Env steps trained, from the trainables' reports (every evaluation of a running
            # segment counts), not only the rungs the race has seen completed.
            trained = self.trained_steps()
            in_flight = sum(max(0, trained.get(key, 0) - sum(res.env_steps.values()))
                            for key, (_, res) in self._races.items() if not res.finished)
            flight = f" ({in_flight:,} in running segments)" if in_flight else ""
            # The full grid is the race's seeds: the fresh seeds' steps are counted apart.
            fresh = self.trained_steps(fresh=True)
        if len(self._races) > 1:
            states = [res for _, res in self._races.values()]
            decided = sum(res.finished for res in states)
            running = [res for res in states if not res.finished]
            spent = sum(trained.get(key, 0) for key in self._races)
            grid = sum(res.full_grid_steps for res in states)
            return (f"[sweep] race: {decided} of {len(states)} groups decided; "
                    f"{sum(len(r.pending) for r in running)} segment(s) of {len(running)} "
                    f"group(s) in this round; {spent:,} env steps{flight} = "
                    f"{spent / max(grid, 1):.0%} of the full grids so far"
                    f"{_fresh_text(sum(fresh.get(key, 0) for key in self._races))}; "
                    f"ETA ≤ {eta}")
        if self._races:
            ((group, res),) = self._races.values()
            dropped = ", ".join(str(c) for c in res.dropped) or "none"
            spent = trained.get(group.key, 0)
            return (f"[sweep] race {group.key}: {len(res.plausible)} of "
                    f"{len(group.aux_delays)} candidates in (dropped: {dropped}), "
                    f"{spent:,} env steps{flight} = {spent / max(res.full_grid_steps, 1):.0%} "
                    f"of the full grid so far{_fresh_text(fresh.get(group.key, 0))}; "
                    f"leader Δτ={res.best}; {len(res.pending)} "
                    f"segment(s) in this round; ETA ≤ {eta}")
        best = best_aux_delays(self.table(), provisional=True, window=self.resolved.window)
        best_s = ", ".join(f"{k}: Δτ={v}" for k, v in best.items()) or "-"
        done = counts["COMPLETE"] + counts["PRUNED"] + counts["FAILED"]
        return (f"[sweep] trials {done}/{self.plan.trials} done (complete {counts['COMPLETE']}, "
                f"pruned {counts['PRUNED']}, failed {counts['FAILED']}), running "
                f"{counts['RUNNING']}; best so far {best_s}; ETA ≤ {eta}")

    def trained_steps(self, fresh: bool = False) -> dict[str, int]:
        """Per group key: env steps trained so far (each series' latest step), on the race's
        seeds, or with ``fresh`` on its confirmation seeds (ids from CONFIRM_SEED_BASE)."""
        from adrl.sweep.spec.design import CONFIRM_SEED_BASE

        latest: dict[tuple[str, str, int], int] = {}
        for gk, tid, seed, step in self.rows:
            if (seed >= CONFIRM_SEED_BASE) == fresh:
                latest[(gk, tid, seed)] = max(step, latest.get((gk, tid, seed), 0))
        out: dict[str, int] = {}
        for (gk, _, _), step in latest.items():
            out[gk] = out.get(gk, 0) + step
        return out

    def _latest_rows(self) -> list[dict[str, Any]]:
        latest: dict[tuple[str, str, int], dict[str, Any]] = {}
        for (gk, tid, seed, step), row in self.rows.items():
            if (gk, tid, seed) not in latest or step > latest[(gk, tid, seed)]["step"]:
                latest[(gk, tid, seed)] = row
        return list(latest.values())


def _fresh_text(steps: int) -> str:
    """The progress line's words for the confirmation seeds' env steps ("" before any)."""
    return f", and {steps:,} on fresh seeds" if steps else ""


def best_aux_delays(table: pd.DataFrame, provisional: bool = False,
                    window: int | None = None) -> dict[str, Any]:
    """Per group: the Δτ whose seeds' scores have the highest IQM (the report's rule).

    A seed's score is :func:`adrl.results.seed_score` (the mean of its last ``window``
    evaluations; None: those in the last 10 % of the budget). Only COMPLETE candidates count
    (pruned ones stopped early). With ``provisional`` a group without a completed candidate
    reports its current leader on what it has.
    """
    out: dict[str, Any] = {}
    if table.empty:
        return out
    for key, g in table.groupby(list(GROUP_KEYS), sort=False):
        env, delay, noise, algo = (str(key[0]), int(key[1]), float(key[2]),  # type: ignore[call-overload, arg-type]
                                   str(key[3]))
        done = g[g["trial_state"] == "COMPLETE"]
        pool = done if not done.empty else (g if provisional else done)
        pool = pool[pool["return_mean"].notna()]
        if pool.empty:
            continue
        interval = int(pool["step"].min())
        k = window or default_window(int(pool["total_steps"].iloc[0]), max(1, interval))
        per_seed = pool.sort_values("step").groupby(["tune_trial_id", "seed"]).agg(
            aux=("aux_delay", "first"),
            score=("return_mean", lambda r, k=k: seed_score(r.to_numpy(dtype=float), k)))
        # Highest IQM over the seeds' scores; an exact tie goes to the smaller Δτ.
        iqms: dict[int | None, float] = {}
        for a, rows in per_seed.groupby("aux", dropna=False):
            iqms[None if pd.isna(a) else int(a)] = float(  # type: ignore[arg-type]
                interquartile_mean(rows["score"].to_numpy(dtype=float)))
        out[group_key(env, delay, noise, algo)] = rank_candidates(iqms)[0]
    return out


class MonitorProxy(Callback):
    """Tune callback forwarding to the live :class:`SweepMonitor` of a sweep directory.

    Tune pickles its callbacks with the experiment; after a resume the unpickled proxy finds
    the new process's monitor by the sweep directory instead of carrying stale state.
    """

    def __init__(self, key: str):
        self.key = key

    def _monitor(self) -> SweepMonitor | None:
        return _ACTIVE.get(self.key)

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict,
                        **info: Any) -> None:
        m = self._monitor()
        if m is not None:
            m.on_result(trial, result)

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        m = self._monitor()
        if m is not None:
            m.on_end(trial, failed=False)

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        m = self._monitor()
        if m is not None:
            m.on_end(trial, failed=True)

