"""The results store: one tidy Parquet table per sweep, what both wings read.

Reports and dashboards read this table. A sweep writes it from its write-ahead log
(``adrl.sweep.store.log``, the source of truth a resume rebuilds the table from), so the table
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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from adrl.compare import MAX_SEEDS_ESTIMATE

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


# ---------------------------------------------------------------------------- the answer's words
# Both wings write the same answer: the sweep's CLI line and race.json's "line", the report's
# answer card and ``adrl report``'s line per group are all :func:`answer_text` of one record.
SIGNIFICANT = 3  # the one precision rule: the largest figure shown together gets 3 digits
DASH = "—"


def figures(*xs: object) -> list[str]:
    """Numbers shown together (a value and its interval, a mean and its std), by the one
    precision rule: the largest finite magnitude among them gets ``SIGNIFICANT`` significant
    digits and every one of them the same decimals. Integers stay whole; None, NA and NaN are
    an em dash, ±∞ is ∞ / −∞.

    >>> figures(1.41, -1.076, 3.896)
    ['1.41', '-1.08', '3.90']
    """
    vals: list[float | None] = []
    for x in xs:
        try:
            vals.append(float(x))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            vals.append(None)
    finite = [abs(v) for v in vals if v is not None and np.isfinite(v)]
    top = max(finite, default=0.0)
    decimals = 0
    if top > 0:
        decimals = max(0, SIGNIFICANT - 1 - int(np.floor(np.log10(top))))
        if round(top, decimals) >= 10 ** (SIGNIFICANT - decimals) and decimals:
            decimals -= 1  # 9.996 rounds up to 10.0, not 10.00
    out = []
    for x, v in zip(xs, vals, strict=True):
        if v is None or np.isnan(v):
            out.append(DASH)
        elif np.isinf(v):
            out.append("∞" if v > 0 else "−∞")
        elif isinstance(x, (int, np.integer)) and not isinstance(x, bool):
            out.append(str(int(x)))
        else:
            text = f"{v:.{decimals}f}"
            out.append(text[1:] if text.lstrip("-0.") == "" and text.startswith("-") else text)
    return out


def figure(x: object) -> str:
    """One number by the one precision rule (:func:`figures`)."""
    return figures(x)[0]


def answer_label(env: str, delay: int, noise: float, algo: str) -> str:
    """A group as its answer names it: "toy-tradeoff Δ=5 ad-ql" (p only when noisy)."""
    return f"{env} Δ={delay}" + (f" p={noise:g}" if noise else "") + f" {algo}"


def _order(key: str) -> tuple[int, int]:
    return (1, 0) if key == "-" else (0, int(key))


def _dts(keys: list[str]) -> str:
    return "Δτ = " + ", ".join(keys)


def _is(keys: list[str]) -> str:
    return "is" if len(keys) == 1 else "are"


def _seeds(ns: list[int]) -> str:
    lo, hi = min(ns, default=0), max(ns, default=0)
    return f"{lo} seed{'' if hi == 1 else 's'}" if lo == hi else f"{lo}–{hi} seeds"


def _upper(text: str) -> str:
    return text[:1].upper() + text[1:]


def about_seeds(n: int) -> str:
    """"about 36", or "more than 10000" past what the estimate counts."""
    return f"more than {MAX_SEEDS_ESTIMATE}" if n > MAX_SEEDS_ESTIMATE else f"about {n}"


def continuation_text(cont: Mapping[str, Any] | None) -> str:
    """The answer's offer to settle its open comparisons in the same directory (``continue``
    of a race's record: :func:`adrl.sweep.decide.answer.continuation`), or "" where more
    seeds would not: e.g. "To settle them: the same command with --seeds 36 (about 6.6M env
    steps, ≈ 12 min of one worker); within this race's cap of 40 seeds: the same plan, its
    error rate kept"."""
    if not cont:
        return ""
    n, steps = int(cont["seeds"]), int(cont["env_steps"])
    cost = f"about {_count(steps)} env steps"
    if cont.get("eta_s") is not None:
        cost += f", ≈ {_duration(float(cont['eta_s']))} of one worker"
    cap = int(cont["cap"])
    plan = (f"within this race's cap of {cap} seeds: the same plan, its error rate kept"
            if cont.get("within_cap") else
            f"past this race's cap of {cap} seeds, that re-plans the race (each design then "
            "holds at its own confidence: docs/race.md, Extending a race)")
    which = (f"Δτ = {_fmt_dt(cont['vs'])} against {_fmt_dt(cont['best'])}"
             if "vs" in cont else "it")
    return f"To settle {which}: the same command with --seeds {n} ({cost}); {plan}"


