"""The diff of two sweeps (``adrl report --compare OLD NEW``): which Δτ_best changed between
them, and whether the change is beyond the intervals. (Candidates within one sweep are compared
on paired seeds by :mod:`adrl.compare`; this module only reads two finished analyses.)

A change counts as *beyond the intervals* when, in the NEW sweep, the interval of the new Δτ_best
and the interval of the old Δτ_best do not overlap: the new evidence separates the two choices.
Otherwise the change is within noise (the two are tied in the new sweep).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from adrl.report import stats
from adrl.report.build import analyze_sweep
from adrl.report.load import GROUP
from adrl.report.tables import DASH, Rendered, fmt_ci

COMPARE_COLUMNS = [*GROUP, "old_best", "new_best", "changed", "beyond_intervals", "verdict",
                   "old_iqm", "old_lo", "old_hi", "new_iqm", "new_lo", "new_hi",
                   "new_iqm_of_old_best", "new_lo_of_old_best", "new_hi_of_old_best"]


def compare_sweeps(old: str | Path, new: str | Path, *, selection: str = "final", seed: int = 0,
                   n_boot: int = 2000, confidence: float = 0.95) -> tuple[Rendered, list[str]]:
    """Compare the best_aux_delay tables of two sweeps group by group.

    Returns:
        (the rendered comparison, problems of both sweeps prefixed OLD:/NEW:).

    Raises:
        ReportError: either directory is not a readable sweep.
    """
    kw = {"selection": selection, "seed": seed, "n_boot": n_boot, "confidence": confidence}
    _, a_old, _ = analyze_sweep(old, **kw)  # type: ignore[arg-type]
    _, a_new, _ = analyze_sweep(new, **kw)  # type: ignore[arg-type]
    ob = {tuple(r[k] for k in GROUP): r for _, r in a_old.best_aux_delay.iterrows()}
    nb = {tuple(r[k] for k in GROUP): r for _, r in a_new.best_aux_delay.iterrows()}
    per_new = {(*(r[k] for k in GROUP), int(r["aux_delay"])): r
               for _, r in a_new.per_aux_delay.iterrows()}
    rows = []
    for key in sorted(set(ob) | set(nb), key=repr):
        o, n = ob.get(key), nb.get(key)
        row: dict[str, object] = dict(zip(GROUP, key, strict=True))
        row.update(old_best=pd.NA if o is None else int(o["aux_delay_best"]),
                   new_best=pd.NA if n is None else int(n["aux_delay_best"]))
        for tag, r in (("old", o), ("new", n)):
            row[f"{tag}_iqm"] = float("nan") if r is None else r["iqm"]
            row[f"{tag}_lo"] = float("nan") if r is None else r["iqm_lo"]
            row[f"{tag}_hi"] = float("nan") if r is None else r["iqm_hi"]
        row.update(new_iqm_of_old_best=float("nan"), new_lo_of_old_best=float("nan"),
                   new_hi_of_old_best=float("nan"), changed=pd.NA, beyond_intervals=pd.NA)
        if o is None or n is None:
            row["verdict"] = "only in new" if o is None else "only in old"
        elif int(o["aux_delay_best"]) == int(n["aux_delay_best"]):
            row.update(changed=False, beyond_intervals=False, verdict="same")
        else:
            row["changed"] = True
            c = per_new.get((*key, int(o["aux_delay_best"])))
            if c is None or int(c["n_seeds"]) == 0:
                row["verdict"] = "changed; old Δτ_best has no completed run in new"
            else:
                row.update(new_iqm_of_old_best=c["iqm"], new_lo_of_old_best=c["iqm_lo"],
                           new_hi_of_old_best=c["iqm_hi"])
                apart = not stats.intervals_overlap((n["iqm_lo"], n["iqm_hi"]),
                                                    (c["iqm_lo"], c["iqm_hi"]))
                row["beyond_intervals"] = apart
                row["verdict"] = ("changed, beyond the intervals" if apart
                                  else "changed, within the intervals (tie)")
        rows.append(row)
    df = pd.DataFrame(rows, columns=COMPARE_COLUMNS)
    headers = ["env", "Δ", "p", "algo", "budget", "old Δτ_best", "new Δτ_best", "verdict",
               "old IQM [CI]", "new IQM [CI]", "new IQM of old Δτ_best [CI]"]
    tex = ["env", r"$\Delta$", "$p$", "algo", "budget", r"old $\Delta^\tau_{best}$",
           r"new $\Delta^\tau_{best}$", "verdict", "old IQM", "new IQM", "new IQM (old best)"]

    def show(v: object) -> str:
        return DASH if v is pd.NA else str(v)

    cells = [[str(r["env"]), str(r["delay"]), f"{r['noise']:g}", str(r["algo"]),
              str(r["total_steps"]), show(r["old_best"]), show(r["new_best"]), str(r["verdict"]),
              fmt_ci(r["old_iqm"], r["old_lo"], r["old_hi"]),
              fmt_ci(r["new_iqm"], r["new_lo"], r["new_hi"]),
              fmt_ci(r["new_iqm_of_old_best"], r["new_lo_of_old_best"], r["new_hi_of_old_best"])]
             for _, r in df.iterrows()]
    problems = [f"OLD: {p}" for p in a_old.problems] + [f"NEW: {p}" for p in a_new.problems]
    return Rendered("compare", headers, tex, cells, df), problems
