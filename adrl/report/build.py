"""Build ``SWEEP_DIR/report/``: load → analyze → tables (md, csv, tex) and plots → report.md and a
self-contained index.html (images embedded as data URIs, CSS inline: the page fetches nothing).

Layout written::

    report/
      index.html                    the dashboard page (template: dashboards/, packaged)
      report.md                     all tables, problems and plot links in one Markdown file
      tables/<name>.{md,csv,tex}    best_aux_delay, per_aux_delay, normalized_scores, references
      plots/*.png                   learning curves, sample efficiency, diagnostics, and where
                                    a series has two delays or more, Δτ_best vs Δ and heat-maps

The directory is built beside the old one and swapped in, so a failed build leaves the previous
report intact. The page fits a window of 1,400 px: wide tables are shown in parts
(``table_parts``), and each figure at its own pixel size (plots.py draws them for that width).
"""

from __future__ import annotations

import base64
import dataclasses
import datetime as _dt
import html
import math
import os
import shutil
import string
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import pandas as pd

from adrl.provenance import provenance
from adrl.report import plots
from adrl.report.analysis import Analysis, analyze
from adrl.report.load import (
    GROUP,
    SELECTIONS,
    GroupKey,
    Reference,
    ReportError,
    find_reference,
    group_key,
    load_sweep,
    paper_references,
    trial_summary,
)
from adrl.report.tables import (
    RENDERERS,
    Rendered,
    to_csv,
    to_latex,
    to_markdown,
)
from adrl.results import RESULTS_FILE, about_seeds, answer_text, figure, figures

REPORT_DIR = "report"
# The page's template and stylesheet are package data (a wheel install has them). They are
# copies of the top-level dashboards/ (the files to edit; `make sync-data` copies them here and
# tests/test_package_data.py fails when the two differ).
TEMPLATE_DIR = resources.files("adrl") / "data" / "dashboards"
TITLES = {
    "best_aux_delay": "Best auxiliary delay per group",
    "per_aux_delay": "Every Δτ candidate",
    "normalized_scores": "Normalized scores (methods × envs)",
    "references": "Normalization references",
    "robustness": "Robustness to random delays",
}
NOTES = {
    "best_aux_delay": "A seed's score is the mean of its last evaluations (the sweep's score "
    "window; by default those in the last 10 % of the budget). "
    "Δτ_best has the highest IQM over completed seeds (exact ties → smaller Δτ), or, where "
    "the sweep raced, the race's best. "
    "`relative` is (Ret_best − Ret_0)/(Ret_0 − Ret_rand); `P(beats Δτ=0)` is the probability "
    "that a seed of Δτ_best scores above a seed of Δτ=0; `tied with` lists every candidate not "
    "shown worse than Δτ_best — paired on seeds, one-sided t-tests with Holm over the "
    "candidates at 1 − confidence, the race's own verdicts where it raced (the rule of the "
    "answer card, adrl.compare): the data cannot tell them apart (add seeds), so Δτ_best is "
    "decisive only when it is empty.",
    "per_aux_delay": "Scores over COMPLETE trials only; pruned trials are counted with the step "
    "at which they stopped.",
    "normalized_scores": "Ret_nor = (Ret − Ret_rand)/(Ret_df − Ret_rand), mean ± std over seeds; "
    "AD algorithms at their Δτ_best. Each row names its reference and its budget. `best` is "
    "the method with the highest IQM over seeds; `tied with` lists every method not shown "
    "worse than it on the seeds both ran (the rule of `tied with` above): the data cannot rank "
    "them (add seeds), so a best method is shown ahead only of the methods it is not tied "
    "with.",
    "robustness": "Every COMPLETE seed evaluated both ways (eval_delay: random): under the "
    "constant delay Δ and under random delays (Δ with probability 0.9, else uniform in [1, Δ], "
    "the paper's stochastic-delay setting). Mean ± std over seeds of the final score; `change` "
    "is random − constant.",
    "references": "`spec@T`: the sweep spec's `references:` (the end it left out shipped, or "
    "the random policy's return measured by the sweep), the numbers the race's ε came from. "
    "`measured@T`: this sweep's random and delay-free runs at budget T. "
    "`solver@T`: a toy's exact references, the uniform-random and the optimal Δ-delayed "
    "expected evaluation returns (in the Ret_df column), so 1.0 means the best any delayed "
    "agent can do. "
    "`paper@1000000`: the paper's published 1M-step references (adrl/data).",
}


