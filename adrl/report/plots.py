"""The report's figures (PNG). Figures are drawn on matplotlib's Agg canvas directly, never pyplot,
so no display or GUI backend is ever touched and nothing global is left behind.

Each figure states on itself what it shows (title, axis labels with units/scale, legend), so it
reads without the surrounding text. A figure is drawn only where it says something: Δτ_best
against Δ only for series with at least two delays, a heat map only with at least two rows.

Sizes are for the page (report/index.html) at 1,400 px: a figure of WIDTH inches at DPI is about
640 px, so two sit side by side at their own size, and the wide ones (training diagnostics) take
a row of their own at about 1,300 px; no text is drawn under 8 pt (12 px at DPI).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before anything else imports pyplot

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from adrl.report import stats
from adrl.report.analysis import Analysis, group_label
from adrl.report.load import GROUP, GroupKey, Reference, group_key
from adrl.results import diagnostic_columns

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
DPI = 110
WIDTH = 5.8    # inches: a figure that shares a row of the page with another
WIDE = 11.4    # inches: a figure that takes a row of its own
MIN_DELAYS = 2  # a series (Δτ_best against Δ) or heat map rows needs this many delays to draw


def slug(*parts: object) -> str:
    """A filename-safe name from key parts."""
    text = "_".join(str(p) for p in parts)
    return re.sub(r"[^A-Za-z0-9._=-]+", "-", text).strip("-")


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    return path


def _legend(ax: Axes, inside: int = 6) -> None:
    """A legend inside the axes for up to ``inside`` entries; more go in columns below the
    axes, where they cover no line."""
    n = len(ax.get_legend_handles_labels()[0])
    if n == 0:
        return
    if n <= inside:
        ax.legend(fontsize=8, loc="best")
    else:
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=4)


def _ylabel(ref: Reference | None, selection: str) -> str:
    what = "final return" if selection == "final" else "return (time-averaged)"
    if ref is None:
        return f"raw {what}"
    return f"normalized score (0 = random, 1 = delay-free; {ref.label})"


def learning_curves(
    table: pd.DataFrame, key: tuple[object, ...], ref: Reference | None, path: Path
) -> Path:
    """One line per Δτ: mean evaluation return over COMPLETE seeds, shaded ± one std.

    PRUNED trials are marked with an ``x`` where they stopped.

    Args:
        table: the results table rows of this group (one row per evaluation).
        key: the group (env, Δ, p, algo, budget).
        ref: its normalization reference, or None for raw returns.
        path: PNG to write.
    """
    fig = Figure(figsize=(WIDTH, 4.2))
    ax = fig.add_subplot()
    colors = matplotlib.colormaps["viridis"]
    auxes = sorted(int(a) for a in table["aux_delay"].dropna().unique())
    for i, aux in enumerate(auxes):
        color = colors(i / max(1, len(auxes) - 1) * 0.9)
        rows = table[table["aux_delay"] == aux]
        y = rows["return_mean"].to_numpy(dtype=float)
        if ref is not None:
            y = stats.normalized_score(y, ref.ret_rand, ref.ret_df)
        rows = rows.assign(y=y)
        done = rows[rows["trial_state"] == "COMPLETE"]
        if len(done):
            by_step = done.groupby("step")["y"]
            steps = np.asarray(by_step.mean().index, dtype=float)
            mean = by_step.mean().to_numpy()
            std = by_step.std(ddof=0).to_numpy()
            n = done["trial_id"].nunique()
            ax.plot(steps, mean, color=color, lw=2, label=f"Δτ={aux} (n={n})")
            ax.fill_between(steps, mean - std, mean + std, color=color, alpha=0.2, lw=0)
        pruned = rows[rows["trial_state"] == "PRUNED"]
        if len(pruned):
            last = pruned.sort_values("step").groupby("trial_id").tail(1)
            ax.scatter(last["step"], last["y"], marker="x", color=color, s=50, zorder=3,
                       label=f"Δτ={aux} pruned ({len(last)})")
    ax.set_title(f"Learning curves — {group_label(key)}\nmean ± std over completed seeds",
                 fontsize=11)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(_ylabel(ref, "final").replace("final return", "evaluation return"))
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def best_vs_delay(a: Analysis, path: Path) -> Path | None:
    """Δτ_best against Δ, one series per (env, p, algo, budget) with at least two delays;
    hollow markers are ties. None when no series has two delays (a single point says nothing
    the table does not)."""
    series = [(key, g.sort_values("delay")) for key, g in
              a.best_aux_delay.groupby(["env", "noise", "algo", "total_steps"], sort=True)
              if g["delay"].nunique() >= MIN_DELAYS]
    if not series:
        return None
    fig = Figure(figsize=(WIDTH, 4.2))
    ax = fig.add_subplot()
    max_delay = 1
    for i, (key, g) in enumerate(series):
        color = f"C{i % 10}"
        x = g["delay"].to_numpy(dtype=float)
        y = g["aux_delay_best"].to_numpy(dtype=float)
        max_delay = max(max_delay, int(x.max()))
        ax.plot(x, y, color=color, lw=1, alpha=0.6)
        tie = g["tie"].to_numpy(dtype=bool)
        ax.scatter(x[~tie], y[~tie], color=color, s=60, zorder=3,
                   label=f"{key[0]} p={key[1]:g} {key[2]} (T={key[3]})")
        ax.scatter(x[tie], y[tie], facecolors="none", edgecolors=color, s=60, zorder=3)
    ax.plot([0, max_delay], [0, max_delay], color="grey", ls=":", lw=1, label="Δτ = Δ (bound)")
    ax.scatter([], [], facecolors="none", edgecolors="k", label="tie with runner-up")
    ax.set_title(f"Best auxiliary delay Δτ_best against delay Δ\n(by {a.selection} score)",
                 fontsize=11)
    ax.set_xlabel("delay Δ")
    ax.set_ylabel("Δτ_best")
    ax.grid(alpha=0.3)
    # Below the axes, so that many series never cover the points.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15),
              ncol=2 if len(series) > 2 else 1)
    return _save(fig, path)


def heatmap(per: pd.DataFrame, key: tuple[object, ...], path: Path) -> Path | None:
    """IQM score over (Δ rows, Δτ columns) for one (env, p, algo, budget); best cells boxed.
    None with fewer than two delays (a one-row heat map says nothing the table does not).

    Args:
        per: the ``per_aux_delay`` rows of this (env, p, algo, budget), all Δ.
        key: (env, p, algo, budget) for the title.
        path: PNG to write.
    """
    delays = sorted(int(d) for d in per["delay"].unique())
    if len(delays) < MIN_DELAYS:
        return None  # one row: the per-candidate table already says it
    auxes = sorted(int(a) for a in per["aux_delay"].unique())
    grid = np.full((len(delays), len(auxes)), np.nan)
    for _, r in per.iterrows():
        grid[delays.index(int(r["delay"])), auxes.index(int(r["aux_delay"]))] = r["iqm"]
    # 0.9 in a cell, narrower past WIDE (a cell's "0.00" still fits at 8 pt)
    cell = min(0.9, max(0.4, (WIDE - 1.2) / len(auxes)))
    fig = Figure(figsize=(max(4.0, 1.2 + cell * len(auxes)), 1.6 + 0.6 * len(delays)))
    ax = fig.add_subplot()
    im = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", aspect="auto")
    finite = grid[np.isfinite(grid)]
    mid = float(finite.mean()) if finite.size else 0.0
    for i, d in enumerate(delays):
        for j, aux in enumerate(auxes):
            v = grid[i, j]
            if math.isfinite(v):
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if v < mid else "black")
            hit = per[(per["delay"] == d) & (per["aux_delay"] == aux) & per["is_best"]]
            if len(hit):
                ax.add_patch(matplotlib.patches.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                                          ec="red", lw=2))
    ax.set_xticks(range(len(auxes)), [str(a) for a in auxes])
    ax.set_yticks(range(len(delays)), [str(d) for d in delays])
    ax.set_xlabel("auxiliary delay Δτ")
    ax.set_ylabel("delay Δ")
    scale = str(per["scale"].iloc[0])
    ax.set_title(f"IQM {scale} score — {key[0]} p={key[1]:g} {key[2]} (T={key[3]})\n"
                 "red box: Δτ_best", fontsize=9)
    fig.colorbar(im, ax=ax, label=f"IQM ({scale})")
    return _save(fig, path)


def sample_efficiency(
    table: pd.DataFrame, key: tuple[object, ...], ref: Reference | None, path: Path
) -> Path:
    """Score at fractions of the budget, one line per Δτ (mean ± std over COMPLETE seeds)."""
    fig = Figure(figsize=(WIDTH, 4.2))
    ax = fig.add_subplot()
    total = int(key[4])  # type: ignore[call-overload]
    xs = np.array(FRACTIONS) * 100
    done = table[table["trial_state"] == "COMPLETE"]
    for i, (aux, g) in enumerate(done.groupby("aux_delay", sort=True)):
        vals = []
        for _, t in g.sort_values("step").groupby("trial_id"):
            v = stats.value_at_fractions(t["step"].to_numpy(), t["return_mean"].to_numpy(),
                                         total, FRACTIONS)
            vals.append(v if ref is None else stats.normalized_score(v, ref.ret_rand, ref.ret_df))
        m = np.asarray(vals)  # (seeds, fractions); NaN before a seed's first evaluation
        seen = np.isfinite(m).any(axis=0)  # fractions some seed has reached
        mean, std = np.full(len(FRACTIONS), np.nan), np.full(len(FRACTIONS), np.nan)
        mean[seen] = np.nanmean(m[:, seen], axis=0)
        std[seen] = np.nanstd(m[:, seen], axis=0)
        ax.errorbar(xs + (i - 1) * 0.8, mean, yerr=std, marker="o", capsize=3,
                    label=f"Δτ={aux} (n={len(vals)})")
    ax.set_xticks(xs, [f"{x:.0f}%" for x in xs])
    ax.set_xlabel(f"fraction of the budget ({total} steps)")
    ax.set_ylabel(_ylabel(ref, "final").replace("final return", "return"))
    ax.set_title(f"Sample efficiency — {group_label(key)}\n"
                 "latest evaluation by each fraction, mean ± std", fontsize=11)
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, path)


def all_plots(
    table: pd.DataFrame, a: Analysis, refs: dict[GroupKey, Reference | None], out: Path
) -> list[Path]:
    """Every figure for the AD groups of ``table``, into ``out``; returns the paths written.

    Args:
        table: the results table (one row per evaluation).
        a: the analysis (for Δτ_best and the heat-map cells); Δτ_best against Δ and the heat
            maps are left out where they would hold a single delay.
        refs: reference per group key (GROUP order), None where scores are raw.
        out: directory for the PNGs.
    """
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    ad = table[table["aux_delay"].notna()]
    for raw_key, g in ad.groupby(list(GROUP), sort=True):
        key = group_key(raw_key)
        ref = refs.get(key)
        paths.append(learning_curves(g, key, ref, out / f"curves_{slug(*key)}.png"))
        paths.append(sample_efficiency(g, key, ref, out / f"efficiency_{slug(*key)}.png"))
        diag = diagnostics(g, key, out / f"diagnostics_{slug(*key)}.png")
        if diag is not None:
            paths.append(diag)
    for raw_key, rows in a.robustness.groupby(list(GROUP), sort=True):
        rkey = group_key(raw_key)
        paths.append(robustness(rows, rkey, out / f"robustness_{slug(*rkey)}.png"))
    drawn = [best_vs_delay(a, out / "best_aux_delay_vs_delay.png")]
    per = a.per_aux_delay[a.per_aux_delay["n_seeds"] > 0]
    for hkey, g in per.groupby(["env", "noise", "algo", "total_steps"], sort=True):
        drawn.append(heatmap(g, tuple(hkey), out / f"heatmap_{slug(*hkey)}.png"))
    return paths + [p for p in drawn if p is not None]


def diagnostics(table: pd.DataFrame, key: tuple[object, ...], path: Path) -> Path | None:
    """Small multiples: each training diagnostic against env steps, one line per Δτ.

    Mean over the group's seeds (all states: a diagnostic of a pruned seed is still what it
    logged), shaded ± one std. None when the table holds no diagnostic column.

    Args:
        table: the results table rows of this group.
        key: the group (env, Δ, p, algo, budget).
        path: PNG to write.
    """
    names = [c for c in diagnostic_columns(table) if table[c].notna().any()]
    if not names:
        return None
    # Three panels a row at most, on a row of the page of its own: each panel as wide as
    # a third of WIDE (about 430 px), its text at 8 pt or more.
    cols = min(3, len(names))
    rows = (len(names) + cols - 1) // cols
    fig = Figure(figsize=(WIDTH if cols == 1 else WIDE * cols / 3, 0.6 + 3.0 * rows),
                 layout="constrained")
    colors = matplotlib.colormaps["viridis"]
    auxes = sorted(int(a) for a in table["aux_delay"].dropna().unique())
    for k, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, k + 1)
        for i, aux in enumerate(auxes):
            color = colors(i / max(1, len(auxes) - 1) * 0.9)
            by_step = table[table["aux_delay"] == aux].groupby("step")[name]
            mean = by_step.mean()
            if mean.notna().any():
                std = by_step.std(ddof=0).fillna(0.0).to_numpy()
                steps = np.asarray(mean.index, dtype=float)
                ax.plot(steps, mean.to_numpy(), color=color, lw=1.5, label=f"Δτ={aux}")
                ax.fill_between(steps, mean.to_numpy() - std, mean.to_numpy() + std,
                                color=color, alpha=0.2, lw=0)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("environment steps", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, fontsize=9, loc="outside lower center",
                   ncol=min(len(handles), 8))
    fig.suptitle(f"Training diagnostics — {group_label(key)} (mean ± std over seeds)",
                 fontsize=11)
    return _save(fig, path)


def robustness(rows: pd.DataFrame, key: tuple[object, ...], path: Path) -> Path:
    """Constant- vs random-delay evaluation per Δτ of one group: paired bars ± one std.

    Args:
        rows: the group's rows of ``Analysis.robustness`` (one per Δτ).
        key: the group (env, Δ, p, algo, budget).
        path: PNG to write.
    """
    fig = Figure(figsize=(WIDTH, 4.2))
    ax = fig.add_subplot()
    rows = rows.sort_values("aux_delay", na_position="first")
    labels = ["—" if pd.isna(a) else f"Δτ={int(a)}" for a in rows["aux_delay"]]
    x = np.arange(len(rows), dtype=float)
    for dx, (col, name) in zip((-0.2, 0.2), (("constant", "constant delay Δ"),
                                              ("random", "random delays")), strict=True):
        ax.bar(x + dx, rows[f"{col}_mean"].to_numpy(dtype=float), width=0.4,
               yerr=rows[f"{col}_std"].to_numpy(dtype=float), capsize=3, label=name)
    ax.set_xticks(x, labels)
    scale = str(rows["scale"].iloc[0]) if len(rows) else "raw"
    ax.set_ylabel("normalized score" if scale == "normalized" else "final return")
    ax.set_title(f"Robustness to random delays — {group_label(key)}\nmean ± std over seeds",
                 fontsize=11)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    return _save(fig, path)
