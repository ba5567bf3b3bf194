"""A report built from a real (tiny) sweep: adrl sweep on the toy spec, then the report.

It spans both wings (a Ray sweep writes the results table, the report reads it back and must
agree with it), so it sits at the top of the test tree, beside the CLI that chains them, rather
than under tests/report/ or tests/sweep/: each wing's tests exercise only that wing, as each
wing imports only itself and the floors below.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from adrl.report import build_report


def test_report_from_a_real_smoke_sweep(tmp_path: Path) -> None:
    sweep = tmp_path / "toy-smoke"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [str(Path(sys.executable).with_name("adrl")), "sweep",
           "--spec", "toy", "--profile", "smoke",
           "--aux-delays", "0,3", "--seeds", "2", "--workers", "2", "--no-probe",
           "--no-report", "--out", str(sweep)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=400, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    report = build_report(sweep, n_boot=300)
    best = report.tables["best_aux_delay"].csv
    assert len(best) == 1 and int(best.loc[0, "aux_delay_best"]) in (0, 3)
    assert int(best.loc[0, "n_seeds"]) == 2
    per = report.tables["per_aux_delay"].csv
    assert sorted(per["aux_delay"]) == [0, 3]
    table = pd.read_parquet(sweep / "results.parquet")
    # The table's own final returns, averaged by hand and normalized by the exact solver's
    # references (random 45, optimal Δ=5-delayed 80.32: docs/tabular.md), match the report's;
    # a candidate the sweep's pruner stopped is counted as pruned (at its last step), unscored.
    last = table.sort_values("step").groupby("trial_id").tail(1)
    by_aux = last.groupby("aux_delay")["return_mean"].mean()
    for _, r in per.iterrows():
        states = set(last.loc[last["aux_delay"] == r["aux_delay"], "trial_state"])
        if states == {"PRUNED"}:
            assert r["aux_delay"] != 0  # the reference is never pruned
            assert r["n_pruned"] == 2 and pd.isna(r["score_mean"])
            steps = sorted(last.loc[last["aux_delay"] == r["aux_delay"], "step"].astype(int))
            assert r["pruned_at"] == " ".join(map(str, steps))
        else:
            assert states == {"COMPLETE"}
            want = (by_aux[r["aux_delay"]] - 45.0) / (80.32 - 45.0)
            assert r["scale"] == "normalized" and r["score_mean"] == pytest.approx(want, abs=1e-6)
    assert report.html is not None and "toy" in report.html.read_text()
    # curves, sample efficiency, training diagnostics; one Δ and one row: no Δτ_best-vs-Δ
    # plot and no heat map (they would say nothing)
    assert len(report.plots) == 3
    assert not any(p.name.startswith(("best_aux_delay_vs", "heatmap")) for p in report.plots)
    assert any(p.name.startswith("diagnostics_") for p in report.plots)
