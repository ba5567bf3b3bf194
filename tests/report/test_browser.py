"""The report page in a real headless browser (Debian's chromium, over the DevTools pipe)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from cdp import chromium_path, load_page
from report_synth import golden_table

from adrl.report import build_report

pytestmark = pytest.mark.skipif(chromium_path() is None,
                                reason="chromium not installed (.ci/run installs it)")


def test_report_page_loads_without_failed_requests(make_sweep: Callable[..., Path],
                                                   tmp_path: Path) -> None:
    df = golden_table()
    report = build_report(make_sweep(df[df["env"] == "toy-stochastic"]), n_boot=300)
    assert report.html is not None
    shot = tmp_path / "report.png"
    page = load_page(report.html.as_uri(), shot, height=1400)
    assert page.loaded and page.failed == []
    # The toy part of the golden sweep has a group without Δτ=0: reported, others rendered.
    assert "no completed Δτ=0 run" in report.html.read_text()
    assert page.title == "adrl sweep report: synthetic"
    assert page.table_ids == ["table-best_aux_delay", "table-per_aux_delay",
                              "table-normalized_scores", "table-references"]
    # Everything the page requested is the page itself or an inlined image.
    others = [u for u in page.requested if not u.startswith("data:image/png")]
    assert others == [report.html.as_uri()]
    assert len(page.requested) - 1 == len(report.plots)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000


def test_the_failed_request_check_can_fail(tmp_path: Path) -> None:
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><table></table><img src="missing.png"></body></html>')
    page = load_page(bad.as_uri())
    assert page.loaded and len(page.failed) == 1 and "missing.png" in page.failed[0]
    assert "ERR_FILE_NOT_FOUND" in page.failed[0] and page.tables == 1

