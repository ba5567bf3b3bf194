"""The report page in a real headless browser (Debian's chromium, over the DevTools pipe).

At a 1,400 px window, as a person would read it: nothing runs off the right edge (no element
wider than the window, no box whose content overflows it), and every figure is drawn at its own
size or close to it (so its 8 pt text stays readable). A script added to a copy of the page
measures the layout on load and writes its findings into document.title, which
``cdp.load_page`` reads back; a second load as tall as the page takes its screenshot.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from cdp import chromium_path, load_page
from report_synth import golden_table, ramp, trial_rows

from adrl.report import build_report

pytestmark = pytest.mark.skipif(chromium_path() is None,
                                reason="chromium not installed (.ci/run installs it)")

WINDOW = 1400        # px: the window the issue measured the report at
LEGIBLE_SCALE = 0.9  # a figure shown at no less than this fraction of its own pixel width
LEGIBLE_PX = 400     # and no narrower than this

PROBE = """<script>
addEventListener("load", () => {
  const root = document.documentElement, width = root.clientWidth, title = document.title;
  const name = el => el.tagName.toLowerCase() + (el.id ? "#" + el.id : "") +
                     (el.className ? "." + String(el.className).replace(/ /g, ".") : "");
  const over = [];
  for (const el of document.body.querySelectorAll("*")) {
    const r = el.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;  // not laid out (a closed <details>)
    if (r.right > width + 0.5) over.push(name(el) + " right=" + Math.round(r.right));
    else if (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 1)
      over.push(name(el) + " scrolls " + el.scrollWidth + ">" + el.clientWidth);
  }
  const figures = [...document.querySelectorAll("figure img")].map(
    i => ({alt: i.alt, shown: i.getBoundingClientRect().width, natural: i.naturalWidth}));
  document.title = JSON.stringify({title, width, inner: innerWidth, scroll: root.scrollWidth,
                                   height: root.scrollHeight, over, figures});
});
</script>"""


def measure(page: Path, shot: Path | None = None) -> dict[str, Any]:
    """Load a probed copy of ``page`` at WINDOW px; the probe's findings (and a full-page
    screenshot into ``shot``, when given)."""
    probed = page.with_name(f"probed-{page.name}")
    probed.write_text(page.read_text().replace("</body>", PROBE + "\n</body>"))
    load = load_page(probed.as_uri(), width=WINDOW, height=900)
    assert load.loaded and load.failed == []
    found: dict[str, Any] = json.loads(load.title)
    if shot is not None:
        load_page(page.as_uri(), shot, width=WINDOW, height=min(found["height"], 16_000))
        if os.environ.get("ADRL_SHOTS"):  # keep it for a person to look at
            shutil.copy(shot, Path(os.environ["ADRL_SHOTS"]) / shot.name)
    probed.unlink()
    return found


def assert_fits(found: dict[str, Any]) -> None:
    assert found["width"] <= WINDOW
    assert found["scroll"] <= found["width"], "the page scrolls sideways"
    assert found["over"] == [], f"wider than the {WINDOW} px window: {found['over']}"
    for fig in found["figures"]:
        assert fig["shown"] >= min(LEGIBLE_PX, fig["natural"]), fig
        assert fig["shown"] >= LEGIBLE_SCALE * fig["natural"], fig


def test_report_page_loads_without_failed_requests(make_sweep: Callable[..., Path],
                                                   tmp_path: Path) -> None:
    df = golden_table()
    report = build_report(make_sweep(df[df["env"] == "toy-stochastic"]), n_boot=300)
    assert report.html is not None
    shot = tmp_path / "report.png"
    page = load_page(report.html.as_uri(), shot, width=WINDOW, height=1400)
    assert page.loaded and page.failed == []
    # The toy part of the golden sweep has a group without Δτ=0: reported, others rendered.
    assert "no completed Δτ=0 run" in report.html.read_text()
    assert page.title == "adrl sweep report: synthetic"
    assert page.table_ids == ["table-best_aux_delay", "table-best_aux_delay-2",
                              "table-per_aux_delay", "table-normalized_scores",
                              "table-references"]
    # Everything the page requested is the page itself or an inlined image.
    others = [u for u in page.requested if not u.startswith("data:image/png")]
    assert others == [report.html.as_uri()]
    assert len(page.requested) - 1 == len(report.plots)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000


def wide_sweep() -> pd.DataFrame:
    """The golden sweep and a MuJoCo-like part as wide as a report gets: HalfCheetah at Δ 5 and 25
    with the paper's four baselines beside AD-SAC over thirteen Δτ (so `tied with` lists run
    long), and six training diagnostics per evaluation."""
    rows = golden_table().to_dict("records")
    rng = np.random.default_rng(0)
    for delay in (5, 25):
        for s in range(3):
            for algo, final in (("a-sac", 600.0), ("dcac", 700.0), ("dida", 800.0),
                                ("bpql", 900.0)):
                rows += trial_rows("HalfCheetah-v4", delay, 0.0, algo, None, s, ramp(final))
            for aux in range(13):
                rows += trial_rows("HalfCheetah-v4", delay, 0.0, "ad-sac", aux, s,
                                   ramp(1000.0 + 5 * aux + 40 * rng.standard_normal()))
    df = pd.DataFrame(rows)
    ad = df["aux_delay"].notna()
    for k, name in enumerate(("loss_q", "loss_pi", "alpha", "entropy", "q_mean", "updates")):
        df[name] = np.where(ad, df["step"] * (k + 1) / 1000 + df["aux_delay"].fillna(0), np.nan)
    return df


def test_the_report_fits_a_1400px_window(make_sweep: Callable[..., Path],
                                         tmp_path: Path) -> None:
    report = build_report(make_sweep(wide_sweep()), n_boot=200)
    assert report.html is not None
    found = measure(report.html, tmp_path / "wide-1400.png")
    assert found["title"] == "adrl sweep report: synthetic"
    assert_fits(found)
    names = sorted(Path(f["alt"]).name for f in found["figures"])
    assert "best_aux_delay_vs_delay" in names
    assert sum(n.startswith("diagnostics_") for n in names) == 6  # one per AD group
    # Hopper has one Δ: no heat map of one row (toy-stochastic's and HalfCheetah's have two+).
    assert [n for n in names if n.startswith("heatmap_")] == [
        "heatmap_HalfCheetah-v4_0.0_ad-sac_4000", "heatmap_toy-stochastic_0.1_ad-ql_4000"]
    page = report.html.read_text()
    # The rarely read columns of the best-Δτ table sit in a second table below the first.
    first = page[page.index('id="table-best_aux_delay"'):page.index("</table>",
                                                                      page.index("best_aux"))]
    assert "race: plausible" not in first and "tied with" in first
    assert 'id="table-best_aux_delay-2"' in page
    assert (tmp_path / "wide-1400.png").stat().st_size > 50_000


def test_the_overflow_and_legibility_checks_can_fail(tmp_path: Path) -> None:
    from PIL import Image

    Image.new("RGB", (1200, 40), "white").save(tmp_path / "big.png")
    import base64

    png = base64.b64encode((tmp_path / "big.png").read_bytes()).decode()
    page = tmp_path / "wide.html"
    page.write_text("<html><head><title>t</title></head><body><table><tr>"
                    + "<td style='white-space:nowrap'>wide cell</td>" * 300 + "</tr></table>"
                    f"<figure><img style='width:300px' src='data:image/png;base64,{png}'>"
                    "</figure></body></html>")
    found = measure(page)
    assert found["scroll"] > found["width"] and any("table" in o for o in found["over"])
    assert found["figures"] == [{"alt": "", "shown": 300, "natural": 1200}]
    with pytest.raises(AssertionError, match="sideways"):
        assert_fits(found)
    with pytest.raises(AssertionError, match="natural"):
        assert_fits({**found, "scroll": 0, "over": []})


def test_the_failed_request_check_can_fail(tmp_path: Path) -> None:
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><table></table><img src="missing.png"></body></html>')
    page = load_page(bad.as_uri())
    assert page.loaded and len(page.failed) == 1 and "missing.png" in page.failed[0]
    assert "ERR_FILE_NOT_FOUND" in page.failed[0] and page.tables == 1
