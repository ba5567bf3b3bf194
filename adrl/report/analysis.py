"""The report's numbers: per-trial rows in, numeric DataFrames out (:func:`analyze`).

Pure functions over pandas frames; :mod:`adrl.report.tables` renders what they return. Every
table is keyed by a group (env, Δ, p, algo) and its budget:

- ``per_aux_delay``: one row per Δτ candidate of an AD algorithm — its score over COMPLETE seeds
  (mean ± std, IQM with a stratified-bootstrap interval), seed counts, and pruning facts.
- ``best_aux_delay``: one row per group that has a completed Δτ = 0 — Δτ_best (highest IQM;
  exact ties go to the smaller Δτ; the race's best where the group raced), its score, the
  paper's relative score, P(Δτ_best beats 0), the runner-up, a ``tie`` flag when it is tied,
  and, by the one interval rule (:mod:`adrl.compare`; the race's verdicts where it raced),
  ``tied_with`` (not shown worse: equivalent or not separable), ``equivalent`` and ``worse``
  (space-separated Δτ; ``tied_with`` empty = decisive).
- ``normalized_scores``: long format, one row per (env, Δ, p, budget, method), AD algorithms at
  their Δτ_best, normalized by the references each row names, with the per-seed scores that
  :func:`method_ranking` compares methods by.
- ``references``: the normalization references each (env, p, budget) used.
- ``robustness``: constant- vs random-delay evaluation per (group, Δτ).

Scores are delay-free-normalized when a reference exists (``scale = normalized``), otherwise raw
returns (``scale = raw``); the scale and the reference are columns, never implicit.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from adrl.compare import plausible_set
from adrl.envs import LOCAL_ENVS
from adrl.report import stats
from adrl.report.load import (
    GROUP,
    SELECTIONS,
    Reference,
    find_reference,
    group_key,
    reference_algos,
)
from adrl.results import group_key as results_group_key
from adrl.results import rank_candidates

ROBUSTNESS_COLUMNS = [*GROUP, "aux_delay", "n_seeds", "constant_mean", "constant_std",
                      "random_mean", "random_std", "change", "scale"]


@dataclass(frozen=True)
class Analysis:
    """Everything the renderers need, as numeric tables plus messages.

    Attributes:
        per_aux_delay: one row per (group, Δτ) candidate.
        best_aux_delay: one row per complete group.
        normalized_scores: long format, one row per (env, Δ, p, budget, method).
        references: one row per (env, p, budget) that has a reference.
        problems: why groups or rows were left out (the partial report still renders).
        selection: "final" or "auc".
        confidence: interval mass of every CI.
        answers: the sweep's race answers per group key (``race.json``), if it raced.
        window: the score window the sweep set (None: the default per budget).
    """

    per_aux_delay: pd.DataFrame
    best_aux_delay: pd.DataFrame
    normalized_scores: pd.DataFrame
    references: pd.DataFrame
    problems: list[str] = field(default_factory=list)
    selection: str = "final"
    confidence: float = 0.95
    answers: dict[str, Any] = field(default_factory=dict)
    window: int | None = None
    robustness: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(
        columns=ROBUSTNESS_COLUMNS))


def _key_seed(seed: int, key: Sequence[object]) -> np.random.Generator:
    # Each candidate gets its own stream, so adding a group to a sweep leaves the other
    # groups' intervals unchanged (which ``--compare`` relies on).
    return np.random.default_rng([seed, zlib.crc32(repr(tuple(key)).encode())])


def group_label(key: Sequence[object]) -> str:
    """``env Δ=… p=… algo (T=…)`` for messages."""
    env, delay, noise, algo, total = key
    return f"{env} Δ={delay} p={noise:g} {algo} (T={total})"


def analyze(
    trials: pd.DataFrame,
    paper: pd.DataFrame,
    *,
    selection: str = "final",
    seed: int = 0,
    n_boot: int = 2000,
    confidence: float = 0.95,
    answers: Mapping[str, Any] | None = None,
    stored: Mapping[str, Any] | None = None,
) -> Analysis:
    """Compute all tables from the per-trial summary (``load.trial_summary``).

    Args:
        trials: one row per trial.
        paper: the paper's references (``load.paper_references``).
        selection: score each trial by its "final" evaluation or its "auc".
        seed: seeds the bootstrap (per candidate, see ``_key_seed``).
        n_boot: bootstrap replicates per interval.
        confidence: interval mass.
        answers: the sweep's race answers per group key (``race.json``): a group that raced
            takes Δτ_best and ``tied with`` from its race, so the table and the answer card
            never disagree; other groups get the same rule as one look at the budget
            (:func:`adrl.compare.plausible_set`).
        stored: the sweep's ``references.json`` (``SweepData.references``): a task
            whose spec gave references is normalized by what the race's ε came from
            (``load.find_reference``).
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection={selection!r} must be one of {SELECTIONS}")
    problems: list[str] = []
    refs: dict[tuple[object, ...], Reference | None] = {}

    def ref_for(env: str, noise: float, total: int, delay: int) -> Reference | None:
        # A toy's exact references depend on Δ, and so may a sweep's (its measured random
        # end); trial-measured and paper ones do not.
        by_delay = env in LOCAL_ENVS or any(e.get("env") == env
                                            for e in (stored or {}).values())
        k = (env, float(noise), int(total), int(delay) if by_delay else None)
        if k not in refs:
            refs[k] = find_reference(trials, paper, env, noise, total, delay=int(delay),
                                     stored=stored)
        return refs[k]

    def scaled(rows: pd.DataFrame, ref: Reference | None) -> np.ndarray:
        raw = rows[selection].to_numpy(dtype=float)
        return raw if ref is None else stats.normalized_score(raw, ref.ret_rand, ref.ret_df)

    ad = trials[trials["aux_delay"].notna()]
    per_rows: list[dict[str, object]] = []
    best_rows: list[dict[str, object]] = []
    scores_of: dict[tuple[object, ...], np.ndarray] = {}
    by_seed: dict[tuple[object, ...], dict[int, float]] = {}
    for raw_key, g in ad.groupby(list(GROUP), sort=True):
        key = group_key(raw_key)
        ref = ref_for(key[0], key[2], key[4], key[1])
        cands: list[dict[str, object]] = []
        for raw_aux, c in g.groupby("aux_delay", sort=True):
            aux = int(raw_aux)  # type: ignore[arg-type]
            done = c[c["trial_state"] == "COMPLETE"]
            pruned = c[c["trial_state"] == "PRUNED"]
            s = scaled(done, ref)
            mean, std = stats.mean_std(s)
            if len(s):
                iqm = float(stats.interquartile_mean(s))
                lo, hi = stats.stratified_bootstrap_ci(
                    [s], _key_seed(seed, (*key, int(aux))), n_boot=n_boot, confidence=confidence)
            else:
                iqm = lo = hi = math.nan
            row: dict[str, object] = {
                **dict(zip(GROUP, key, strict=True)),
                "aux_delay": int(aux),
                "score_mean": mean, "score_std": std, "iqm": iqm, "iqm_lo": lo, "iqm_hi": hi,
                "return_mean": float(done[selection].mean()) if len(done) else math.nan,
                "n_seeds": len(done),
                "n_pruned": len(pruned),
                "pruned_at": " ".join(str(v) for v in sorted(pruned["last_step"].astype(int))),
                "n_running": int((c["trial_state"] == "RUNNING").sum()),
                "n_failed": int((c["trial_state"] == "FAILED").sum()),
                "scale": "raw" if ref is None else "normalized",
                "reference": "none" if ref is None else ref.label,
                "is_best": False,
            }
            scores_of[(*key, int(aux))] = s
            by_seed[(*key, int(aux))] = dict(zip(done["seed"].astype(int), s.tolist(),
                                                 strict=True))
            cands.append(row)
        per_rows.extend(cands)
        env, delay, noise, algo = str(key[0]), int(key[1]), float(key[2]), str(key[3])
        answer = (answers or {}).get(results_group_key(env, delay, noise, algo))
        best = _pick_best(key, cands, scores_of, ref, problems, by_seed, answer,
                          1.0 - confidence)
        if best is not None:
            best_rows.append(best)
            for row in cands:
                row["is_best"] = row["aux_delay"] == best["aux_delay_best"]

    per = pd.DataFrame(per_rows, columns=PER_AUX_COLUMNS)
    best_df = pd.DataFrame(best_rows, columns=BEST_COLUMNS)
    for group in ad.groupby(list(GROUP)).groups:
        gk = group_key(group)
        r = ref_for(gk[0], gk[2], gk[4], gk[1])
        if r is None:
            problems.append(f"{group_label(gk)}: no random/delay-free reference at this budget "
                            "and noise (none measured, none shipped); scores are raw returns")
        elif r.total_steps != gk[4]:
            problems.append(f"{gk[0]} p={gk[2]:g} (T={gk[4]}): normalized by the {r.label} "
                            "references, measured at a different budget than the trials")
    normalized = _normalized_long(trials, best_df, scaled, ref_for, problems,
                                  seed=seed, n_boot=n_boot, confidence=confidence)
    # One row per distinct reference (a toy's groups at several Δ may share a measured one).
    ref_rows = list({
        (k[0], k[1], k[2], r.ret_rand, r.ret_df, r.label, r.detail): None
        for k, r in sorted(refs.items(), key=lambda kv: repr(kv[0])) if r is not None})
    references = pd.DataFrame(ref_rows, columns=REFERENCE_COLUMNS)
    robust = _robustness(trials, scaled, ref_for)
    return Analysis(per, best_df, normalized, references, sorted(set(problems), key=problems.index),
                    selection, confidence, robustness=robust)


