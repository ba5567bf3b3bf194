"""adrl.report.build end to end on synthetic sweeps: golden Markdown, files, page, bad input."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from report_synth import golden_table, ramp, trial_rows

from adrl.cli import main
from adrl.report import build_report
from adrl.report.load import ReportError

GOLDEN = Path(__file__).parent / "golden" / "report.md"
# Matches src=/href= values and CSS url(...) that would make the page fetch something.
EXTERNAL = re.compile(
    r"""(?:src|href|action)\s*=\s*["']?\s*(?:(?!data:)[a-z][a-z0-9+.-]*:|//)"""
    r"""|url\(\s*["']?(?!data:)|@import""", re.I)


def _markdown_body(path: Path) -> str:
    # The provenance section names a tmp path and times; everything above it is deterministic.
    return path.read_text().split("## Provenance")[0]


def test_golden_markdown(make_sweep: Callable[..., Path]) -> None:
    report = build_report(make_sweep(golden_table()), make_plots=False)
    body = _markdown_body(report.out_dir / "report.md")
    if os.environ.get("ADRL_UPDATE_GOLDEN"):
        GOLDEN.write_text(body)
    assert body == GOLDEN.read_text(), "report.md changed; ADRL_UPDATE_GOLDEN=1 rewrites it"


def test_all_files_written_and_page_is_self_contained(make_sweep: Callable[..., Path]) -> None:
    rows = []
    for s, f in enumerate([2, 3, 2]):
        rows += trial_rows("toy-stochastic", 4, 0.1, "ad-ql", 0, s, ramp(f))
        rows += trial_rows("toy-stochastic", 4, 0.1, "ad-ql", 1, s, ramp(f + 3))
    sweep = make_sweep(pd.DataFrame(rows))
    (sweep / "spec.yaml").write_text("name: synthetic\ngroups: []\n")
    report = build_report(sweep)
    out = sweep / "report"
    for name in ("best_aux_delay", "per_aux_delay", "normalized_scores", "references"):
        for ext in ("md", "csv", "tex"):
            assert (out / "tables" / f"{name}.{ext}").stat().st_size > 0
    # One Δ: no Δτ_best-against-Δ figure (a single point) and no heat map (a single row).
    assert sorted(p.name for p in report.plots) == [
        "curves_toy-stochastic_4_0.1_ad-ql_4000.png",
        "efficiency_toy-stochastic_4_0.1_ad-ql_4000.png"]
    for p in report.plots:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "index.html").read_text()
    assert EXTERNAL.findall(page) == []
    # A toy is normalized by the exact solver (optimal Δ=4-delayed and random returns), so
    # all four tables have rows (the best-Δτ table in two parts, to fit the page's width).
    ids = re.findall(r'<table class="data" id="table-([^"]+)"', page)
    assert ids == ["best_aux_delay", "best_aux_delay-2", "per_aux_delay", "normalized_scores",
                   "references"] and "solver@4000" in page
    assert page.count("data:image/png;base64,") == 2
    assert re.search(r'<img alt="curves_[^"]*" width="\d+" height="\d+" src="data:', page)
    assert "name: synthetic" in page and "abc123" in page  # spec and commit provenance
    csv = pd.read_csv(out / "tables" / "best_aux_delay.csv")
    assert csv.loc[0, "aux_delay_best"] == 1 and csv.loc[0, "scale"] == "normalized"
    assert csv.loc[0, "reference"] == "solver@4000"


def test_a_table_wider_than_the_page_is_shown_in_parts() -> None:
    from adrl.report.build import TABLE_PX, _column_px, _html_tables, table_parts
    from adrl.report.tables import Rendered

    headers = ["env", "Δ", "p", "algo", "budget", "Δτ_best", "score", "tied with", "runner-up",
               "scale", "reference", *[f"m{k}" for k in range(12)]]
    row = ["HalfCheetah-v4", "5", "0", "ad-sac", "4000", "3", "0.25 ± 0.01",
           ", ".join(str(k) for k in range(13)), "4 [0.21, 0.26]", "normalized", "paper@1000000",
           *["0.243 ± 0.003 (Δτ=11)"] * 12]
    t = Rendered("best_aux_delay", headers, headers, [row, row], pd.DataFrame())
    parts = table_parts(t)
    named = [[headers[j] for j in part] for part in parts]
    assert len(parts) >= 2 and all(p[:5] == headers[:5] for p in named)  # keys in every part
    assert sorted(j for part in parts for j in part[5:]) == list(range(5, len(headers)))
    assert not {"runner-up", "scale", "reference"} & set(named[0])  # LATER, below
    assert named[0][5:8] == ["Δτ_best", "score", "tied with"]
    assert all(sum(_column_px(t, j) for j in part) <= TABLE_PX for part in parts)
    page = _html_tables(t)
    assert page.count("<table") == len(parts) and 'id="table-best_aux_delay-2"' in page
    assert '<td class="wrap">0, 1, 2' in page  # a list wraps; numbers do not
    # Narrow enough, a table stays whole and in its own order.
    small = Rendered("best_aux_delay", headers[:8], headers[:8], [row[:8]], pd.DataFrame())
    assert table_parts(small) == [list(range(8))]
    assert table_parts(small, width_px=TABLE_PX / 4)[0][:5] == [0, 1, 2, 3, 4]


