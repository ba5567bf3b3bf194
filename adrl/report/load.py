"""Load a sweep's results table and reduce it to one row per trial, plus normalization references.

The report reads only the results table (``adrl.results``); nothing here knows how the sweep ran.
Scoring rules, stated once:

- a trial's *final* score is :func:`adrl.results.seed_score`: the mean of its last ``window``
  evaluations (the sweep's ``score.window``, by default those in the last 10 % of the budget),
  the same rule the sweep's race decides by; its *auc* score is the time-averaged return over
  its evaluations (``stats.area_under_curve``);
- only COMPLETE trials are scored; PRUNED ones are counted (with the step they stopped at),
  RUNNING and FAILED ones are counted and otherwise ignored;
- trials are only ever compared at the same budget (``total_steps``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from adrl.algos import ALGOS
from adrl.report import stats
from adrl.results import (
    COLUMNS,
    RESULTS_FILE,
    ResultsError,
    default_window,
    race_path,
    read_table,
    seed_score,
)

#: A comparison group plus its budget: candidates are only compared within one of these.
GROUP = ("env", "delay", "noise", "algo", "total_steps")
SELECTIONS = ("final", "auc")
#: (env, delay, noise, algo, total_steps), typed.
GroupKey = tuple[str, int, float, str, int]
RANDOM_ALGO = "random"
#: What the sweep's one score-scale rule gave each group (adrl.sweep.scale writes it; the
#: report reads the file, not the sweep's code: the two wings never import each other).
REFERENCES_FILE = "references.json"


def group_key(raw: Any) -> GroupKey:
    """A pandas group key (in GROUP order) with plain Python types."""
    return (str(raw[0]), int(raw[1]), float(raw[2]), str(raw[3]), int(raw[4]))


class ReportError(ValueError):
    """The report cannot be built at all (no sweep here, unreadable or malformed table)."""


@dataclass(frozen=True)
class SweepData:
    """A loaded sweep.

    Attributes:
        sweep_dir: the directory given.
        table: the conformed results table (one row per evaluation).
        problems: messages about rows that were dropped or look odd.
        window: evaluations averaged into a seed's score (None: the default per budget).
        answers: the race's answer per group key (``race.json``; empty without a race).
        references: the score-scale references the sweep resolved per group
            (``references.json``: env, delay, noise, random, delay_free and their sources;
            empty for a sweep made before it), see :func:`sweep_reference`.
    """

    sweep_dir: Path
    table: pd.DataFrame
    problems: tuple[str, ...] = ()
    window: int | None = None
    answers: dict[str, Any] | None = None
    references: dict[str, Any] | None = None


def load_sweep(sweep_dir: str | Path) -> SweepData:
    """Read ``SWEEP_DIR/results.parquet`` with a clear message for every way it can be missing.

    Raises:
        ReportError: the directory does not exist, holds no results table (a foreign directory),
            the table is unreadable, lacks required columns, or has no rows.
    """
    path = Path(sweep_dir)
    if not path.exists():
        raise ReportError(f"{path} does not exist")
    if not path.is_dir():
        raise ReportError(f"{path} is not a directory; give the sweep directory")
    if not (path / RESULTS_FILE).exists():
        raise ReportError(
            f"{path} holds no {RESULTS_FILE}: not a sweep directory, or the sweep has not "
            "recorded an evaluation yet"
        )
    try:
        table = read_table(path)
    except ResultsError as err:
        raise ReportError(str(err)) from err
    if table.empty:
        raise ReportError(f"{path / RESULTS_FILE} has no rows yet; nothing to report")
    problems: list[str] = []
    dupes = table.duplicated(["trial_id", "step"], keep="last")
    if dupes.any():
        # A resumed trial can report a step twice; its latest report wins.
        problems.append(f"{int(dupes.sum())} repeated (trial_id, step) rows; kept the latest")
        table = table[~dupes]
    window = None
    spec_file = path / "sweep.json"  # the sweep's identity: its score window, if it set one
    if spec_file.exists():
        import json

        window = json.loads(spec_file.read_text()).get("identity", {}).get("score_window")
    answers: dict[str, Any] = {}
    if race_path(path).exists():
        import json

        answers = json.loads(race_path(path).read_text())
    references: dict[str, Any] = {}
    if (path / REFERENCES_FILE).exists():
        import json

        references = json.loads((path / REFERENCES_FILE).read_text())
    return SweepData(path, table.reset_index(drop=True), tuple(problems), window, answers,
                     references)


def trial_summary(table: pd.DataFrame, window: int | None = None
                  ) -> tuple[pd.DataFrame, list[str]]:
    """One row per trial: its keys, state, last step, final and auc scores, eval count.

    Args:
        table: a conformed results table.
        window: evaluations averaged into the *final* score; None: the evaluations in the last
            10 % of the trial's budget (``adrl.results.default_window``, the interval read
            from the trial's first evaluation step).

    Returns:
        (trials, problems). ``trials`` has the GROUP columns plus aux_delay (Int64), seed,
        trial_id, trial_state, last_step, final, auc, n_evals.
    """
    problems: list[str] = []
    rows = []
    for trial_id, g in table.sort_values(["trial_id", "step"]).groupby("trial_id", sort=True):
        last = g.iloc[-1]
        steps = g["step"].to_numpy(dtype=float)
        rets = g["return_mean"].to_numpy(dtype=float)
        state = str(last["trial_state"])
        if state == "COMPLETE" and int(last["step"]) < int(last["total_steps"]):
            problems.append(
                f"trial {trial_id} is COMPLETE but its last evaluation is at step "
                f"{int(last['step'])} < budget {int(last['total_steps'])}; scored there"
            )
        n_last = window if window is not None else default_window(
            int(last["total_steps"]), max(1, int(steps[0])))
        rows.append({
            **{k: last[k] for k in GROUP},
            "aux_delay": last["aux_delay"],
            "seed": int(last["seed"]),
            "trial_id": str(trial_id),
            "trial_state": state,
            "last_step": int(last["step"]),
            "final": seed_score(rets, n_last),
            # the same rule on the random-delay evaluations (eval_delay: random), else NaN
            "final_random": _random_score(g, n_last),
            "auc": stats.area_under_curve(steps, rets),
            "n_evals": len(g),
            **({"env_kwargs": last["env_kwargs"]} if "env_kwargs" in g else {}),
        })
    trials = pd.DataFrame(rows)
    if trials.empty:
        trials = pd.DataFrame(columns=[*GROUP, "aux_delay", "seed", "trial_id", "trial_state",
                                       "last_step", "final", "final_random", "auc", "n_evals"])
    trials = trials.astype({k: COLUMNS[k] for k in (*GROUP, "aux_delay")})
    return trials, problems


def _random_score(rows: pd.DataFrame, window: int) -> float:
    """A trial's score under random delays (its random-delay evaluations), NaN if none."""
    if "random_return_mean" not in rows:
        return float("nan")
    rand = rows["random_return_mean"].to_numpy(dtype=float)
    rand = rand[np.isfinite(rand)]
    return seed_score(rand, window) if rand.size else float("nan")


