"""The report's figures: what each one draws, read back from the matplotlib objects."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from report_synth import BUDGET, golden_table, ramp

from adrl.report import plots
from adrl.report.build import analyze_sweep
from adrl.report.load import Reference

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def golden(make_sweep: Callable[..., Path]):
    """(table, analysis, refs) of the golden sweep (see report_synth.golden_table)."""
    return analyze_sweep(make_sweep(golden_table()), n_boot=200)


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    """Every figure the plots module saves, by file name (it still writes the PNG)."""
    seen: dict[str, object] = {}
    save = plots._save

    def keep(fig, path):
        seen[path.name] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return seen


def _group(table, env="toy-stochastic", delay=4, algo="ad-ql"):
    return table[(table["env"] == env) & (table["delay"] == delay) & (table["algo"] == algo)]


def test_slug_is_filename_safe():
    assert plots.slug("Hopper-v4", 5, 0.1, "ad sac/x") == "Hopper-v4_5_0.1_ad-sac-x"


def test_learning_curves_draw_one_mean_line_per_aux_delay_and_mark_pruned_trials(
        golden, figures, tmp_path):
    table, _, _ = golden
    key = ("toy-stochastic", 4, 0.1, "ad-ql", BUDGET)
    ref = Reference(ret_rand=0.0, ret_df=10.0, source="measured", total_steps=BUDGET, detail="t")
    path = plots.learning_curves(_group(table), key, ref, tmp_path / "c.png")
    assert path.read_bytes()[:8] == PNG
    (ax,) = figures["c.png"].axes
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert sorted(lines) == ["Δτ=0 (n=4)", "Δτ=1 (n=4)", "Δτ=2 (n=4)"]
    # Δτ=1: finals 5, 6, 5, 6 on linear ramps, normalized by (ret − 0) / (10 − 0).
    np.testing.assert_allclose(lines["Δτ=1 (n=4)"].get_xdata(), [1000, 2000, 3000, 4000])
    np.testing.assert_allclose(lines["Δτ=1 (n=4)"].get_ydata(), np.array(ramp(5.5)) / 10)
    (pruned,) = [c for c in ax.collections if c.get_label() == "Δτ=2 pruned (1)"]
    np.testing.assert_allclose(pruned.get_offsets(), [[2000, 0.1]])  # where it stopped
    assert "normalized" in ax.get_ylabel()


def test_without_a_reference_curves_are_raw_returns(golden, figures, tmp_path):
    table, _, _ = golden
    plots.learning_curves(_group(table), ("toy-stochastic", 4, 0.1, "ad-ql", BUDGET), None,
                          tmp_path / "raw.png")
    (ax,) = figures["raw.png"].axes
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "Δτ=1 (n=4)"]
    np.testing.assert_allclose(line.get_ydata(), ramp(5.5))
    assert ax.get_ylabel().startswith("raw")


def test_heatmap_shows_the_iqm_per_cell_and_boxes_the_best(golden, figures, tmp_path):
    _, a, _ = golden
    per = a.per_aux_delay
    rows = per[(per["env"] == "toy-stochastic") & (per["algo"] == "ad-ql") & (per["n_seeds"] > 0)]
    plots.heatmap(rows, ("toy-stochastic", 0.1, "ad-ql", BUDGET), tmp_path / "h.png")
    ax = figures["h.png"].axes[0]
    texts = {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text()
             for t in ax.texts}
    delays = sorted(int(d) for d in rows["delay"].unique())
    auxes = sorted(int(x) for x in rows["aux_delay"].unique())
    for _, r in rows.iterrows():
        cell = (delays.index(int(r["delay"])), auxes.index(int(r["aux_delay"])))
        assert texts[cell] == f"{r['iqm']:.2f}"
    boxes = [p for p in ax.patches if p.get_edgecolor()[:3] == (1.0, 0.0, 0.0)]
    boxed = {(round(p.get_y() + 0.5), round(p.get_x() + 0.5)) for p in boxes}
    best = rows[rows["is_best"]]
    assert boxed == {(delays.index(int(r["delay"])), auxes.index(int(r["aux_delay"])))
                     for _, r in best.iterrows()}
    assert len(boxed) == len(best) > 0


def test_best_vs_delay_draws_ties_hollow(golden, figures, tmp_path):
    _, a, _ = golden
    plots.best_vs_delay(a, tmp_path / "b.png")
    (ax,) = figures["b.png"].axes
    best = a.best_aux_delay
    ours = best[(best["env"] == "toy-stochastic") & (best["algo"] == "ad-ql")]
    filled = [c for c in ax.collections if c.get_label().startswith("toy-stochastic")]
    assert len(filled) == 1
    expected = ours[~ours["tie"]][["delay", "aux_delay_best"]].to_numpy(dtype=float)
    np.testing.assert_allclose(filled[0].get_offsets(), expected)
    assert ours["tie"].any()  # the golden Δ=8 group is a tie, so there is a hollow marker too
    hollow = [c for c in ax.collections if not c.get_label() or c.get_label().startswith("_")]
    points = np.concatenate([np.asarray(c.get_offsets()).reshape(-1, 2) for c in hollow])
    tied = ours[ours["tie"]][["delay", "aux_delay_best"]].to_numpy(dtype=float)
    assert all(any(np.allclose(t, p) for p in points) for t in tied)


def test_best_vs_delay_draws_only_series_with_two_delays(golden, figures, tmp_path):
    _, a, _ = golden
    plots.best_vs_delay(a, tmp_path / "b.png")
    (ax,) = figures["b.png"].axes
    labels = [c.get_label() for c in ax.collections if not c.get_label().startswith("_")]
    assert not any(lb.startswith("Hopper") for lb in labels)  # one Δ: no series
    best = a.best_aux_delay
    hopper_only = dataclasses.replace(a, best_aux_delay=best[best["env"] == "Hopper-v4"])
    assert plots.best_vs_delay(hopper_only, tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()


def test_no_heatmap_of_one_row(golden, tmp_path):
    _, a, _ = golden
    per = a.per_aux_delay
    rows = per[(per["env"] == "Hopper-v4") & (per["n_seeds"] > 0)]
    assert rows["delay"].nunique() == 1 and rows["aux_delay"].nunique() == 2
    assert plots.heatmap(rows, ("Hopper-v4", 0.0, "ad-sac", BUDGET), tmp_path / "h.png") is None
    assert not (tmp_path / "h.png").exists()


def test_figures_are_drawn_for_the_page_at_1400px(golden, tmp_path):
    """Two standard figures fit a row of the page at their own size (about 1,290 px wide at a
    1,400 px window; tests/report/test_browser.py measures it), a wide one fits it alone."""
    from PIL import Image

    table, a, refs = golden
    g = _group(table).copy()
    for k, name in enumerate(("loss_q", "loss_pi", "alpha", "entropy", "q_mean", "updates")):
        g[name] = g["step"] * (k + 1.0)
    key = ("toy-stochastic", 4, 0.1, "ad-ql", BUDGET)
    wide = plots.diagnostics(g, key, tmp_path / "d.png")
    paths = plots.all_plots(table, a, refs, tmp_path / "plots")
    assert wide is not None
    widths = {p.name: Image.open(p).size[0] for p in [*paths, wide]}
    assert 1000 <= widths.pop("d.png") <= 1280
    assert all(400 <= w <= 635 for w in widths.values()), widths


def test_all_plots_writes_two_figures_per_ad_group_plus_summaries(golden, tmp_path):
    table, a, refs = golden
    paths = plots.all_plots(table, a, refs, tmp_path / "plots")
    names = sorted(p.name for p in paths)
    ad_groups = table[table["aux_delay"].notna()].groupby(
        ["env", "delay", "noise", "algo", "total_steps"]).ngroups
    assert sum(n.startswith("curves_") for n in names) == ad_groups == 4
    assert sum(n.startswith("efficiency_") for n in names) == ad_groups
    assert "best_aux_delay_vs_delay.png" in names  # toy-stochastic ad-ql has Δ = 4 and 8
    # Hopper has one Δ: a heat map of one row would say nothing the table does not.
    assert [n for n in names if n.startswith("heatmap_")] == [
        "heatmap_toy-stochastic_0.1_ad-ql_4000.png"]
    assert all(p.read_bytes()[:8] == PNG for p in paths)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == names


def test_diagnostics_small_multiples_one_panel_per_diagnostic_mean_over_seeds(
        golden, figures, tmp_path):
    table, _, _ = golden
    g = _group(table).copy()
    # two diagnostics: "loss" = 10·Δτ + seed at every step, "eps" only reported by Δτ = 1
    g["loss"] = 10.0 * g["aux_delay"].astype(float) + g["seed"].astype(float)
    g["eps"] = np.where(g["aux_delay"] == 1, 0.5, np.nan)
    key = ("toy-stochastic", 4, 0.1, "ad-ql", BUDGET)
    path = plots.diagnostics(g, key, tmp_path / "d.png")
    assert path is not None and path.read_bytes()[:8] == PNG
    fig = figures["d.png"]
    axes = fig.axes  # type: ignore[attr-defined]
    assert [ax.get_title() for ax in axes] == ["loss", "eps"]
    lines = {ln.get_label(): ln.get_ydata() for ln in axes[0].get_lines()}
    for aux in sorted(g["aux_delay"].dropna().unique()):
        rows = g[g["aux_delay"] == aux]
        # at each step: 10·Δτ + the mean id of the seeds that evaluated there (a pruned
        # trial's seed drops out after it stopped)
        want = [10.0 * aux + np.mean(sorted(set(rows[rows["step"] == s]["seed"])))
                for s in sorted(rows["step"].unique())]
        np.testing.assert_allclose(lines[f"Δτ={int(aux)}"], want)
    assert [ln.get_label() for ln in axes[1].get_lines()] == ["Δτ=1"]
    assert plots.diagnostics(_group(table), key, tmp_path / "none.png") is None  # no column


def test_robustness_bars_constant_beside_random_per_aux_delay(figures, tmp_path):
    import pandas as pd

    from adrl.report.analysis import ROBUSTNESS_COLUMNS

    key = ("toy-tradeoff", 5, 0.0, "ad-ql", BUDGET)
    rows = pd.DataFrame([
        {"env": "toy-tradeoff", "delay": 5, "noise": 0.0, "algo": "ad-ql",
         "total_steps": BUDGET, "aux_delay": aux, "n_seeds": 3, "constant_mean": c,
         "constant_std": 0.1, "random_mean": r, "random_std": 0.2, "change": r - c,
         "scale": "normalized"} for aux, c, r in ((3, 0.9, 0.7), (0, 0.6, 0.55))],
        columns=ROBUSTNESS_COLUMNS)
    path = plots.robustness(rows, key, tmp_path / "r.png")
    assert path.read_bytes()[:8] == PNG
    ax = figures["r.png"].axes[0]  # type: ignore[attr-defined]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["Δτ=0", "Δτ=3"]
    from matplotlib.container import BarContainer

    constant, random = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert [b.get_height() for b in constant] == pytest.approx([0.6, 0.9])
    assert [b.get_height() for b in random] == pytest.approx([0.55, 0.7])