def _robustness(
    trials: pd.DataFrame,
    scaled: Callable[[pd.DataFrame, Reference | None], np.ndarray],
    ref_for: Callable[[str, float, int, int], Reference | None],
) -> pd.DataFrame:
    """Constant- vs random-delay evaluation per (group, Δτ): COMPLETE seeds evaluated both ways.

    Scores are the final (window) scores, normalized like the other tables when the group has
    a reference; ``change`` = random − constant (negative: random delays cost that much).
    """
    if "final_random" not in trials:
        return pd.DataFrame(columns=ROBUSTNESS_COLUMNS)
    done = trials[(trials["trial_state"] == "COMPLETE") & trials["final_random"].notna()]
    rows = []
    for raw_key, g in done.groupby([*GROUP, "aux_delay"], sort=True, dropna=False):
        key = group_key(raw_key[:-1])
        ref = ref_for(key[0], key[2], key[4], key[1])
        const = scaled(g, ref)
        rand = scaled(g.assign(final=g["final_random"]), ref)
        c_mean, c_std = stats.mean_std(const)
        r_mean, r_std = stats.mean_std(rand)
        rows.append({**dict(zip(GROUP, key, strict=True)),
                     "aux_delay": raw_key[-1], "n_seeds": len(g),
                     "constant_mean": c_mean, "constant_std": c_std,
                     "random_mean": r_mean, "random_std": r_std,
                     "change": r_mean - c_mean,
                     "scale": "raw" if ref is None else "normalized"})
    return pd.DataFrame(rows, columns=ROBUSTNESS_COLUMNS)


