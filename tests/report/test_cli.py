"""``adrl report`` / ``adrl dashboard`` as the user runs them: exit codes, verdict lines, files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
from report_synth import golden_table, ramp, trial_rows

from adrl.cli import main

FAST = ["--n-boot", "200", "--no-plots"]


def test_report_prints_one_verdict_per_group_and_writes_the_report(
        make_sweep: Callable[..., Path], capsys) -> None:
    sweep = make_sweep(golden_table())
    assert main(["report", str(sweep), *FAST]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    # Δ=4: Δτ=1 clearly best; Δτ=2's fifth seed was pruned, but Δτ=2 has completed seeds too.
    assert ("toy-stochastic Δ=4 p=0.1 ad-ql: Use Δτ = 1. Δτ = 0, 2 are worse. Tested at 95 % "
            "confidence.") in lines
    (d8,) = [ln for ln in lines if ln.startswith("toy-stochastic Δ=8")]
    # Δτ = 0 is not shown worse on its paired seeds: no Δτ is shown better, and no winner.
    assert "No Δτ is shown better on 4 seeds yet; Δτ = 3 scored highest." in d8
    assert "Use" not in d8
    assert lines[-1].startswith(f"report written to {sweep / 'report'} (3 groups with a Δτ_best, "
                                "0 figures, 2 problems)")
    # The Δ=6 group has no Δτ=0 run: a warning on stderr, and no verdict line.
    assert ("adrl report: warning: toy-stochastic Δ=6 p=0.1 ad-ql (T=4000): no completed Δτ=0 "
            "run to compare against") in err
    assert not any(ln.startswith("toy-stochastic Δ=6") for ln in lines)
    assert (sweep / "report" / "index.html").is_file()
    assert (sweep / "report" / "tables" / "best_aux_delay.csv").is_file()


def test_a_candidate_with_only_pruned_seeds_is_named_next_to_the_verdict(
        make_sweep: Callable[..., Path], capsys) -> None:
    rows = []
    for s in range(3):
        rows += trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 0, s, ramp(2.0))
        rows += trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 3, s, ramp(4.0))
        rows += trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 4, s, [0.1, 0.1], state="PRUNED")
    assert main(["report", str(make_sweep(pd.DataFrame(rows))), *FAST]) == 0
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("toy-")]
    assert line == ("toy-tradeoff Δ=5 ad-ql: Use Δτ = 3. Δτ = 0 is worse. Tested at 95 % "
                    "confidence. Pruned early (partial curves only): Δτ = 4.")


def test_bad_input_exits_2_with_the_reason(tmp_path: Path, make_sweep, capsys) -> None:
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err.startswith("adrl: error: ")
    assert main(["report"]) == 2
    assert "give SWEEP_DIR" in capsys.readouterr().err
    sweep = make_sweep(golden_table())
    assert main(["report", str(sweep), "--compare", str(sweep), str(sweep)]) == 2
    assert "not both" in capsys.readouterr().err
    assert not (sweep / "report").exists()


def test_compare_prints_the_table_and_writes_out(make_sweep, tmp_path: Path, capsys) -> None:
    old = make_sweep(golden_table(), "old")
    new = make_sweep(golden_table(), "new")
    out_file = tmp_path / "cmp" / "compare.md"
    assert main(["report", "--compare", str(old), str(new), "--n-boot", "200",
                 "--out", str(out_file)]) == 0
    printed = capsys.readouterr().out
    assert printed == out_file.read_text()
    assert printed.startswith("|") and "same" in printed


def test_dashboard_without_a_journal_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["dashboard", str(tmp_path)]) == 2
    assert "adrl: error:" in capsys.readouterr().err
