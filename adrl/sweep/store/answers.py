"""A finished race's derived files: its ``race.json`` answer and its Optuna study.

Both are mirrors of the results table (a race is a pure function of the table), written when a
group's race ends and rewritten on resume whenever they no longer mirror it
(:func:`adrl.sweep.run.runner.repair_finished`); ``adrl sweep --check`` compares them the same way.
The Optuna journal's own repair (a record cut by a kill) lives here too.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from adrl.results import answer_label, race_path
from adrl.sweep.spec import Group, ResolvedSweep, SweepSpec
from adrl.sweep.store import layout

__all__ = [
    "group_answer",
    "journal_torn",
    "race_answer",
    "race_study_mirrors",
    "race_trials",
    "read_answers",
    "repair_journal",
    "same_answer",
    "study_attrs",
    "write_answer",
    "write_race_study",
]


def race_answer(group: Group, res: Any, settings: Any) -> dict[str, Any]:
    """The JSON-able answer of a finished race (what ``race.json`` holds per group)."""
    from adrl.results import answer_text
    from adrl.sweep.decide.answer import answer_record

    label = answer_label(group.env, group.delay, group.noise, group.algo)
    record = {"env": group.env, "delay": group.delay, "noise": group.noise, "algo": group.algo,
              **answer_record(res, settings)}
    if group.suggested_from:  # aux_delays: suggest — the card says where the set came from
        record["suggested_from"] = list(group.suggested_from)
    return {**record, "line": answer_text(label, record)}


def design_id(spec: SweepSpec, group: Group) -> str:
    """A short name of the design a group's answer comes from (its Δτ candidates, seeds and
    race settings: the spec's identity; the trial layer is the directory's, fixed)."""
    text = json.dumps([spec.identity(), group.key], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


HISTORY_KEYS = ("design", "line", "best", "plausible", "decisive", "seeds", "spend",
                "confidence", "epsilon")


def same_answer(stored: Mapping[str, Any] | None, want: Mapping[str, Any] | None) -> bool:
    """Whether a stored answer is ``want`` (the designs before it, ``history``, aside)."""
    if stored is None or want is None:
        return stored is want
    return {k: v for k, v in stored.items() if k != "history"} == dict(want)


def group_answer(resolved: ResolvedSweep, group: Group, res: Any, curves: Any
                 ) -> dict[str, Any] | None:
    """A finished group's whole answer: the race's, plus its confirmation on fresh seeds when
    the spec asks for one (``confirm``); None while confirmation rows are still missing."""
    from adrl.sweep.decide.confirm import confirm_summary, confirm_work

    settings = resolved[group.key].race
    assert settings is not None  # an answer is a race's
    answer = race_answer(group, res, settings)
    answer["design"] = design_id(resolved.spec, group)
    fresh = resolved.confirm_seeds
    if not fresh:
        return answer
    steps = resolved.steps
    if confirm_work(res, fresh, settings.seeds_min, steps, curves):
        return None
    answer["confirm"] = confirm_summary(res, settings, fresh, steps, curves,
                                        answer.get("evidence", {}))
    return answer


def read_answers(sweep_dir: Path) -> dict[str, dict[str, Any]]:
    path = race_path(sweep_dir)
    return json.loads(path.read_text()) if path.exists() else {}


def write_answer(sweep_dir: Path, key: str, answer: dict[str, Any],
                 base: dict[str, dict[str, Any]] | None = None) -> None:
    """Merge one group's answer into ``race.json`` (atomically); ``base``: the answers to
    merge into instead of the file's (when the file is damaged)."""
    answers = dict(base) if base is not None else read_answers(sweep_dir)
    old = answers.get(key)
    history = list(old.get("history", [])) if old else []
    if old and old.get("design") != answer.get("design"):
        # Another design's answer (the sweep was extended): kept, oldest first.
        history.append({k: old[k] for k in HISTORY_KEYS if k in old})
    answers[key] = {**answer, "history": history} if history else answer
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