PER_AUX_COLUMNS = [*GROUP, "aux_delay", "score_mean", "score_std", "iqm", "iqm_lo", "iqm_hi",
                   "return_mean", "n_seeds", "n_pruned", "pruned_at", "n_running", "n_failed",
                   "scale", "reference", "is_best"]
BEST_COLUMNS = [*GROUP, "aux_delay_best", "score_mean", "score_std", "iqm", "iqm_lo", "iqm_hi",
                "relative_score", "p_beats_zero", "n_seeds", "runner_up", "runner_up_lo",
                "runner_up_hi", "tie", "tied_with", "equivalent", "worse", "scale", "reference"]
NORMALIZED_COLUMNS = ["env", "delay", "noise", "total_steps", "algo", "aux_delay", "score_mean",
                      "score_std", "iqm", "iqm_lo", "iqm_hi", "n_seeds", "ret_df", "ret_rand",
                      "reference", "seed_scores"]
REFERENCE_COLUMNS = ["env", "noise", "total_steps", "ret_rand", "ret_df", "reference", "detail"]


def _pick_best(
    key: tuple[object, ...],
    cands: list[dict[str, object]],
    scores_of: dict[tuple[object, ...], np.ndarray],
    ref: Reference | None,
    problems: list[str],
    by_seed: Mapping[tuple[object, ...], Mapping[int, float]],
    answer: Mapping[str, Any] | None,
    alpha: float,
) -> dict[str, object] | None:
    scored = [c for c in cands if int(c["n_seeds"]) > 0]  # type: ignore[call-overload]
    if not scored:
        problems.append(f"{group_label(key)}: no COMPLETE trial yet; left out of best_aux_delay")
        return None
    zero = next((c for c in scored if c["aux_delay"] == 0), None)
    if zero is None:
        problems.append(f"{group_label(key)}: no completed Δτ=0 run to compare against; "
                        "left out of best_aux_delay")
        return None
    # adrl.results' ranking rule: highest IQM, an exact tie to the smaller (cheaper) Δτ.
    by_aux = {int(c["aux_delay"]): c for c in scored}  # type: ignore[call-overload]
    order = rank_candidates({a: float(c["iqm"]) for a, c in by_aux.items()})  # type: ignore[arg-type]
    # One interval rule (adrl.compare): a race's own verdicts where the group raced (the
    # answer card shows the same), else one paired look at the budget over the seeds.
    if answer is not None and answer.get("best") in by_aux:
        order = [answer["best"], *[a for a in order if a != answer["best"]]]
        verdict = {int(k): v["verdict"] for k, v in answer.get("evidence", {}).items()
                   if k != "-" and int(k) in by_aux}
        if not verdict:  # an answer from before the evidence was kept: its plausible set
            verdict = {a: "not separable" if a in answer["plausible"] else "worse"
                       for a in by_aux}
    else:
        looks = plausible_set({a: by_seed[(*key, a)] for a in by_aux}, order[0], 0.0, alpha)
        verdict = {a: v.verdict for a, v in looks.items()}
    best = by_aux[order[0]]
    runner = by_aux[order[1]] if len(order) > 1 else None
    # Every candidate the data cannot tell apart from Δτ_best, not only the runner-up: a
    # Δτ_best tied with most of the grid is decided by the seeds, not by the task.
    tied_with = [a for a in sorted(by_aux)
                 if a != order[0] and verdict.get(a) in ("equivalent", "not separable")]
    tie = runner is not None and runner["aux_delay"] in tied_with
    s_best = scores_of[(*key, int(best["aux_delay"]))]  # type: ignore[call-overload]
    s_zero = scores_of[(*key, 0)]
    if best is zero:
        p_beats, relative = math.nan, 0.0
    else:
        p_beats = stats.probability_of_improvement(s_best, s_zero)
        relative = math.nan
    if ref is not None and best is not zero:
        relative = stats.relative_score(float(best["return_mean"]),  # type: ignore[arg-type]
                                        float(zero["return_mean"]),  # type: ignore[arg-type]
                                        ref.ret_rand)
    return {
        **dict(zip(GROUP, key, strict=True)),
        "aux_delay_best": best["aux_delay"],
        "score_mean": best["score_mean"], "score_std": best["score_std"],
        "iqm": best["iqm"], "iqm_lo": best["iqm_lo"], "iqm_hi": best["iqm_hi"],
        "relative_score": relative if ref is not None else math.nan,
        "p_beats_zero": p_beats,
        "n_seeds": best["n_seeds"],
        "runner_up": pd.NA if runner is None else runner["aux_delay"],
        "runner_up_lo": math.nan if runner is None else runner["iqm_lo"],
        "runner_up_hi": math.nan if runner is None else runner["iqm_hi"],
        "tie": bool(tie),
        "tied_with": " ".join(str(d) for d in tied_with),
        "equivalent": " ".join(str(a) for a in sorted(by_aux) if verdict.get(a) == "equivalent"),
        "worse": " ".join(str(a) for a in sorted(by_aux) if verdict.get(a) == "worse"),
        "scale": best["scale"], "reference": best["reference"],
    }


