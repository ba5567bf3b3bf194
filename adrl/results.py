"""The results store: one tidy Parquet table per sweep, what both wings read.

Reports and dashboards read this table. A sweep writes it from its write-ahead log
(``adrl.sweep.wal``, the source of truth a resume rebuilds the table from), so the table
holds exactly the log's rows. One row per evaluation of a trial (long format):

    column        dtype     meaning
    sweep         string    sweep name (the sweep directory's name)
    env           string    env id
    delay         int64     Δ of the task (delay-free algorithms keep the group's Δ here)
    aux_delay     Int64     Δτ (nullable: <NA> for algorithms without an auxiliary task)
    noise         float64   action-noise probability p
    algo          string    --algo name
    seed          int64     trial seed
    trial_id      string    unique id of the trial
    step          int64     env steps of training at this evaluation
    return_mean   float64   mean evaluation return
    return_std    float64   std of evaluation returns (ddof=0)
    return_count  int64     evaluation episodes
    total_steps   int64     the trial's budget (never mix budgets in one comparison)
    trial_state   string    RUNNING | COMPLETE | PRUNED | FAILED (the trial's latest state) |
                            CONFIRM (a fresh seed trained after the race to confirm its answer:
                            never part of the race's or the report's comparisons)
    wall_s        float64   seconds since the trial started
    hparams       string    JSON of the resolved hyper-parameters
    adrl_version  string    provenance
    git_commit    string    provenance (may be empty)

Optional columns (``OPTIONAL_COLUMNS``; the sweep writes them, :func:`conform` keeps them):

    tune_trial_id string    the sweep's candidate id (a race candidate: ``dt<Δτ>`` over its
                            seed blocks; otherwise Tune's trial id)
    env_kwargs    string    JSON of the env constructor arguments (``"{}"`` for none)
    random_return_mean / random_return_std
                  float64   the same evaluation under random delays (``eval_delay: random``:
                            Δ with probability 0.9, else uniform in [1, Δ]); NaN otherwise
    <diagnostic>  float64   one column per training diagnostic an agent's ``metrics()``
                            names (losses, α, α^τ, Q means, ε, lr, disagree, aux_taken, …),
                            empty where it did not report it; a name the schema already
                            uses gets the prefix ``metric_`` (:func:`diagnostic_columns`)

A (env, delay, noise, algo) tuple is a *group*: Δτ candidates are only compared within one.
Writes are atomic (temp file + rename), so a crash never leaves a corrupt table. The same
sweep directory holds the Optuna journal (``JOURNAL_FILE``), whose PRUNED/COMPLETE states the
table's ``trial_state`` mirrors; both wings locate files through this module only.

Both wings also rank Δτ candidates by the same rule, :func:`interquartile_mean` of the seeds'
final returns (the report's Δτ_best; the sweep's "best Δτ" lines).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS_FILE = "results.parquet"
# The sweep's Optuna JournalStorage (one study per group); optuna-dashboard reads it.
JOURNAL_FILE = "optuna.journal"
TRIAL_STATES = ("RUNNING", "COMPLETE", "PRUNED", "FAILED", "CONFIRM")
GROUP_KEYS = ("env", "delay", "noise", "algo")

OPTIONAL_COLUMNS: dict[str, str] = {"tune_trial_id": "string", "env_kwargs": "string",
                                     "random_return_mean": "float64",
                                     "random_return_std": "float64"}

COLUMNS: dict[str, str] = {
    "sweep": "string",
    "env": "string",
    "delay": "int64",
    "aux_delay": "Int64",
    "noise": "float64",
    "algo": "string",
    "seed": "int64",
    "trial_id": "string",
    "step": "int64",
    "return_mean": "float64",
    "return_std": "float64",
    "return_count": "int64",
    "total_steps": "int64",
    "trial_state": "string",
    "wall_s": "float64",
    "hparams": "string",
    "adrl_version": "string",
    "git_commit": "string",
}


class ResultsError(ValueError):
    """A results table that is missing, unreadable or lacks required columns."""


def results_path(sweep_dir: str | Path) -> Path:
    """Where a sweep directory keeps its results table."""
    return Path(sweep_dir) / RESULTS_FILE


def journal_path(sweep_dir: str | Path) -> Path:
    """Where a sweep directory keeps its Optuna journal."""
    return Path(sweep_dir) / JOURNAL_FILE


def empty_table() -> pd.DataFrame:
    """A zero-row table with the schema's columns and dtypes."""
    return pd.DataFrame({c: pd.Series(dtype=t) for c, t in COLUMNS.items()})


def conform(df: pd.DataFrame) -> pd.DataFrame:
    """Check required columns and cast to the schema's dtypes (extra columns are kept).

    Raises:
        ResultsError: naming the missing columns, or a bad trial_state value.
    """
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise ResultsError(f"results table lacks required columns {missing}")
    out = df.astype(COLUMNS)
    bad = sorted(set(out["trial_state"].dropna()) - set(TRIAL_STATES))
    if bad:
        raise ResultsError(f"trial_state has unknown values {bad}; allowed {list(TRIAL_STATES)}")
    return out