def _duration(seconds: float) -> str:
    """Seconds as read: 40 s, 12 min, 3.5 h."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _fmt_dt(c: Any) -> str:
    return "-" if c is None else str(c)


def _count(n: int) -> str:
    """A count of env steps as read: 800, 12k, 2.8M."""
    if n < 10_000:
        return f"{n:,}"
    if n < 1_000_000:
        return f"{n / 1000:.0f}k"
    return f"{n / 1e6:.1f}M"


def answer_text(label: str, record: Mapping[str, Any]) -> str:
    """The answer sentence of one group: the recommendation first, then what it rests on.

    ``record`` holds the facts, keyed by candidate ("3"; "-" for an algorithm without Δτ): a
    race's ``race.json`` entry, or the report's one look at the budget. It needs ``best`` and
    ``evidence`` (per candidate its ``verdict`` — best, equivalent, not separable, worse or
    failed — the ``seeds`` it was paired with the best on and, for an open comparison,
    ``seeds_needed``: paired seeds in all that would decide it, None where no number would);
    and uses ``scores`` (the ranking score), ``seeds`` (seed ids), ``epsilon``, ``confidence``
    and ``spend`` (the fraction of the full grid trained) where given.

    A tie is never presented as a winner: where nothing is shown worse than the highest score
    the sentence opens "No Δτ is shown better on N seeds yet", and it says what more seeds
    would buy only where a number of seeds would decide a comparison (never for equal scores
    that sit at ε).

    >>> answer_text("g", {"best": 4, "spend": 0.5, "evidence": {
    ...     "3": {"verdict": "not separable", "seeds": 3, "seeds_needed": 36},
    ...     "4": {"verdict": "best"}, "0": {"verdict": "worse", "seeds": 3}}})
    'g: Use Δτ = 4. Δτ = 3 is as good as far as 3 seeds can tell (about 36 seeds in all \
would decide it); Δτ = 0 is worse. 50 % of the full grid's env steps.'
    """
    evidence = {str(k): v for k, v in record.get("evidence", {}).items()}
    keys = sorted(evidence, key=_order)
    verdict = {k: str(evidence[k].get("verdict")) for k in keys}
    scores = {str(k): v for k, v in (record.get("scores") or {}).items()}
    seed_ids = {str(k): v for k, v in (record.get("seeds") or {}).items()}
    b = "-" if record.get("best") is None else str(record["best"])
    tail = []
    if record.get("confidence") is not None:
        tail.append(f"tested at {100 * float(record['confidence']):g} % confidence")
    if record.get("spend") is not None:
        tail.append(f"{100 * float(record['spend']):.0f} % of the full grid's env steps")

    def sentences(*xs: str) -> str:
        end = [_upper("; ".join(tail))] if tail else []
        return f"{label}: " + " ".join(f"{x}." for x in (*xs, *end, raced, more) if x)

    more = continuation_text(record.get("continue"))
    cells = list(record.get("suggested_from") or [])
    raced = (f"Raced a suggested Δτ set (adrl suggest, from {len(cells)} cell"
             f"{'s' if len(cells) != 1 else ''}: {'; '.join(cells)})" if cells else "")

    if len(keys) == 1:  # a lone configuration: nothing was compared, nothing tested
        (k,) = keys
        tail = tail[1:] if record.get("confidence") is not None else tail
        what = "No Δτ to choose" if k == "-" else f"Δτ = {k}, the only candidate"
        if verdict[k] == "failed":
            tail.clear()
            return sentences(f"{what}{', and it' if k == '-' else ','} failed: no score (see "
                             "its trials' errors)")
        score = scores.get(k)
        got = (f"score {figure(score)} over {_seeds([len(seed_ids.get(k, ()))])}"
               if score is not None else "no score")
        return sentences(f"{what}: nothing compared ({got})")
    if "best" not in verdict.values():
        tail.clear()
        return sentences("Every candidate failed: no score (see the trials' errors)")

    def of(v: str) -> list[str]:
        return [k for k in keys if verdict[k] == v]

    def same(k: str) -> bool:
        return k in scores and b in scores and scores[k] == scores[b]

    def n_of(ks: list[str]) -> list[int]:
        ns = [int(evidence[k]["seeds"]) for k in ks if evidence[k].get("seeds") is not None]
        return ns or [len(seed_ids.get(b, ()))]

    open_, equal, worse, failed = (of("not separable"), of("equivalent"), of("worse"),
                                   of("failed"))
    # What more seeds would buy: only the comparisons a number of seeds would decide.
    needs = [(k, int(evidence[k]["seeds_needed"])) for k in open_
             if evidence[k].get("seeds_needed") is not None]
    each = ", ".join(f"{about_seeds(n) if i == 0 else about_seeds(n).removeprefix('about ')} for "
                     f"{'Δτ = ' if i == 0 else ''}{k}" for i, (k, n) in enumerate(needs))
    eps = figure(float(record.get("epsilon") or 0.0))
    alike = [k for k in equal if same(k)]
    within = [k for k in equal if not same(k)]
    shown = (f"{_dts(within)} {_is(within)} shown within ε = {eps} of Δτ = {b} on "
             f"{_seeds(n_of(within))}") if within else ""
    rest = ([f"{_dts(worse)} {_is(worse)} worse"] if worse else []) + (
        [f"{_dts(failed)} failed"] if failed else [])
    if open_ and not worse:
        # Nothing is shown worse than the highest score: no Δτ is shown better yet.
        top = [b, *(k for k in keys if k != b and same(k) and verdict[k] != "failed")]
        head = f"No Δτ is shown better on {_seeds(n_of(open_))} yet"
        if len(top) == len(keys) - len(failed):
            head += f": {_dts(top)} scored the same"
        elif len(top) > 1:
            head += f"; {_dts(top)} scored the same, the highest"
        else:
            head += f"; Δτ = {b} scored highest"
        buy = "" if not needs else (
            f"{_upper(about_seeds(needs[0][1]))} seeds in all would decide Δτ = {b} against "
            f"Δτ = {needs[0][0]}" if len(needs) == 1
            else f"Seeds in all that would decide Δτ = {b} against each: {each}")
        return sentences(head, "; ".join([*([shown] if shown else []), *rest]), buy)
    same_text = f"{_dts(alike)} scored the same" if alike else ""
    if open_:
        buy = "" if not needs else (
            f" ({about_seeds(needs[0][1])} seeds in all would decide it)" if len(needs) == 1
            and len(open_) == 1 else f" (seeds in all that would decide each: {each})")
        others = [f"{_dts(open_)} {_is(open_)} as good as far as {_seeds(n_of(open_))} can "
                  f"tell{buy}", *(x for x in (same_text, shown) if x), *rest]
        return sentences(f"Use Δτ = {b}", "; ".join(others))
    head = f"Use Δτ = {b}"
    if equal:
        head += f", or equally {_dts(equal)}"
        if alike and not within:
            head += ", which scored the same"
        elif within and not alike:
            head += f", shown within ε = {eps} of it on {_seeds(n_of(within))}"
        else:
            head += f" ({same_text}; {shown})"
    return sentences(head, "; ".join(rest))