def _normalized_long(
    trials: pd.DataFrame,
    best: pd.DataFrame,
    scaled: Callable[[pd.DataFrame, Reference | None], np.ndarray],
    ref_for: Callable[[str, float, int, int], Reference | None],
    problems: list[str],
    *,
    seed: int = 0,
    n_boot: int = 2000,
    confidence: float = 0.95,
) -> pd.DataFrame:
    """One row per (task, budget, method): the method's normalized scores over its seeds (AD
    algorithms at their Δτ_best), with the IQM and its stratified-bootstrap interval, the
    same statistics Δτ_best is chosen by, so the wide table can say which methods the data
    separate (:func:`method_ranking`)."""
    refs_only = reference_algos()
    done = trials[(trials["trial_state"] == "COMPLETE") & ~trials["algo"].isin(refs_only)]
    best_aux = {group_key([r[k] for k in GROUP]): int(r["aux_delay_best"])
                for _, r in best.iterrows()}
    rows = []
    for raw_key, g in done.groupby(list(GROUP), sort=True):
        key = group_key(raw_key)
        ref = ref_for(key[0], key[2], key[4], key[1])
        if ref is None:
            continue
        aux: int | None = None
        if g["aux_delay"].notna().any():
            if key not in best_aux:
                continue  # its problem was reported by best_aux_delay
            aux = best_aux[key]
            g = g[g["aux_delay"] == aux]
        s = scaled(g, ref)
        mean, std = stats.mean_std(s)
        iqm = float(stats.interquartile_mean(s))
        lo, hi = stats.stratified_bootstrap_ci(
            [s], _key_seed(seed, (*key, "method")), n_boot=n_boot, confidence=confidence)
        rows.append({"env": key[0], "delay": key[1], "noise": key[2], "total_steps": key[4],
                     "algo": key[3], "aux_delay": aux, "score_mean": mean, "score_std": std,
                     "iqm": iqm, "iqm_lo": lo, "iqm_hi": hi,
                     "n_seeds": len(g), "ret_df": ref.ret_df, "ret_rand": ref.ret_rand,
                     "reference": ref.label,
                     "seed_scores": seed_scores_text(g["seed"].astype(int).tolist(), s.tolist())})
    out = pd.DataFrame(rows, columns=NORMALIZED_COLUMNS)
    if out.empty and len(done):
        problems.append("normalized_scores: no method has a reference (random and delay-free "
                        "runs at the same budget, or a shipped paper reference)")
    return out.astype({"aux_delay": "Int64"})