def write_table(df: pd.DataFrame, path: str | Path) -> Path:
    """Validate and write atomically: to a temp file beside ``path``, then rename over it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = conform(df)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        table.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # e.g. a full disk: the old table stays, no debris
        raise
    return path


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a results table (a file, or a sweep directory holding one) and check its schema.

    Raises:
        ResultsError: the file is missing or unreadable, or columns are missing.
    """
    path = Path(path)
    if path.is_dir():
        path = results_path(path)
    if not path.exists():
        raise ResultsError(f"no results table at {path} (is this a sweep directory?)")
    try:
        df = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for corrupt files
        raise ResultsError(f"cannot read results table {path}: {err}") from err
    return conform(df)


def interquartile_mean(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Mean of the middle 50% of scores (IQM, Agarwal et al. 2021).

    ``int(0.25·n)`` values are cut from each end after sorting (scipy's ``trim_mean(x, 0.25)``),
    so for n < 4 nothing is cut and the IQM is the plain mean.

    Args:
        scores: any shape; with ``axis=None`` all values are pooled (e.g. runs × tasks).
        axis: reduce along this axis only (used for bootstrap replicates, (n_boot, n)).

    Returns:
        A float for ``axis=None``; otherwise the array with ``axis`` removed.
    """
    x = np.asarray(scores, dtype=float)
    if axis is None:
        x = x.reshape(-1)
        axis = 0
    n = x.shape[axis]
    if n == 0:
        raise ValueError("interquartile_mean of an empty array")
    cut = int(0.25 * n)
    middle = np.take(np.sort(x, axis=axis), np.arange(cut, n - cut), axis=axis)
    out = middle.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


# ---------------------------------------------------------------------------- the score
# One score definition for the sweep, the race and the report: a seed's score is the mean of
# its last ``window`` evaluations (one evaluation is a few episodes, and on Acrobot a seed's
# return jumps by 100–300 between consecutive evaluations; averaging the tail steadies it).
def eval_steps(total_steps: int, eval_interval: int) -> list[int]:
    """The steps at which every trial evaluates: multiples of the interval, and the last."""
    steps = list(range(eval_interval, total_steps + 1, eval_interval))
    if not steps or steps[-1] != total_steps:
        steps.append(total_steps)
    return steps


def default_window(total_steps: int, eval_interval: int) -> int:
    """Evaluations in the last 10 % of the budget (at least 1): the default score window."""
    return max(1, sum(1 for s in eval_steps(total_steps, eval_interval)
                      if s > 0.9 * total_steps))


def seed_score(returns: list[float] | np.ndarray, window: int) -> float:
    """A seed's score: the mean of its last ``window`` evaluation returns (ordered by step).

    Args:
        returns: the seed's evaluation returns up to the step scored, oldest first.
        window: how many of the latest to average (fewer when fewer exist).
    """
    x = np.asarray(returns, dtype=float)
    if x.size == 0:
        raise ValueError("seed_score of a seed without evaluations")
    return float(x[-max(1, int(window)):].mean())


def group_key(env: str, delay: int, noise: float, algo: str) -> str:
    """The name of a (env, Δ, p, algo) group, e.g. ``Acrobot-v1_d10_p0.1_ad-dqn``; it names a
    directory, so an env's ``:`` and ``/`` (``myrobot:MyPoint-v0``, ``ALE/Pong-v5``) and any
    other character outside ``[A-Za-z0-9_.+-]`` become ``_`` (the env column keeps the name)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{env}_d{int(delay)}_p{float(noise):g}_{algo}")


# The race's answers per group (Δτ_best, plausible set, confidence, spend), written by the
# sweep when a group's race ends and read by the report: a JSON object keyed by group key.
RACE_FILE = "race.json"


def race_path(sweep_dir: str | Path) -> Path:
    """Where a sweep directory keeps the race's answers."""
    return Path(sweep_dir) / RACE_FILE


def rank_candidates(iqm_by_aux: dict[int | None, float]) -> list[int | None]:
    """The one ranking rule of Δτ candidates: highest IQM first, exact ties to the smaller Δτ.

    The sweep's "best Δτ", the race's leader and the report's Δτ_best all rank by it.

    Args:
        iqm_by_aux: Δτ (None for algorithms without one, ranked after any Δτ on a tie) → the
            IQM of its seeds' scores (non-finite values rank last).
    """
    def key(item: tuple[int | None, float]) -> tuple[float, float]:
        aux, iqm = item
        return (-iqm if np.isfinite(iqm) else np.inf, np.inf if aux is None else float(aux))

    return [aux for aux, _ in sorted(iqm_by_aux.items(), key=key)]


def metric_column(name: str) -> str:
    """The column of an agent diagnostic: its own name, ``metric_<name>`` if the schema has it."""
    return f"metric_{name}" if name in COLUMNS or name in OPTIONAL_COLUMNS else name


def diagnostic_columns(df: pd.DataFrame) -> list[str]:
    """The diagnostic columns of a results table: every column beyond the schema's."""
    known = {*COLUMNS, *OPTIONAL_COLUMNS}
    return [c for c in df.columns if c not in known]