@dataclass(frozen=True)
class Reference:
    """Random and delay-free returns that normalize one (env, noise, budget).

    Attributes:
        ret_rand: random-policy return.
        ret_df: delay-free agent return.
        source: "measured" (this sweep's own runs) or "paper" (the shipped data file).
        total_steps: the budget the references were measured at.
        detail: a short human-readable origin (algos and seed counts, or the citation).
    """

    ret_rand: float
    ret_df: float
    source: str
    total_steps: int
    detail: str

    @property
    def label(self) -> str:
        """What the tables print, e.g. ``measured@50000`` or ``paper@1000000``."""
        return f"{self.source}@{self.total_steps}"


def paper_references(path: str | Path | None = None) -> pd.DataFrame:
    """The shipped ``adrl/data/normalization_references.csv`` (or another file of that shape).

    Columns: env, delay_free_return, random_return, total_steps, noise, source.
    """
    if path is None:
        text = resources.files("adrl").joinpath("data/normalization_references.csv").read_text()
    else:
        text = Path(path).read_text()
    rows = list(csv.DictReader(text.splitlines()))
    df = pd.DataFrame(rows)
    return df.astype({"delay_free_return": float, "random_return": float, "total_steps": int,
                      "noise": float})


def delay_free_algos() -> frozenset[str]:
    """Algorithms whose returns serve as the delay-free reference (from adrl.algos)."""
    return frozenset(name for name, spec in ALGOS.items() if spec.delay_free)


def reference_algos() -> frozenset[str]:
    """Algorithms that are normalizers, not methods: random plus the delay-free ones."""
    return delay_free_algos() | {RANDOM_ALGO}


