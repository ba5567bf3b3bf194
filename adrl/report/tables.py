"""The report's tables rendered: Markdown, LaTeX and CSV from :mod:`adrl.report.analysis`.

Each renderer turns one of :class:`~adrl.report.analysis.Analysis`'s numeric tables into a
:class:`Rendered` (headers, rows of strings, the numeric frame for CSV); :func:`to_markdown`,
:func:`to_latex` and :func:`to_csv` write it out. Numbers are printed by the one precision rule
(:func:`adrl.results.figure`). ``normalized_scores`` is shown wide, methods × envs (the paper's
Table 2 view): method columns in the paper's order (A-SAC, DC/AC, DIDA, BPQL, AD-SAC), then the
others (:func:`adrl.algos.method_order`), and the best method with every method the data cannot
separate from it (:func:`adrl.report.analysis.method_ranking`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import pandas as pd

from adrl.algos import method_order
from adrl.report.analysis import Analysis, method_ranking
from adrl.results import figure, figures
from adrl.results import group_key as results_group_key


@dataclass(frozen=True)
class Rendered:
    """A table ready to print: Markdown headers, LaTeX headers, string cells, numeric CSV."""

    name: str
    headers: list[str]
    tex_headers: list[str]
    rows: list[list[str]]
    csv: pd.DataFrame


DASH = "—"


def fmt(x: object) -> str:
    """A number by the one precision rule (:func:`adrl.results.figure`); NaN/NA an em dash."""
    return figure(x)


def fmt_pm(mean: object, std: object) -> str:
    """``mean ± std``, both with the decimals of the larger (:func:`adrl.results.figures`)."""
    m, s = figures(mean, std)
    return DASH if m == DASH else f"{m} ± {s}"


def fmt_ci(center: object, lo: object, hi: object) -> str:
    """``iqm [lo, hi]``, all three with the same decimals (:func:`adrl.results.figures`)."""
    c, lo_, hi_ = figures(center, lo, hi)
    return DASH if c == DASH else f"{c} [{lo_}, {hi_}]"


def _noise(p: object) -> str:
    return f"{float(p):g}"  # type: ignore[arg-type]


def render_best(a: Analysis) -> Rendered:
    """``best_aux_delay`` for display."""
    pct = f"{a.confidence:.0%}"
    headers = ["env", "Δ", "p", "algo", "budget", "Δτ_best", "score (mean ± std)",
               f"IQM [{pct} CI]", "relative", "P(beats Δτ=0)", "seeds", "runner-up",
               "tied with", "race: plausible", "decisive", "spend", "scale", "reference"]
    tex = ["env", r"$\Delta$", "$p$", "algo", "budget", r"$\Delta^\tau_{best}$", "score",
           rf"IQM [{pct.replace('%', chr(92) + '%')} CI]", "relative",
           r"P(beats $\Delta^\tau{=}0$)", "seeds", "runner-up", "tied with",
           "race: plausible", "decisive", "spend", "scale", "reference"]
    rows = []
    for _, r in a.best_aux_delay.iterrows():
        ans = a.answers.get(results_group_key(str(r["env"]), int(r["delay"]),
                                              float(r["noise"]), str(r["algo"])))
        race = [DASH, DASH, DASH] if ans is None else [
            ", ".join("-" if c is None else str(c) for c in ans["plausible"])
            + f" ({100 * float(ans['confidence']):g} %)",
            "yes" if ans["decisive"] else "no", f"{100 * float(ans['spend']):.0f} %"]
        runner = DASH if r["runner_up"] is pd.NA else (
            f"{int(r['runner_up'])} [{', '.join(figures(r['runner_up_lo'], r['runner_up_hi']))}]")
        rows.append([str(r["env"]), str(r["delay"]), _noise(r["noise"]), str(r["algo"]),
                     str(r["total_steps"]), str(r["aux_delay_best"]),
                     fmt_pm(r["score_mean"], r["score_std"]),
                     fmt_ci(r["iqm"], r["iqm_lo"], r["iqm_hi"]), fmt(r["relative_score"]),
                     fmt(r["p_beats_zero"]), str(r["n_seeds"]), runner,
                     str(r["tied_with"]).replace(" ", ", "), *race, str(r["scale"]),
                     str(r["reference"])])
    return Rendered("best_aux_delay", headers, tex, rows, a.best_aux_delay)


def render_per_aux(a: Analysis) -> Rendered:
    """``per_aux_delay`` for display."""
    pct = f"{a.confidence:.0%}"
    headers = ["env", "Δ", "p", "algo", "budget", "Δτ", "score (mean ± std)",
               f"IQM [{pct} CI]", "seeds", "pruned (at step)", "running", "failed", "best",
               "scale"]
    tex = ["env", r"$\Delta$", "$p$", "algo", "budget", r"$\Delta^\tau$", "score",
           rf"IQM [{pct.replace('%', chr(92) + '%')} CI]", "seeds", "pruned (at step)",
           "running", "failed", "best", "scale"]
    rows = []
    for _, r in a.per_aux_delay.iterrows():
        pruned = str(r["n_pruned"]) + (f" ({r['pruned_at'].replace(' ', ', ')})"
                                       if r["n_pruned"] else "")
        rows.append([str(r["env"]), str(r["delay"]), _noise(r["noise"]), str(r["algo"]),
                     str(r["total_steps"]), str(r["aux_delay"]),
                     fmt_pm(r["score_mean"], r["score_std"]),
                     fmt_ci(r["iqm"], r["iqm_lo"], r["iqm_hi"]), str(r["n_seeds"]), pruned,
                     str(r["n_running"]), str(r["n_failed"]), "best" if r["is_best"] else "",
                     str(r["scale"])])
    return Rendered("per_aux_delay", headers, tex, rows, a.per_aux_delay)


def render_robustness(a: Analysis) -> Rendered:
    """``robustness``: each method and Δτ evaluated under constant and random delays."""
    headers = ["env", "Δ", "p", "algo", "budget", "Δτ", "seeds", "constant delay",
               "random delay", "change", "scale"]
    tex = ["env", r"$\Delta$", "$p$", "algo", "budget", r"$\Delta^\tau$", "seeds", "constant",
           "random", "change", "scale"]
    rows = []
    for _, r in a.robustness.iterrows():
        aux = DASH if pd.isna(r["aux_delay"]) else str(int(r["aux_delay"]))
        rows.append([str(r["env"]), str(r["delay"]), _noise(r["noise"]), str(r["algo"]),
                     str(r["total_steps"]), aux, str(r["n_seeds"]),
                     fmt_pm(r["constant_mean"], r["constant_std"]),
                     fmt_pm(r["random_mean"], r["random_std"]), fmt(r["change"]),
                     str(r["scale"])])
    return Rendered("robustness", headers, tex, rows, a.robustness)


def _ranking_cell(rows: pd.DataFrame, alpha: float = 0.05) -> str:
    if len(rows) < 2:
        return DASH  # one method: nothing compared
    best, tied = method_ranking(rows, alpha)
    if not best:
        return DASH
    if len(tied) == len(rows) - 1:
        return f"{best}, tied with all others"
    return f"{best}, tied with {', '.join(tied)}" if tied else f"{best}, ahead of every other"


def render_normalized(a: Analysis) -> Rendered:
    """``normalized_scores`` wide: one row per (env, p, Δ, budget), one column per method, and
    the best method with every method the data cannot separate from it."""
    long = a.normalized_scores
    methods = method_order(long["algo"])  # the paper's columns first (adrl.algos)
    headers = ["env", "p", "Δ", "budget", "Ret_df", "Ret_rand", "reference", *methods, "best"]
    tex = ["env", "$p$", r"$\Delta$", "budget", r"Ret$_{df}$", r"Ret$_{rand}$", "reference",
           *methods, "best"]
    rows = []
    keys = ["env", "noise", "delay", "total_steps"]
    for key, g in long.groupby(keys, sort=True):
        first = g.iloc[0]
        cells = [str(key[0]), _noise(key[1]), str(key[2]), str(key[3]), fmt(first["ret_df"]),
                 fmt(first["ret_rand"]), str(first["reference"])]
        by = {r["algo"]: r for _, r in g.iterrows()}
        for m in methods:
            if m not in by:
                cells.append(DASH)
                continue
            r = by[m]
            tag = "" if r["aux_delay"] is pd.NA else f" (Δτ={int(r['aux_delay'])})"
            cells.append(fmt_pm(r["score_mean"], r["score_std"]) + tag)
        cells.append(_ranking_cell(g, 1.0 - a.confidence))
        rows.append(cells)
    return Rendered("normalized_scores", headers, tex, rows, long)


def render_references(a: Analysis) -> Rendered:
    """The normalization references each (env, p, budget) used."""
    headers = ["env", "p", "budget", "Ret_rand", "Ret_df", "reference", "source"]
    tex = ["env", "$p$", "budget", r"Ret$_{rand}$", r"Ret$_{df}$", "reference", "source"]
    rows = [[str(r["env"]), _noise(r["noise"]), str(r["total_steps"]), fmt(r["ret_rand"]),
             fmt(r["ret_df"]), str(r["reference"]), str(r["detail"])]
            for _, r in a.references.iterrows()]
    return Rendered("references", headers, tex, rows, a.references)


def to_markdown(t: Rendered) -> str:
    """A GitHub-flavoured pipe table (``|`` in cells escaped); a note when there are no rows."""
    if not t.rows:
        return "_(no rows)_\n"

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", r"\|") for c in cells) + " |"

    out = [line(t.headers), "|" + "|".join("---" for _ in t.headers) + "|"]
    out += [line(r) for r in t.rows]
    return "\n".join(out) + "\n"


_TEX_ESCAPES = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                "^": r"\textasciicircum{}"}
_TEX_SYMBOLS = {"±": r"$\pm$", DASH: "--", "Δτ": r"$\Delta^\tau$", "Δ": r"$\Delta$"}


def tex_cell(text: str) -> str:
    """Escape LaTeX specials, then map the few Unicode symbols the tables use."""
    out = "".join(_TEX_ESCAPES.get(ch, ch) for ch in text)
    for sym, tex in _TEX_SYMBOLS.items():
        out = out.replace(sym, tex)
    return out


def to_latex(t: Rendered, caption: str = "") -> str:
    """A booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), first column left-aligned."""
    spec = "l" * min(4, len(t.headers)) + "r" * max(0, len(t.headers) - 4)
    out = [f"% {caption}" if caption else f"% adrl report table {t.name}",
           rf"\begin{{tabular}}{{{spec}}}", r"\toprule", " & ".join(t.tex_headers) + r" \\",
           r"\midrule"]
    out += [" & ".join(tex_cell(c) for c in r) + r" \\" for r in t.rows]
    out += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def to_csv(t: Rendered) -> str:
    """The numeric table (not the formatted strings), for other tools."""
    return str(t.csv.to_csv(index=False))


RENDERERS: dict[str, Callable[[Analysis], Rendered]] = {
    "best_aux_delay": render_best,
    "per_aux_delay": render_per_aux,
    "normalized_scores": render_normalized,
    "references": render_references,
    "robustness": render_robustness,
}