def test_external_reference_check_can_fail() -> None:
    assert EXTERNAL.findall('<img src="https://cdn.example/x.png">')
    assert EXTERNAL.findall("<link href='//cdn.example/x.css'>")
    assert EXTERNAL.findall('<script src="file:///etc/x.js">')
    assert EXTERNAL.findall("body { background: url(http://x/y.png) }")
    assert EXTERNAL.findall('<img src="data:image/png;base64,AAAA"><a href="#top">') == []


def test_failed_build_keeps_the_previous_report(make_sweep: Callable[..., Path]) -> None:
    sweep = make_sweep(golden_table())
    build_report(sweep, make_plots=False)
    before = (sweep / "report" / "report.md").read_text()
    pd.DataFrame({"env": ["x"]}).to_parquet(sweep / "results.parquet")
    with pytest.raises(ReportError, match="lacks required columns"):
        build_report(sweep, make_plots=False)
    assert (sweep / "report" / "report.md").read_text() == before
    assert [p.name for p in sweep.iterdir() if p.name.startswith(".")] == []


def test_cli_report_ok_and_bad_input(make_sweep: Callable[..., Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    sweep = make_sweep(golden_table())
    assert main(["report", str(sweep), "--no-plots", "--n-boot", "200"]) == 0
    out, err = capsys.readouterr()
    assert "3 groups with a Δτ_best" in out and "no completed Δτ=0 run" in err
    lines = {ln.split(":")[0]: ln for ln in out.splitlines()}
    assert lines["toy-stochastic Δ=8 p=0.1 ad-ql"] == (
        "toy-stochastic Δ=8 p=0.1 ad-ql: No Δτ is shown better on 4 seeds yet; Δτ = 3 scored "
        "highest. Tested at 95 % confidence.")
    # Δτ=2 of Δ=4 lost one seed to pruning but completed four: nothing was pruned *early*.
    assert lines["toy-stochastic Δ=4 p=0.1 ad-ql"].endswith(
        ": Use Δτ = 1. Δτ = 0, 2 are worse. Tested at 95 % confidence.")
    (tmp_path / "foreign").mkdir()
    assert main(["report", str(tmp_path / "foreign")]) == 2
    assert "not a sweep directory" in capsys.readouterr().err
    assert main(["report"]) == 2
    assert "give SWEEP_DIR" in capsys.readouterr().err
    assert main(["report", str(sweep), "--n-boot", "0"]) == 2
    assert "n_boot=0 must be >= 1" in capsys.readouterr().err


def test_race_answer_card_opens_the_report(make_sweep: Callable[..., Path]) -> None:
    import json

    sweep = make_sweep(golden_table())
    line = "toy-stochastic Δ=4 p=0.1: use Δτ=1 (plausible: 1, 2 at 95 %; 40 % of the full grid)"
    (sweep / "race.json").write_text(json.dumps({"toy-stochastic_d4_p0.1_ad-ql": {
        "line": line, "plausible": [1, 2], "decisive": False, "confidence": 0.95,
        "spend": 0.4}}))
    report = build_report(sweep, make_plots=False)
    md = (report.out_dir / "report.md").read_text()
    assert md.index("## Answer") < md.index("## Best auxiliary delay")
    assert f"- **{line}**" in md
    assert report.answers == [line]
    row = next(r for r in report.tables["best_aux_delay"].rows
               if r[0] == "toy-stochastic" and r[1] == "4")
    headers = report.tables["best_aux_delay"].headers
    assert row[headers.index("race: plausible")] == "1, 2 (95 %)"
    assert row[headers.index("decisive")] == "no" and row[headers.index("spend")] == "40 %"
    page = (report.out_dir / "index.html").read_text()
    assert page.index('id="answer"') < page.index('id="best_aux_delay"')
    assert "use Δτ=1 (plausible: 1, 2 at 95 %" in page


def test_empty_sections_are_left_out(make_sweep: Callable[..., Path]) -> None:
    rows = []  # an env with no reference anywhere (not a toy, not in the paper's data)
    for s in range(2):
        rows += trial_rows("CartPole-v1", 4, 0.1, "ad-dqn", 0, s, ramp(2))
        rows += trial_rows("CartPole-v1", 4, 0.1, "ad-dqn", 1, s, ramp(3))
    report = build_report(make_sweep(pd.DataFrame(rows)), make_plots=False)
    assert not report.tables["references"].rows  # no random / delay-free runs here
    md = (report.out_dir / "report.md").read_text()
    assert "## Normalization references" not in md and "## Best auxiliary delay" in md
    assert 'id="references"' not in (report.out_dir / "index.html").read_text()


def test_answer_card_lists_the_evidence_and_the_table_agrees_with_the_race(
        make_sweep: Callable[..., Path]) -> None:
    import json

    sweep = make_sweep(golden_table())
    line = "toy-stochastic Δ=4 p=0.1 ad-ql: an older sweep's words"  # the card says it anew
    (sweep / "race.json").write_text(json.dumps({"toy-stochastic_d4_p0.1_ad-ql": {
        "line": line, "best": 1, "plausible": [1, 2], "decisive": False, "confidence": 0.95,
        "epsilon": 2.0, "spend": 0.4, "equivalent": [], "not_separable": [2], "worse": [0],
        "evidence": {"1": {"verdict": "best"},
                     "2": {"verdict": "not separable", "vs": 1, "diff": 0.05, "lo": -0.2,
                           "hi": 0.3, "seeds": 4, "step": 100, "seeds_needed": 12},
                     "0": {"verdict": "worse", "vs": 1, "diff": 0.4, "lo": 0.31, "hi": None,
                           "seeds": 4, "step": 100}}}}))
    report = build_report(sweep, make_plots=False)
    md = (report.out_dir / "report.md").read_text()
    answer = md[md.index("## Answer"):md.index("## Best auxiliary delay")]
    assert ("- **toy-stochastic Δ=4 p=0.1 ad-ql: Use Δτ = 1. Δτ = 2 is as good as far as 4 "
            "seeds can tell (about 12 seeds in all would decide it); Δτ = 0 is worse. Tested "
            "at 95 % confidence; 40 % of the full grid's env steps.**") in answer
    assert ("  - Δτ = 2: as good as far as the seeds can tell (not separable) — trails Δτ = 1 "
            "by 0.050 [-0.200, 0.300] on 4 paired seeds; about 12 paired seeds in all would "
            "decide it") in answer
    assert "  - Δτ = 0: worse — trails Δτ = 1 by 0.400 [0.310, ∞] on 4 paired seeds" in answer
    assert answer.index("Δτ = 2: as good") < answer.index("Δτ = 0: worse")
    # One interval rule: the table's tied-with and worse are the race's verdicts.
    best = report.tables["best_aux_delay"].csv.set_index(["env", "delay"])
    row = best.loc[("toy-stochastic", 4)]
    assert (row["aux_delay_best"], row["tied_with"], row["worse"]) == (1, "2", "0")
    page = (report.out_dir / "index.html").read_text()
    assert "<li>Δτ = 0: worse — trails Δτ = 1 by 0.400 [0.310, ∞] on 4 paired seeds</li>" in page


def test_the_answer_card_shows_the_confirmation_beside_the_in_race_gain() -> None:
    from adrl.report.build import answer_card

    ans = {"line": "toy Δ=5 ad-ql: use Δτ=3; worse: 0 (decisive at 95 %)", "best": 3,
           "not_separable": [], "epsilon": 2.0,
           "evidence": {"3": {"verdict": "best"},
                        "0": {"verdict": "worse", "vs": 3, "diff": 14.0, "lo": 9.5, "hi": None,
                              "seeds": 6, "step": 100}},
           "confirm": {"best": 3, "reference": 0, "seeds": [10, 11, 12], "gain": 11.25,
                       "lo": 8.0, "hi": 14.5, "in_race_gain": 14.0, "in_race_seeds": 6,
                       "shrinkage": 2.75}}
    head, lines = answer_card(ans)
    assert head == "toy Δ=5 ad-ql: Use Δτ = 3. Δτ = 0 is worse."
    assert lines[-1] == ("confirmed on 3 fresh seeds: Δτ = 3 beats Δτ = 0 by 11.2 [8.0, 14.5] "
                         "(in the race: 14.0 on 6 seeds)")
    assert len(answer_card({k: v for k, v in ans.items() if k != "confirm"})[1]) == 1