def sweep_reference(stored: Mapping[str, Any] | None, env: str, delay: int | None,
                    noise: float, total_steps: int) -> Reference | None:
    """The references the sweep's rule gave the task (env, Δ, p) in ``references.json``
    (:attr:`SweepData.references`), where the spec's ``references:`` supplied an end of them
    (the other one shipped, or the random policy's return measured by the sweep) and both
    are known; otherwise None (shipped and trial-measured references are looked up by
    :func:`find_reference` itself). Labelled ``spec@<the trials' budget>``."""
    for entry in (stored or {}).values():
        if (entry.get("env") != env or (delay is not None and entry.get("delay") != delay)
                or not np.isclose(float(entry.get("noise", math.nan)), noise)):
            continue
        rand, free = entry.get("random"), entry.get("delay_free")
        if rand is None or free is None or "spec" not in (entry.get("random_source"),
                                                          entry.get("delay_free_source")):
            return None
        how = {"measured": "measured by the sweep: the random policy's evaluation return"}
        r_src, d_src = entry.get("random_source"), entry.get("delay_free_source")
        return Reference(float(rand), float(free), "spec", int(total_steps),
                         f"the sweep spec's references: delay-free {float(free):g} ({d_src}), "
                         f"random {float(rand):g} ({how.get(str(r_src), r_src)})")
    return None


def find_reference(
    trials: pd.DataFrame, paper: pd.DataFrame, env: str, noise: float, total_steps: int,
    delay: int | None = None, stored: Mapping[str, Any] | None = None,
) -> Reference | None:
    """The references for one (env, noise, budget), never mixing budgets or sources.

    The spec's own win (``stored``: the sweep's ``references.json``, :func:`sweep_reference`:
    what the race's ε was resolved from). Then measured references: COMPLETE random and
    delay-free trials of the same env, noise and budget (pooled over the Δ they were filed
    under, which they ignore), final returns averaged over seeds. Both must be measured to
    use them. Otherwise, for adrl's toys given the task's ``delay``, the exact ones
    (``adrl.tabular.references``: the optimal Δ-delayed and the uniform-random expected
    evaluation return, with the sweep's env_kwargs and action noise), labelled ``solver``.
    Otherwise the paper's row for the env at the same noise, if any (its budget, 1M steps,
    is carried in the label). Otherwise None.
    """
    given = sweep_reference(stored, env, delay, noise, total_steps)
    if given is not None:
        return given
    same = trials[(trials["env"] == env) & np.isclose(trials["noise"], noise)
                  & (trials["total_steps"] == total_steps) & (trials["trial_state"] == "COMPLETE")]
    rand = same[same["algo"] == RANDOM_ALGO]
    df_algos = delay_free_algos()
    free = same[same["algo"].isin(df_algos)]
    if len(rand) and len(free):
        names = ",".join(sorted(set(free["algo"])))
        return Reference(float(rand["final"].mean()), float(free["final"].mean()), "measured",
                         int(total_steps),
                         f"random n={len(rand)}, {names} n={len(free)} at {total_steps} steps")
    if delay is not None:
        from adrl.envs import LOCAL_ENVS

        if env in LOCAL_ENVS:
            import json

            from adrl.tabular.references import toy_references

            settings = (sorted({str(k) for k in trials.loc[trials["env"] == env, "env_kwargs"]
                                .dropna()}) if "env_kwargs" in trials else [])
            # A table holding several settings of the toy has no single exact reference.
            if len(settings) <= 1:
                kwargs: dict[str, Any] = json.loads(settings[0]) if settings else {}
                ret_rand, ret_opt = toy_references(env, delay, noise, kwargs)
                extra = f", {kwargs}" if kwargs else ""
                return Reference(ret_rand, ret_opt, "solver", int(total_steps),
                                 f"exact solver: optimal Δ={delay}-delayed and uniform-random "
                                 f"evaluation returns (p={noise:g}{extra})")
    return _paper_reference(paper, env, noise)


def _paper_reference(paper: pd.DataFrame, env: str, noise: float) -> Reference | None:
    """The paper's row for ``env`` at ``noise`` (its 1M-step budget in the label), or None."""
    hit = paper[(paper["env"] == env) & np.isclose(paper["noise"], noise)]
    if len(hit):
        row = hit.iloc[0]
        return Reference(float(row["random_return"]), float(row["delay_free_return"]), "paper",
                         int(row["total_steps"]), str(row["source"]))
    return None
