"""adrl.report.diff (adrl report --compare): which Δτ_best changed, and whether beyond the
intervals."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd
import pytest
from report_synth import ramp, trial_rows

from adrl.cli import main
from adrl.report import compare_sweeps


def _sweep(finals: dict[int, Sequence[float]], delay: int = 4) -> pd.DataFrame:
    rows = []
    for aux, fs in finals.items():
        for s, f in enumerate(fs):
            rows += trial_rows("toy-stochastic", delay, 0.1, "ad-ql", aux, s, ramp(f))
    return pd.DataFrame(rows)


def _verdicts(old: Path, new: Path) -> dict[int, str]:
    table, _ = compare_sweeps(old, new, n_boot=300)
    return {int(r["delay"]): str(r["verdict"]) for _, r in table.csv.iterrows()}


def test_changes_beyond_and_within_intervals(make_sweep: Callable[..., Path]) -> None:
    old = make_sweep(pd.concat([
        _sweep({0: [1, 1, 1], 1: [5, 5, 5], 2: [3, 3, 3]}, delay=4),  # clear winner 1
        _sweep({0: [1, 1, 1], 1: [5, 5, 5], 2: [3, 3, 3]}, delay=6),
        _sweep({0: [1, 1, 1], 1: [5, 5, 5]}, delay=8),
        _sweep({0: [1, 1, 1], 1: [5, 5, 5]}, delay=10),
    ]), "old")
    new = make_sweep(pd.concat([
        _sweep({0: [1, 1, 1], 1: [5, 5, 5], 2: [9, 9, 9]}, delay=4),  # 2 now clearly better
        _sweep({0: [1, 1, 1], 1: [4, 6, 5], 2: [5, 6, 5]}, delay=6),  # 2 ahead, intervals touch
        _sweep({0: [1, 1, 1], 1: [5, 5, 5]}, delay=8),                # unchanged
        _sweep({0: [1, 1, 1], 3: [5, 5, 6]}, delay=10),               # old best not run again
        _sweep({0: [1, 1, 1], 1: [5, 5, 5]}, delay=12),               # new group
    ]), "new")
    assert _verdicts(old, new) == {
        4: "changed, beyond the intervals",
        6: "changed, within the intervals (tie)",
        8: "same",
        10: "changed; old Δτ_best has no completed run in new",
        12: "only in new",
    }


def test_cli_compare_prints_the_table(make_sweep: Callable[..., Path],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    a = make_sweep(_sweep({0: [1, 1], 1: [5, 5]}), "a")
    b = make_sweep(_sweep({0: [6, 6], 1: [5, 5]}), "b")
    assert main(["report", "--compare", str(a), str(b), "--n-boot", "100"]) == 0
    out = capsys.readouterr().out
    assert "| toy-stochastic | 4 | 0.1 | ad-ql | 4000 | 1 | 0 | changed, beyond the intervals" \
        in out
    assert main(["report", str(a), "--compare", str(a), str(b)]) == 2
    assert "not both" in capsys.readouterr().err