ANSWER_NOTE = (
    "The sweep's race: at each look every candidate is compared with the leader, paired on "
    "seeds, by one-sided t-tests (Holm's step-down over the candidates; one variance pooled "
    "over the look's candidates where their spreads are alike), at levels that spend "
    "1 − confidence over the looks the race can take. A candidate is worse when it trails the "
    "leader by more than ε with confidence, as good (within ε) when it is shown within ε, and "
    "as good as far as the seeds can tell (not separable) otherwise; where nothing is shown "
    "worse than the highest score, no Δτ is shown better yet. The seeds that would decide an "
    "open comparison are paired seeds in all, at its current difference and spread (none are "
    "named where no number would: a difference that sits at ε). The difference is best − "
    "candidate in score units, with the one-sided bounds it was tested at. Spend counts env "
    "steps against every candidate trained on every seed for the whole budget. Every figure "
    "has three significant digits of the largest figure it is shown with.")


def answer_card(ans: dict[str, Any]) -> tuple[str, list[str]]:
    """A race answer as (sentence, evidence lines): the answer sentence
    (:func:`adrl.results.answer_text`, the sweep's own words) and, per other candidate, its
    verdict with its difference, bounds and paired seeds, figures by one precision rule.

    An answer written before the evidence was recorded gives its stored line and no evidence.
    """
    line = str(ans["line"])
    evidence = ans.get("evidence")
    if not evidence:
        return line, []

    def fmt(c: Any) -> str:
        return "-" if c is None else str(c)

    head = answer_text(line.partition(": ")[0], ans)
    eps = figure(float(ans.get("epsilon", 0.0)))
    words = {"equivalent": f"as good (within ε = {eps})",
             "not separable": "as good as far as the seeds can tell (not separable)",
             "worse": "worse", "failed": "failed"}
    lines = []
    for verdict in ("equivalent", "not separable", "worse", "failed"):
        for cand, ev in evidence.items():
            if ev.get("verdict") != verdict:
                continue
            if verdict == "failed":
                lines.append(f"Δτ = {cand}: failed (no score)")
                continue
            diff = ev.get("diff")
            if diff is None:
                lines.append(f"Δτ = {cand}: {words[verdict]}")
                continue
            d, lo, hi = figures(diff, -math.inf if ev.get("lo") is None else ev["lo"],
                                math.inf if ev.get("hi") is None else ev["hi"])
            text = (f"Δτ = {cand}: {words[verdict]} — trails Δτ = {ev['vs']} by {d} "
                    f"[{lo}, {hi}] on {ev['seeds']} paired seeds")
            need = ev.get("seeds_needed")
            if verdict == "not separable" and need is not None:
                text += f"; {about_seeds(int(need))} paired seeds in all would decide it"
            lines.append(text)
    conf = ans.get("confirm")
    if conf:  # the winner's curse, measured on seeds the race never saw
        gain, lo, hi, in_race = figures(
            conf["gain"], -math.inf if conf.get("lo") is None else conf["lo"],
            math.inf if conf.get("hi") is None else conf["hi"], conf.get("in_race_gain"))
        text = (f"confirmed on {len(conf['seeds'])} fresh seeds: Δτ = {fmt(conf['best'])} "
                f"beats Δτ = {fmt(conf['reference'])} by {gain} [{lo}, {hi}]")
        if conf.get("in_race_gain") is not None:
            text += f" (in the race: {in_race} on {conf['in_race_seeds']} seeds)"
        lines.append(text)
    return head, lines


@dataclass
class Report:
    """What ``build_report`` wrote.

    Attributes:
        out_dir: the report directory.
        problems: messages about input that was skipped (the report still rendered).
        tables: rendered tables by name.
        plots: PNG paths.
        html: path of index.html (None only before the build has finished).
        answers: the race's one-line answer per group, if the sweep raced.
    """

    out_dir: Path
    problems: list[str] = field(default_factory=list)
    tables: dict[str, Rendered] = field(default_factory=dict)
    plots: list[Path] = field(default_factory=list)
    html: Path | None = None
    answers: list[str] = field(default_factory=list)


