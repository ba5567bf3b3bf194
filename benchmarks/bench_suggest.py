"""``adrl suggest`` judged on the atlas: leave-one-cell-out hits, agreement and compute saved.

For each finished atlas cell that learns (benchmarks/atlas.py: ``atlas.finished``,
``Row.learns``; a cell whose directory is not finished under the current code, e.g. one being
re-run now, or one that barely learns at its budget, is skipped and listed):

1. *Library without it*: the published rows and every other finished atlas cell, read from
   their sweep directories (:func:`adrl.suggest.sweep_cells`, not the shipped CSV), less any
   cell of the held-out task (env, env arguments, Δ, p, algo: another budget of it would give
   the answer away). :func:`adrl.suggest.suggest` on the held-out task; None is "no usable
   library".
2. *Hits*: does a predicted set hold a member of (a) the held-out race's plausible set
   (race.json), (b) the exact solver's optimum over the cell's candidates
   (:func:`atlas.exact_answer`, toys only)? For every predictor of
   :func:`adrl.suggest.predictions`: the rule's candidate set, its size-matched baseline (the
   smallest Δτ, as many), the rule's one Δτ and the three baselines.
3. *Replay*: the cell's spec rebuilt from its sweep.json identity
   (:func:`adrl.sweep.check.spec_from_identity`), its group's candidates restricted to
   {0} ∪ (suggested set ∩ the cell's candidates) (:func:`restrict`), and
   :func:`adrl.sweep.decide.race.run_race` run with the cell's own race settings (ε resolved,
   :func:`adrl.sweep.spec.resolve_sweep`) on the stored returns of those candidates (race rows
   only: COMPLETE / PRUNED; the fresh-seed confirmation rows, CONFIRM, are left out). Finished:
   its Δτ_best, whether it equals the full race's, whether the full race's best is in its
   plausible set, its env steps against the full race's (race.json ``env_steps``, summed) and
   *compute saved* = 1 − replay / full. Not finished: the restricted race would take a path
   the full race did not train ("needs training"), with its pending segments' seed-steps;
   nothing is trained.

Pure and deterministic: reads stored files only, no Ray, no training.

    python benchmarks/bench_suggest.py [--json PATH] [--root DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
# benchmarks/ is not a package: its sibling script atlas.py is imported by path.
import atlas
from adrl.errors import ConfigError
from adrl.results import ResultsError, read_table
from adrl.suggest import PREDICTORS, Cell, Task, predictions, published_cells, suggest, sweep_cells

RACE_STATES = ("COMPLETE", "PRUNED")
SAME_SIZE = "lowest Δτ, same size"  # adrl.suggest.predictions' size-matched baseline


# ---------------------------------------------------------------------------- pure pieces
def library_without(held: Cell, others: Iterable[Cell], published: Iterable[Cell] = ()
                    ) -> list[Cell]:
    """The library a held-out cell is predicted from: the published rows and the other cells,
    less every cell of the held-out task."""
    return [c for c in (*published, *others) if c.task != held.task]


def task_of(cell: Cell) -> Task:
    return Task(cell.env, cell.delay, cell.noise, cell.algo, cell.env_kwargs)


def hit(pred: Iterable[int], target: Iterable[int] | None) -> bool | None:
    """Does ``pred`` hold a member of ``target`` (None: no target)?"""
    return None if target is None else bool(set(pred) & set(target))


def restrict(suggested: Iterable[int], candidates: Iterable[Any]) -> tuple[int, ...]:
    """The race's candidates for a replay: {0} ∪ (suggested ∩ the cell's candidates), ascending
    (Δτ = 0 is the race's reference and always races)."""
    cands = {c for c in candidates if c is not None}
    return tuple(sorted({0} | (set(suggested) & cands)))


def table_curves(table: Any, env: str, delay: int, noise: float, algo: str
                 ) -> dict[int, dict[int, dict[int, float]]]:
    """The group's race returns (Δτ → seed → step → return_mean) from a results table: rows
    of trial_state COMPLETE or PRUNED only (no confirmation rows), the last copy of a row
    winning."""
    t = table[(table["env"].astype(str) == env) & (table["delay"].astype(int) == int(delay))
              & ((table["noise"].astype(float) - float(noise)).abs() < 1e-12)
              & (table["algo"].astype(str) == algo)
              & table["trial_state"].astype(str).isin(RACE_STATES)]
    out: dict[int, dict[int, dict[int, float]]] = {}
    for aux, seed, step, ret in t[["aux_delay", "seed", "step", "return_mean"]] \
            .itertuples(index=False):
        if aux is None or (isinstance(aux, float) and math.isnan(aux)):
            continue  # a baseline row (no Δτ): not a candidate of the race
        out.setdefault(int(aux), {}).setdefault(int(seed), {})[int(step)] = float(ret)
    return out


def replay(settings: Any, candidates: Sequence[int], seeds: Sequence[int],
           eval_steps: Sequence[int], curves: Mapping[int, Any],
           failed: Iterable[Any] = ()) -> dict[str, Any]:
    """The race on ``candidates`` only, from the stored ``curves`` (pure): finished → its best,
    plausible set and env steps; else the pending segments and their seed-steps."""
    from adrl.sweep.decide.race import run_race

    cands = list(candidates)
    sub = {c: curves[c] for c in cands if c in curves}
    res = run_race(settings, cands, list(seeds), list(eval_steps), sub,
                   frozenset(f for f in failed if f in cands))
    if not res.finished:
        pending = [{"aux": p.aux, "block": p.block, "seeds": list(p.seeds), "start": p.start,
                    "stop": p.stop} for p in res.pending]
        return {"finished": False, "pending": pending,
                "pending_seed_steps": sum(len(p.seeds) * (p.stop - p.start)
                                          for p in res.pending)}
    return {"finished": True, "best": res.best, "plausible": list(res.plausible),
            "decisive": res.decisive, "env_steps": int(sum(res.env_steps.values()))}


def compare_replay(rep: Mapping[str, Any], full_best: int, full_steps: int) -> dict[str, Any]:
    """A finished replay beside the full race: agreement and compute saved."""
    return {"agrees": rep["best"] == full_best,
            "full_best_plausible": full_best in rep["plausible"],
            "compute_saved": 1.0 - rep["env_steps"] / full_steps if full_steps else None}


# ---------------------------------------------------------------------------- one cell
def _measured(cell: atlas.Cell, root: Path) -> Cell:
    """The atlas cell's own group as an ``adrl.suggest`` cell (from its race.json)."""
    found = [sc for sc in sweep_cells(cell.directory(root))
             if (sc.env, sc.delay, sc.noise, sc.algo) == (cell.env, cell.delay, cell.noise,
                                                          cell.algo)]
    if len(found) != 1:
        raise ConfigError(f"{cell.name}: {len(found)} race.json entries for {cell.group}")
    return found[0]


def evaluate(cell: atlas.Cell, held: Cell, library: Sequence[Cell], root: Path
             ) -> dict[str, Any]:
    """One held-out cell's record (JSON-ready)."""
    from adrl.sweep.check import spec_from_identity
    from adrl.sweep.spec import resolve_sweep
    from adrl.sweep.store import layout

    d = cell.directory(root)
    meta = json.loads((d / "sweep.json").read_text())
    spec = spec_from_identity(str(meta.get("name") or cell.name), meta["identity"])
    resolved = resolve_sweep(spec)
    (group,) = [g for g in spec.groups if g.key == cell.group]
    settings = resolved[group.key].race
    grid = [c for c in group.aux_delays if c is not None]
    answer = json.loads((d / "race.json").read_text())[group.key]
    full_best = int(answer["best"])
    full_steps = int(sum(int(v) for v in answer.get("env_steps", {}).values()))
    exact = atlas.exact_answer(cell.env, cell.delay, cell.noise, grid)
    exact_set = None if exact is None else sorted(exact[0])
    rec: dict[str, Any] = {
        "cell": cell.name, "env": cell.env, "delay": cell.delay, "noise": cell.noise,
        "algo": cell.algo, "candidates": grid, "race_best": full_best,
        "race_plausible": list(held.plausible), "narrowed": held.narrowed, "exact": exact_set,
        "full_env_steps": full_steps, "library_size": len(library),
    }
    preds = predictions(task_of(held), library)
    if preds is None:
        rec.update(status="no usable library", suggested=None, candidate_set=None, hits={},
                   replay=None)
        return rec
    s = suggest(task_of(held), library)
    assert s is not None
    rec["suggested"] = s.aux_delay
    rec["candidate_set"] = list(s.candidates)
    rec["outside_grid"] = sorted(set(s.candidates) - set(grid))
    rec["pool"] = s.pool
    rec["learned_from"] = sorted(f"{c.env} Δ={c.delay} p={c.noise:g} {c.algo} ({c.source})"
                                 for c in s.cells)
    rec["hits"] = {k: {"race": hit(v, held.plausible), "exact": hit(v, exact_set),
                       "set": sorted(v)} for k, v in preds.items()}
    cands = restrict(s.candidates, grid)
    if settings is None:
        rec.update(status="no race", replay=None, replay_candidates=list(cands))
        return rec
    failed = layout.read_failed(layout.race_root(d) / group.key)
    curves = table_curves(read_table(d), cell.env, cell.delay, cell.noise, cell.algo)
    rep = replay(settings, cands, spec.seeds, resolved.steps, curves, failed)
    rec["replay_candidates"] = list(cands)
    rec["replay"] = rep
    # The size-matched baseline raced the same way: what the library's choice of members buys.
    same = restrict(sorted(preds[SAME_SIZE]), grid)
    brep = replay(settings, same, spec.seeds, resolved.steps, curves, failed)
    rec["baseline_replay"] = {"candidates": list(same), **brep, **(
        compare_replay(brep, full_best, full_steps) if brep["finished"] else {})}
    if rep["finished"]:
        rec.update(status="replayed", **compare_replay(rep, full_best, full_steps))
    else:
        rec["status"] = "needs training"
    return rec


def run(cells: Sequence[atlas.Cell] | None = None, root: Path = atlas.SWEEPS
        ) -> tuple[list[dict[str, Any]], list[tuple[str, str]]]:
    """(per-cell records of the finished cells, [(cell, why skipped)])."""
    if cells is None:
        cells, _ = atlas.load_cells()
    skipped: list[tuple[str, str]] = []
    measured: dict[str, Cell] = {}
    for c in cells:
        if not atlas.finished(c, root):
            skipped.append((c.name, "not finished (no answer yet, or being re-run)"))
            continue
        row = atlas.measured_row(c, root)
        if row is not None and not row.learns:  # as the shipped library leaves it out
            skipped.append((c.name, f"barely learns (below {atlas.LEARNS:g} normalized)"))
            continue
        try:
            measured[c.name] = _measured(c, root)
        except (ConfigError, OSError, ValueError) as err:
            skipped.append((c.name, f"unreadable ({err})"))
    published = published_cells()
    records = []
    for c in cells:
        if c.name not in measured:
            continue
        held = measured[c.name]
        library = library_without(held, [m for n, m in measured.items() if n != c.name],
                                  published)
        try:
            records.append(evaluate(c, held, library, root))
        except (ConfigError, ResultsError, OSError, ValueError, KeyError) as err:
            skipped.append((c.name, f"unreadable ({type(err).__name__}: {err})"))
    return records, skipped


# ---------------------------------------------------------------------------- the report
def _set(xs: Iterable[Any] | None) -> str:
    return "—" if xs is None else "{" + ", ".join(map(str, xs)) + "}"


def _yn(x: bool | None) -> str:
    return "—" if x is None else ("yes" if x else "no")


def summary(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Hit counts per predictor (race and exact targets), agreement, mean compute saved."""
    predicted = [r for r in records if r.get("hits")]
    hits = {}
    for k in PREDICTORS:
        race = [r["hits"][k]["race"] for r in predicted if k in r["hits"]]
        exact = [r["hits"][k]["exact"] for r in predicted
                 if k in r["hits"] and r["hits"][k]["exact"] is not None]
        # A cell whose race kept every candidate plausible is hit by any set: counted apart.
        narrow = [r["hits"][k]["race"] for r in predicted if k in r["hits"] and r["narrowed"]]
        hits[k] = {"race": [sum(race), len(race)], "exact": [sum(exact), len(exact)],
                   "narrowed": [sum(narrow), len(narrow)]}
    replayed = [r for r in records if r["status"] == "replayed"]
    saved = [r["compute_saved"] for r in replayed if r["compute_saved"] is not None]
    base = [r["baseline_replay"] for r in records if (r.get("baseline_replay") or {}).get(
        "finished")]
    base_saved = [b["compute_saved"] for b in base if b["compute_saved"] is not None]
    return {"cells": len(records), "predicted": len(predicted),
            "no_library": sum(r["status"] == "no usable library" for r in records),
            "hits": hits, "replayed": len(replayed),
            "agree": sum(r["agrees"] for r in replayed),
            "full_best_plausible": sum(r["full_best_plausible"] for r in replayed),
            "mean_compute_saved": sum(saved) / len(saved) if saved else None,
            "needs_training": sum(r["status"] == "needs training" for r in records),
            "baseline": {"replayed": len(base), "agree": sum(b["agrees"] for b in base),
                         "mean_compute_saved": (sum(base_saved) / len(base_saved)
                                                if base_saved else None),
                         "needs_training": sum(
                             (r.get("baseline_replay") or {}).get("finished") is False
                             for r in records)}}


def render(records: Sequence[Mapping[str, Any]], skipped: Sequence[tuple[str, str]]) -> str:
    out = ["# adrl suggest, leave-one-cell-out on the atlas", "",
           "| cell | grid | race plausible | exact | suggested Δτ | candidate set | set hit "
           "(race/exact) | Δτ hit (race/exact) | baselines hit race: same size / 0 / mid / "
           "nearest | "
           "replay on | replay best | = race best | race best plausible | env steps "
           "replay / full | compute saved |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        head = (f"| `{r['cell']}` | {_set(r['candidates'])} | {_set(r['race_plausible'])} | "
                f"{_set(r['exact'])} | ")
        if r["status"] == "no usable library":
            out.append(head + "no usable library | — | — | — | — | — | — | — | — | — | — |")
            continue
        h = r["hits"]
        base = " / ".join(_yn(h[k]["race"]) if k in h else "—"
                          for k in (SAME_SIZE, "always 0", "middle of range", "nearest cell"))
        row = (head + f"{r['suggested']} | {_set(r['candidate_set'])} | "
               f"{_yn(h['rule: candidate set']['race'])}/{_yn(h['rule: candidate set']['exact'])}"
               f" | {_yn(h['rule: suggested Δτ']['race'])}/{_yn(h['rule: suggested Δτ']['exact'])}"
               f" | {base} | {_set(r.get('replay_candidates'))} | ")
        rep = r.get("replay")
        if r["status"] == "replayed":
            cs = r["compute_saved"]
            row += (f"{rep['best']} | {_yn(r['agrees'])} | {_yn(r['full_best_plausible'])} | "
                    f"{rep['env_steps']:,} / {r['full_env_steps']:,} | "
                    + ("—" if cs is None else f"{cs:.0%}") + " |")
        elif r["status"] == "needs training":
            row += (f"needs training ({rep['pending_seed_steps']:,} seed-steps pending) | — | — "
                    f"| — / {r['full_env_steps']:,} | — |")
        else:
            row += f"{r['status']} | — | — | — | — |"
        out.append(row)
    if not records:
        out.append("| no finished cell | | | | | | | | | | | | | | |")
    s = summary(records)
    out += ["", f"Summary: {s['cells']} finished cells, {s['predicted']} predicted, "
            f"{s['no_library']} with no usable library."]
    for k in PREDICTORS:
        race, exact = s["hits"][k]["race"], s["hits"][k]["exact"]
        narrow = s["hits"][k]["narrowed"]
        out.append(f"- {k}: hits the race's plausible set {race[0]}/{race[1]} "
                   f"({narrow[0]}/{narrow[1]} where the race narrowed the grid), the exact "
                   f"optimum {exact[0]}/{exact[1]}")
    ms = s["mean_compute_saved"]
    out.append(f"- replay: {s['replayed']} replayable, Δτ_best agrees in {s['agree']}/"
               f"{s['replayed']}, the race's best plausible in {s['full_best_plausible']}/"
               f"{s['replayed']}; mean compute saved "
               + ("—" if ms is None else f"{ms:.1%}")
               + f"; {s['needs_training']} need training (not trained)")
    b = s["baseline"]
    out.append(f"- replay of {SAME_SIZE}: {b['replayed']} replayable, Δτ_best agrees in "
               f"{b['agree']}/{b['replayed']}; mean compute saved "
               + ("—" if b["mean_compute_saved"] is None else f"{b['mean_compute_saved']:.1%}")
               + f"; {b['needs_training']} need training (not trained)")
    if skipped:
        out.append("- skipped: " + "; ".join(f"`{n}` ({why})" for n, why in skipped))
    return "\n".join(out) + "\n"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/bench_suggest.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", metavar="PATH", help="write the per-cell records here "
                        "('-': stdout, after the table)")
    parser.add_argument("--root", type=Path, default=atlas.SWEEPS,
                        help="the atlas's sweeps directory (default atlas/sweeps)")
    args = parser.parse_args(argv)
    records, skipped = run(root=args.root)
    print(render(records, skipped), end="")
    if args.json:
        text = json.dumps({"records": records, "skipped": skipped,
                           "summary": summary(records)}, indent=2, sort_keys=True)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
