"""Build ``SWEEP_DIR/report/``: load → analyze → tables (md, csv, tex) and plots → report.md and a
self-contained index.html (images embedded as data URIs, CSS inline: the page fetches nothing).

Layout written::

    report/
      index.html                    the dashboard page (template: dashboards/, packaged)
      report.md                     all tables, problems and plot links in one Markdown file
      tables/<name>.{md,csv,tex}    best_aux_delay, per_aux_delay, normalized_scores, references
      plots/*.png                   learning curves, sample efficiency, Δτ_best vs Δ, heat-maps

The directory is built beside the old one and swapped in, so a failed build leaves the previous
report intact.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime as _dt
import html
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
    Analysis,
    Rendered,
    analyze,
    to_csv,
    to_latex,
    to_markdown,
)
from adrl.results import RESULTS_FILE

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
    "leader by more than ε with confidence, equivalent when it is shown within ε, and not "
    "separable otherwise; the answer is decisive when nothing is left not separable. The "
    "difference is best − candidate in score units, with the one-sided bounds it was tested "
    "at. Spend counts env steps against every candidate trained on every seed for the whole "
    "budget.")


def answer_card(ans: dict[str, Any]) -> tuple[str, list[str]]:
    """A race answer as (headline, evidence lines): "use Δτ = X" and, per other candidate,
    equivalent / not separable / worse with its difference, bounds and seeds.

    An answer written before the evidence was recorded gives its one line and no evidence.
    """
    line = str(ans["line"])
    evidence = ans.get("evidence")
    if not evidence:
        return line, []
    def fmt(c: Any) -> str:
        return "-" if c is None else str(c)

    label = line.partition(": ")[0]
    others = ", ".join(fmt(c) for c in ans.get("not_separable", []))
    head = f"{label}: use Δτ={fmt(ans['best'])}" + (f" or {others} (not separable)"
                                                     if others else "")
    eps = float(ans.get("epsilon", 0.0))
    words = {"equivalent": f"equivalent within ε={eps:g}", "not separable": "not separable",
             "worse": "worse", "failed": "failed"}
    lines = []
    for verdict in ("equivalent", "not separable", "worse", "failed"):
        for cand, ev in evidence.items():
            if ev.get("verdict") != verdict:
                continue
            if verdict == "failed":
                lines.append(f"Δτ={cand}: failed (no score)")
                continue
            lo = "−∞" if ev.get("lo") is None else f"{ev['lo']:.4g}"
            hi = "∞" if ev.get("hi") is None else f"{ev['hi']:.4g}"
            diff = ev.get("diff")
            text = (f"Δτ={cand}: {words[verdict]} — trails Δτ={ev['vs']} by "
                    f"{diff:.4g} [{lo}, {hi}] on {ev['seeds']} paired seeds"
                    if diff is not None else f"Δτ={cand}: {words[verdict]}")
            need = ev.get("seeds_needed")
            if verdict == "not separable":
                text += ("; no number of seeds would separate them" if need is None
                         else f"; about {need} paired seeds in all would close it")
            lines.append(text)
    conf = ans.get("confirm")
    if conf:  # the winner's curse, measured on seeds the race never saw
        lo = "−∞" if conf.get("lo") is None else f"{conf['lo']:.4g}"
        hi = "∞" if conf.get("hi") is None else f"{conf['hi']:.4g}"
        text = (f"confirmed on {len(conf['seeds'])} fresh seeds: Δτ={fmt(conf['best'])} "
                f"beats Δτ={fmt(conf['reference'])} by {conf['gain']:.4g} [{lo}, {hi}]")
        if conf.get("in_race_gain") is not None:
            text += (f" (in the race: {conf['in_race_gain']:.4g} on {conf['in_race_seeds']} "
                     "seeds)")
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
    report = Report(out, list(a.problems), answers=[ans["line"] for ans in a.answers.values()])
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
            out += [f"- **{head}**", *[f"  - {x}" for x in lines]]
            if lines:
                out += [f"  - {ans['line']}"]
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


def _html_table(t: Rendered) -> str:
    if not t.rows:
        return '<p class="empty">(no rows)</p>'
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.headers)
    body = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in t.rows)
    return (f'<table class="data" id="table-{t.name}">\n<thead><tr>{head}</tr></thead>\n'
            f"<tbody>\n{body}\n</tbody></table>")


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
                      + (f"<ul>{items}</ul><p class=\"line\">{html.escape(ans['line'])}</p>"
                         if lines else "") + "</div>")
        answers = (f'<section id="answer"><h2>Answer</h2>{cards}'
                   f'<p class="note">{html.escape(ANSWER_NOTE)}</p></section>')
    sections = []
    for name, t in tables.items():
        if not t.rows:
            continue  # an empty section says nothing
        sections.append(f'<section id="{name}"><h2>{html.escape(TITLES[name])}</h2>'
                        f'<p class="note">{html.escape(NOTES[name].replace("`", ""))}</p>'
                        f'<div class="scroll">{_html_table(t)}</div></section>')
    figures = []
    for p in plot_paths:
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        figures.append(f'<figure><img alt="{html.escape(p.stem)}" '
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