def analyze_sweep(
    sweep_dir: str | Path, *, selection: str = "final", seed: int = 0, n_boot: int = 2000,
    confidence: float = 0.95,
) -> tuple[pd.DataFrame, Analysis, dict[GroupKey, Reference | None]]:
    """Load and analyze a sweep without writing anything.

    Returns:
        (results table, analysis, reference per group key).

    Raises:
        ReportError: see ``load.load_sweep``; also a bad ``n_boot`` or ``confidence``.
    """
    if n_boot < 1:
        raise ReportError(f"n_boot={n_boot} must be >= 1")
    if not 0.0 < confidence < 1.0:
        raise ReportError(f"confidence={confidence} must be in (0, 1)")
    data = load_sweep(sweep_dir)
    trials, trial_problems = trial_summary(data.table, data.window)
    paper = paper_references()
    a = analyze(trials, paper, selection=selection, seed=seed, n_boot=n_boot,
                confidence=confidence, answers=data.answers, stored=data.references)
    a.problems[:0] = [*data.problems, *trial_problems]
    a = dataclasses.replace(a, answers=dict(data.answers or {}), window=data.window)
    keys = [group_key(k) for k in trials.groupby(list(GROUP)).groups]
    refs = {k: find_reference(trials, paper, k[0], k[2], k[4], delay=k[1],
                              stored=data.references) for k in keys}
    return data.table, a, refs


def build_report(
    sweep_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    selection: str = "final",
    seed: int = 0,
    n_boot: int = 2000,
    confidence: float = 0.95,
    make_plots: bool = True,
) -> Report:
    """Write the report of one sweep (default ``SWEEP_DIR/report``).

    Args:
        sweep_dir: a directory holding ``results.parquet``.
        out_dir: where to write; replaced as a whole.
        selection: choose Δτ_best by the "final" evaluation or by "auc" (sample efficiency).
        seed: bootstrap seed (reports are reproducible).
        n_boot: bootstrap replicates per interval.
        confidence: interval mass.
        make_plots: skip the PNGs (and the figures section) when False.

    Raises:
        ReportError: no sweep, unreadable or malformed table (nothing is written).
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection={selection!r} must be one of {SELECTIONS}")
    sweep_dir = Path(sweep_dir)
    table, a, refs = analyze_sweep(sweep_dir, selection=selection, seed=seed, n_boot=n_boot,
                                   confidence=confidence)
    out = Path(out_dir) if out_dir is not None else sweep_dir / REPORT_DIR
    tmp = out.with_name(f".{out.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "tables").mkdir(parents=True)
    report = Report(out, list(a.problems),
                    answers=[answer_card(ans)[0] for ans in a.answers.values()])
    for name, render in RENDERERS.items():
        t = render(a)
        report.tables[name] = t
        (tmp / "tables" / f"{name}.md").write_text(to_markdown(t))
        (tmp / "tables" / f"{name}.csv").write_text(to_csv(t))
        (tmp / "tables" / f"{name}.tex").write_text(to_latex(t, TITLES[name]))
    plot_paths = plots.all_plots(table, a, refs, tmp / "plots") if make_plots else []
    prov = sweep_provenance(sweep_dir, table)
    (tmp / "report.md").write_text(render_markdown(a, report.tables, plot_paths, prov, tmp))
    (tmp / "index.html").write_text(render_html(a, report.tables, plot_paths, prov))
    _swap_in(tmp, out)
    report.plots = [out / p.relative_to(tmp) for p in plot_paths]
    report.html = out / "index.html"
    return report


def _swap_in(tmp: Path, out: Path) -> None:
    old = out.with_name(f".{out.name}.old{os.getpid()}")
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def sweep_provenance(sweep_dir: Path, table: pd.DataFrame) -> dict[str, object]:
    """What the page says about where the numbers came from.

    From the table: sweep names, adrl versions, git commits, trial counts. From the sweep
    directory: the table's modification time and any top-level spec files (*.yaml, *.yml,
    *.json, up to 20 kB each). From this process: the report builder's own provenance.
    """
    results = sweep_dir / RESULTS_FILE
    mtime = _dt.datetime.fromtimestamp(results.stat().st_mtime, _dt.timezone.utc)
    specs: dict[str, str] = {}
    for pattern in ("*.yaml", "*.yml", "*.json"):
        for p in sorted(sweep_dir.glob(pattern)):
            if p.is_file() and p.stat().st_size <= 20_000 and len(specs) < 8:
                specs[p.name] = p.read_text(errors="replace")

    def uniq(col: str) -> str:
        vals = sorted({str(v) for v in table[col].dropna() if str(v)})
        return ", ".join(vals) if vals else "(not recorded)"

    return {
        "sweep": uniq("sweep"),
        "sweep_dir": str(sweep_dir.resolve()),
        "adrl_version": uniq("adrl_version"),
        "git_commit": uniq("git_commit"),
        "trials": int(table["trial_id"].nunique()),
        "evaluations": len(table),
        "states": ", ".join(f"{s} {n}" for s, n in
                            table.groupby("trial_id")["trial_state"].last().value_counts()
                            .sort_index().items()),
        "results_modified_utc": mtime.isoformat(timespec="seconds"),
        "report": provenance(),
        "specs": specs,
    }


def render_markdown(
    a: Analysis, tables: dict[str, Rendered], plot_paths: list[Path],
    prov: dict[str, object], root: Path,
) -> str:
    """The whole report as one Markdown document."""
    out = [f"# Sweep report: {prov['sweep']}", "",
           f"Selection: Δτ_best by **{a.selection}** score; intervals: {a.confidence:.0%} "
           "stratified bootstrap of the IQM over seeds.", ""]
    if a.answers:
        out += ["## Answer", ""]
        for ans in a.answers.values():
            head, lines = answer_card(ans)
            out += [f"- **{head}**", *[f"  - {x}" for x in lines]]  # the sentence once
        out += ["", ANSWER_NOTE, ""]
    if a.problems:
        out += ["## Problems", "", *[f"- {p}" for p in a.problems], ""]
    for name, t in tables.items():
        if not t.rows:
            continue  # an empty section says nothing
        out += [f"## {TITLES[name]}", "", NOTES[name], "", to_markdown(t)]
    if plot_paths:
        out += ["## Figures", ""]
        out += [f"![{p.stem}]({p.relative_to(root).as_posix()})" for p in plot_paths]
        out.append("")
    out += ["## Provenance", ""]
    out += [f"- {k}: {v}" for k, v in prov.items() if k not in ("report", "specs")]
    return "\n".join(out) + "\n"


# The page's tables fit a window of 1,400 px. A table wider than TABLE_PX shows its rarely read
# columns (LATER) in a second table below the first, and is split further by columns where a
# part is still wider, each part repeating the columns that name a row (ROW_KEYS). Widths are
# estimated from the text (CHAR_PX a character of the tables' font, CELL_PX of padding a
# cell); headers wrap at spaces, and so do the list and prose columns (WRAP, or a cell over
# WRAP_CHARS). Markdown, CSV and LaTeX keep every table whole.
ROW_KEYS = ("env", "Δ", "p", "algo", "budget", "Δτ")
LATER = {
    "best_aux_delay": ("runner-up", "race: plausible", "decisive", "spend", "scale",
                       "reference"),
    "normalized_scores": ("Ret_df", "Ret_rand", "reference"),
}
WRAP = ("tied with", "race: plausible", "best", "source")
WRAP_CHARS = 24
WRAP_MIN_CHARS = 12
TABLE_PX = 1250
CHAR_PX = 7.5
CELL_PX = 20


def _wraps(t: Rendered, j: int) -> bool:
    return t.headers[j] in WRAP or any(len(r[j]) > WRAP_CHARS for r in t.rows)


def _column_px(t: Rendered, j: int) -> float:
    """The narrowest a column can be laid out: its longest word where it wraps (at least
    WRAP_MIN_CHARS), its longest cell where it does not; a header's longest word."""
    head = max(len(w) for w in t.headers[j].split() or [""])
    if _wraps(t, j):
        cells = max([WRAP_MIN_CHARS, *(len(w) for r in t.rows for w in r[j].split())])
    else:
        cells = max((len(r[j]) for r in t.rows), default=0)
    return max(head, cells) * CHAR_PX + CELL_PX