def write_race_study(sweep_dir: Path, group: Group, table: pd.DataFrame, res: Any,
                     resolved: ResolvedSweep) -> None:
    """Mirror the finished race into the group's Optuna study (public API only).

    One Optuna trial per (candidate, seed block): its intermediate values are the block's
    seed means per step; COMPLETE when the block ran the whole budget, PRUNED when the race
    stopped it earlier, FAIL for a failed candidate. Written once, from the table, when the
    race ends (a re-run rewrites it), so the study never disagrees with the table.
    """
    import optuna
    from optuna.distributions import BaseDistribution, CategoricalDistribution
    from optuna.trial import TrialState, create_trial

    storage = layout.open_storage(sweep_dir)
    with contextlib.suppress(KeyError):
        optuna.delete_study(study_name=group.key, storage=storage)
    study = optuna.create_study(study_name=group.key, storage=storage, direction="maximize")
    for k, v in study_attrs(resolved.spec, group).items():
        study.set_user_attr(k, v)
    dist: dict[str, BaseDistribution] = {
        "aux_delay": CategoricalDistribution(list(group.aux_delays))}
    for t in race_trials(group, table, res, resolved):
        state = {"COMPLETE": TrialState.COMPLETE, "PRUNED": TrialState.PRUNED,
                 "FAIL": TrialState.FAIL}[t["state"]]
        study.add_trial(create_trial(
            params={"aux_delay": t["aux"]}, distributions=dist, value=t["value"], state=state,
            intermediate_values=t["intermediate"],
            user_attrs=t["attrs"]))


def race_trials(group: Group, table: pd.DataFrame, res: Any,
                resolved: ResolvedSweep) -> list[dict[str, Any]]:
    """The Optuna trials mirroring a finished race: one per (candidate, seed block) with
    rows; COMPLETE when the block ran the whole budget, PRUNED when the race stopped it
    earlier, FAIL for a failed candidate."""
    rows = table[(table["env"] == group.env) & (table["delay"] == group.delay)
                 & (table["noise"] == group.noise) & (table["algo"] == group.algo)]
    total = int(rows["total_steps"].max()) if not rows.empty else 0
    out = []
    for aux in group.aux_delays:
        tid = layout.candidate_id(aux)
        for b, block in enumerate(resolved[group.key].blocks):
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
                       resolved: ResolvedSweep) -> bool:
    """Whether a finished race's Optuna study holds exactly the trials the table implies."""
    import optuna

    try:
        study = optuna.load_study(study_name=group.key, storage=layout.open_storage(sweep_dir))
    except KeyError:
        return False

    def key(aux: Any, state: str, value: Any, attrs: dict[str, Any],
            inter: dict[int, float]) -> str:
        return json.dumps([aux, state, value, attrs, sorted(inter.items())], sort_keys=True,
                          default=str)

    want = sorted(key(t["aux"], t["state"], t["value"], t["attrs"], t["intermediate"])
                  for t in race_trials(group, table, res, resolved))
    have = sorted(key(t.params.get("aux_delay"), t.state.name, t.value, dict(t.user_attrs),
                      {int(k): float(v) for k, v in t.intermediate_values.items()})
                  for t in study.get_trials(deepcopy=False))
    return want == have


def journal_torn(sweep_dir: Path) -> bool:
    """Whether the Optuna journal ends in an incomplete or unreadable record."""
    path = layout.journal_path(sweep_dir)
    if not path.exists() or path.stat().st_size == 0:
        return False
    return journal_prefix(path.read_bytes()) < path.stat().st_size


def journal_prefix(data: bytes) -> int:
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

    path = layout.journal_path(sweep_dir)
    data = path.read_bytes()
    end = journal_prefix(data)
    shutil.copyfile(path, path.with_name(path.name + ".damaged"))
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_bytes(data[:end])
    os.replace(tmp, path)
    return data[:end].count(b"\n")