def group_record(best: Mapping[str, Any], candidates: pd.DataFrame,
                 confidence: float = 0.95) -> dict[str, Any]:
    """A ``best_aux_delay`` row as the facts of an answer (:func:`adrl.results.answer_text`):
    its verdicts (the one look at the budget, ε = 0, or the race's), each candidate paired on
    the completed seeds both have, and the IQMs of ``candidates`` (its ``per_aux_delay``
    rows). No seeds-needed estimate: the table does not keep the spreads."""
    def keys(col: str) -> set[str]:
        return set(str(best[col]).split())

    equivalent, tied, worse = keys("equivalent"), keys("tied_with"), keys("worse")
    b = str(best["aux_delay_best"])
    done = candidates[candidates["n_seeds"] > 0]
    n = {str(int(r["aux_delay"])): int(r["n_seeds"]) for _, r in done.iterrows()}
    evidence: dict[str, dict[str, Any]] = {}
    for k in n:
        verdict = ("best" if k == b else "equivalent" if k in equivalent
                   else "not separable" if k in tied else "worse" if k in worse else None)
        if verdict is not None:
            evidence[k] = {"verdict": verdict, "seeds": min(n[k], n.get(b, n[k]))}
    return {"best": int(best["aux_delay_best"]), "evidence": evidence, "epsilon": 0.0,
            "confidence": confidence,
            "scores": {str(int(r["aux_delay"])): float(r["iqm"]) for _, r in done.iterrows()},
            "seeds": {k: list(range(v)) for k, v in n.items()}}


def method_ranking(rows: pd.DataFrame, alpha: float = 0.05) -> tuple[str, list[str]]:
    """The best method of one task's rows of the long normalized table, and every method the
    data cannot separate from it.

    The rule of Δτ_best, applied to methods: the highest IQM of the seeds' normalized scores
    (an exact tie to the alphabetically first name, so the answer never depends on row
    order); tied are the methods the one interval rule (:func:`adrl.compare.plausible_set`:
    paired on the seeds both ran, Holm over the methods, at ``alpha``) does not show worse.

    Returns:
        (best method, tied methods in name order); ("", []) without a finite IQM.
    """
    finite = rows[np.isfinite(rows["iqm"].astype(float))]
    if finite.empty:
        return "", []
    ordered = finite.sort_values(["iqm", "algo"], ascending=[False, True], kind="stable")
    best = str(ordered.iloc[0]["algo"])
    scores = {str(r["algo"]): parse_seed_scores(str(r["seed_scores"]))
              for _, r in finite.iterrows()}
    verdicts = plausible_set(scores, best, 0.0, alpha)
    return best, sorted(m for m, v in verdicts.items() if v.verdict != "worse")


def seed_scores_text(seeds: Sequence[int], scores: Sequence[float]) -> str:
    """A method's per-seed scores as ``seed:score`` pairs (the long table's ``seed_scores``;
    exact floats, so the paired comparison reads back what was computed)."""
    return " ".join(f"{int(s)}:{float(v)!r}" for s, v in sorted(zip(seeds, scores,
                                                                   strict=True)))


def parse_seed_scores(text: str) -> dict[int, float]:
    """The inverse of :func:`seed_scores_text`: ``{seed: score}``."""
    return {int(k): float(v) for k, v in (p.split(":") for p in text.split())}