def table_parts(t: Rendered, width_px: float = TABLE_PX) -> list[list[int]]:
    """The column indices of each part a table is shown in, each starting with the row keys:
    the whole table where it fits in ``width_px``; else a first part of the most read columns
    that fit, then the columns left over and LATER, packed in order into as few parts as fit."""
    n_keys = 0
    while n_keys < len(t.headers) and t.headers[n_keys] in ROW_KEYS:
        n_keys += 1
    keys = list(range(n_keys))
    later = [j for j in range(n_keys, len(t.headers)) if t.headers[j] in LATER.get(t.name, ())]
    first = [j for j in range(n_keys, len(t.headers)) if j not in later]
    widths = {j: _column_px(t, j) for j in range(len(t.headers))}
    if sum(widths.values()) <= width_px:
        return [list(range(len(t.headers)))]  # it fits whole
    parts: list[list[int]] = []
    part = list(keys)
    for k, j in enumerate(first + later):
        full = sum(widths[i] for i in part) + widths[j] > width_px
        later_starts = k == len(first) and not parts  # the first part never takes LATER
        if len(part) > n_keys and (full or later_starts):
            parts.append(part)
            part = list(keys)
        part.append(j)
    if len(part) > n_keys:
        parts.append(part)
    return parts or [keys]


def _html_table(t: Rendered, columns: list[int] | None = None, suffix: str = "") -> str:
    if not t.rows:
        return '<p class="empty">(no rows)</p>'
    cols = list(range(len(t.headers))) if columns is None else columns
    wrap = {j for j in cols if _wraps(t, j)}

    def cell(tag: str, j: int, text: str) -> str:
        cls = ' class="wrap"' if j in wrap else ""
        return f"<{tag}{cls}>{html.escape(text)}</{tag}>"

    head = "".join(cell("th", j, t.headers[j]) for j in cols)
    body = "\n".join("<tr>" + "".join(cell("td", j, row[j]) for j in cols) + "</tr>"
                     for row in t.rows)
    return (f'<table class="data" id="table-{t.name}{suffix}">\n<thead><tr>{head}</tr></thead>\n'
            f"<tbody>\n{body}\n</tbody></table>")


def _html_tables(t: Rendered) -> str:
    """A table as the page shows it: its parts one below the other (see ``table_parts``)."""
    parts = table_parts(t) if t.rows else [list(range(len(t.headers)))]
    out = [f'<div class="scroll">{_html_table(t, parts[0])}</div>']
    for k, columns in enumerate(parts[1:], start=2):
        out.append(f'<p class="more">More columns of these rows ({k} of {len(parts)}):</p>'
                   f'<div class="scroll">{_html_table(t, columns, f"-{k}")}</div>')
    return "".join(out)


def _png_size(data: bytes) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise ValueError("not a PNG")
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def render_html(
    a: Analysis, tables: dict[str, Rendered], plot_paths: list[Path], prov: dict[str, object]
) -> str:
    """index.html from the packaged ``report.html`` + ``report.css``, every image inlined."""
    template = string.Template((TEMPLATE_DIR / "report.html").read_text())
    css = (TEMPLATE_DIR / "report.css").read_text()
    problems = ""
    if a.problems:
        items = "".join(f"<li>{html.escape(p)}</li>" for p in a.problems)
        problems = f'<section id="problems"><h2>Problems</h2><ul>{items}</ul></section>'
    answers = ""
    if a.answers:
        cards = ""
        for ans in a.answers.values():
            head, lines = answer_card(ans)
            items = "".join(f"<li>{html.escape(x)}</li>" for x in lines)
            cards += (f'<div class="card"><p><strong>{html.escape(head)}</strong></p>'
                      + (f"<ul>{items}</ul>" if lines else "") + "</div>")
        answers = (f'<section id="answer"><h2>Answer</h2>{cards}'
                   f'<p class="note">{html.escape(ANSWER_NOTE)}</p></section>')
    sections = []
    for name, t in tables.items():
        if not t.rows:
            continue  # an empty section says nothing
        sections.append(f'<section id="{name}"><h2>{html.escape(TITLES[name])}</h2>'
                        f'<p class="note">{html.escape(NOTES[name].replace("`", ""))}</p>'
                        f"{_html_tables(t)}</section>")
    figures = []
    for p in plot_paths:
        raw = p.read_bytes()
        # Drawn at its own size (never stretched), narrower only where the window is.
        w, h = _png_size(raw)
        data = base64.b64encode(raw).decode("ascii")
        figures.append(f'<figure><img alt="{html.escape(p.stem)}" width="{w}" height="{h}" '
                       f'src="data:image/png;base64,{data}"><figcaption>'
                       f"{html.escape(p.name)}</figcaption></figure>")
    report_prov = prov["report"]
    assert isinstance(report_prov, dict)
    rows = [(k, str(v)) for k, v in prov.items() if k not in ("report", "specs")]
    rows += [("report built", str(report_prov.get("created_utc"))),
             ("report builder commit", str(report_prov.get("git_commit"))),
             ("versions", ", ".join(f"{k} {v}" for k, v in report_prov["versions"].items())),
             ("python", str(report_prov.get("python")))]
    prov_html = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in rows)
    specs = prov["specs"]
    assert isinstance(specs, dict)
    spec_html = "".join(f"<details><summary>{html.escape(n)}</summary><pre>{html.escape(s)}"
                        "</pre></details>" for n, s in specs.items()) or "<p>(no spec files in "\
        "the sweep directory)</p>"
    return template.substitute(
        title=html.escape(f"adrl sweep report: {prov['sweep']}"),
        css=css,
        summary=html.escape(f"{prov['trials']} trials, {prov['evaluations']} evaluations "
                            f"({prov['states']}); Δτ_best by {a.selection} score; "
                            f"{a.confidence:.0%} stratified-bootstrap intervals of the IQM."),
        answers=answers,
        problems=problems,
        tables="\n".join(sections),
        figures="\n".join(figures) or "<p>(no figures)</p>",
        provenance=prov_html,
        specs=spec_html,
    )
