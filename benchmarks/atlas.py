"""The atlas: a fixed list of sweeps (atlas/cells.yaml), their stored results, docs/atlas.md.

    python benchmarks/atlas.py run [--workers N] [--only NAME]   # make atlas
    python benchmarks/atlas.py page                              # make atlas-page
    python benchmarks/atlas.py status                            # which cells are finished

``run`` runs (or resumes) each cell's ``adrl sweep`` into ``atlas/sweeps/<name>/``, one cell at a
time. A cell whose ``race.json`` holds its finished answer is skipped without starting Ray
(:func:`finished`); any other cell gets its ``adrl sweep`` command, which resumes a directory by
being run again. ``page`` writes docs/atlas.md (:func:`render_page`) and the plots of Δτ_best
against Δ (docs/img/atlas-<env>.png) from the stored results alone: no training, no Ray.

What a cell's directory keeps in git (atlas/.gitignore leaves out the rest): the results table
``results.parquet``, ``race.json``, ``sweep.json``, ``references.json`` and the write-ahead
log ``log/`` a resume rebuilds the table from. The numbers on the page come from adrl's own
readers: the report's analysis (:func:`adrl.report.analysis.analyze`) for the normalized
score and its interval, ``race.json`` for the verdicts and the spend, the tabular solver for a
toy's exact answer, and :func:`adrl.suggest.published_cells` for the published rows.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from adrl.suggest import ATLAS_FILE, atlas_csv, sweep_cells
from adrl.sweep.spec.design import TRIAL_VALUES

REPO = Path(__file__).resolve().parents[1]
CELLS_FILE = REPO / "atlas" / "cells.yaml"
SWEEPS = REPO / "atlas" / "sweeps"
PAGE = REPO / "docs" / "atlas.md"
LIBRARY = REPO / "adrl" / "data" / ATLAS_FILE  # what `adrl suggest` ships (adrl.suggest)
IMG = REPO / "docs" / "img"
CELL_KEYS = ("name", "env", "delay", "noise", "algo", "spec", "profile")
PLANNED_KEYS = ("env", "delays", "noises", "algo")
_NAME = re.compile(r"^[a-z0-9][a-z0-9.-]*$")
# A cell whose Δτ_best scores below this normalized IQM (a tenth of the way from random to
# delay-free) barely learns at its budget: every Δτ is about as bad, so its Δτ_best and
# plausible set say nothing about the task. The page marks it and the shipped library leaves
# it out (a longer budget of the task is the cure).
LEARNS = 0.1


@dataclass(frozen=True)
class Cell:
    """One sweep of the atlas: a task (env, Δ, p, algo), the spec and profile it runs with."""

    name: str
    env: str
    delay: int
    noise: float
    algo: str
    spec: str
    profile: str

    def directory(self, root: Path = SWEEPS) -> Path:
        return root / self.name

    def out(self, root: Path = SWEEPS) -> str:
        """``--out``: relative to the repository where it lies under it."""
        d = self.directory(root)
        return str(d.relative_to(REPO)) if d.is_relative_to(REPO) else str(d)

    @property
    def group(self) -> str:
        """The cell's group key in its sweep's race.json and table."""
        from adrl.results import group_key

        return group_key(self.env, self.delay, self.noise, self.algo)

    def command(self, workers: int = 1, root: Path = SWEEPS) -> list[str]:
        """The cell's ``adrl sweep`` arguments (run again, the same command resumes)."""
        return ["sweep", "--spec", self.spec, "--profile", self.profile, "--env", self.env,
                "--delay", str(self.delay), "--noise", f"{self.noise:g}", "--algo", self.algo,
                "--workers", str(workers), "--no-report", "--out", self.out(root)]


def load_cells(path: Path = CELLS_FILE) -> tuple[list[Cell], list[dict[str, Any]]]:
    """(the cells to run, the planned cells still to run) of atlas/cells.yaml.

    Raises:
        ValueError: one line naming the entry and what is wrong with it.
    """
    data = yaml.safe_load(path.read_text()) or {}
    if set(data) - {"cells", "planned"}:
        raise ValueError(f"{path.name}: unknown keys {sorted(set(data) - {'cells', 'planned'})}")
    cells: list[Cell] = []
    for i, raw in enumerate(data.get("cells") or []):
        if not isinstance(raw, dict) or set(raw) != set(CELL_KEYS):
            raise ValueError(f"{path.name}: cells[{i}] must have exactly the keys {CELL_KEYS}")
        cell = Cell(str(raw["name"]), str(raw["env"]), int(raw["delay"]), float(raw["noise"]),
                    str(raw["algo"]), str(raw["spec"]), str(raw["profile"]))
        if not _NAME.match(cell.name):
            raise ValueError(f"{path.name}: cells[{i}] name {cell.name!r} is not a plain "
                             "directory name (a-z, 0-9, '.', '-')")
        cells.append(cell)
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ValueError(f"{path.name}: cell names repeat: "
                         f"{sorted({n for n in names if names.count(n) > 1})}")
    planned = []
    for i, raw in enumerate(data.get("planned") or []):
        if not isinstance(raw, dict) or set(raw) != set(PLANNED_KEYS):
            raise ValueError(f"{path.name}: planned[{i}] must have exactly the keys "
                             f"{PLANNED_KEYS}")
        planned.append(dict(raw))
    return cells, planned


# ------------------------------------------------------------------- reading a cell's directory
def answer(cell: Cell, root: Path = SWEEPS) -> dict[str, Any] | None:
    """The cell's finished answer in its race.json (None: no race.json, or no answer yet)."""
    path = cell.directory(root) / "race.json"
    try:
        answers = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    a = answers.get(cell.group) if isinstance(answers, dict) else None
    return a if isinstance(a, dict) and a.get("best") is not None else None


def finished(cell: Cell, root: Path = SWEEPS) -> bool:
    """True when the cell's sweep is done, read from its files alone (no Ray, no training):
    race.json holds the group's answer, with its confirmation when the sweep's design asks
    for fresh seeds, and the results table is there."""
    d = cell.directory(root)
    a = answer(cell, root)
    if a is None or not (d / "results.parquet").is_file():
        return False
    try:
        identity = json.loads((d / "sweep.json").read_text()).get("identity", {})
    except (OSError, ValueError):
        return False
    if identity.get("trial_values", 1) != TRIAL_VALUES:
        return False  # trained by an adrl whose trials computed other values: re-run
    return not identity.get("confirm_seeds") or "confirm" in a


def library_csv(rows: Sequence[Row], root: Path = SWEEPS) -> str:
    """The measured rows that learn (:meth:`Row.learns`) as ``adrl suggest``'s shipped library
    (adrl/data/atlas_cells.csv), read from their sweep directories by the reader
    ``--library DIR`` uses."""
    found = [(r.cell.name, sc) for r in rows if r.learns
             for sc in sweep_cells(r.cell.directory(root))
             if (sc.env, sc.delay, sc.noise, sc.algo)
             == (r.cell.env, r.cell.delay, r.cell.noise, r.cell.algo)]
    return atlas_csv(found)


def current_identity(cell: Cell, root: Path = SWEEPS) -> dict[str, Any]:
    """The identity the cell's ``adrl sweep`` command would record now, from its spec file as
    it stands (parsed as the CLI parses it; no Ray, no training)."""
    from adrl.cli import build_parser
    from adrl.sweep.command import resolve
    from adrl.sweep.store.layout import sweep_identity

    args = build_parser().parse_args(cell.command(root=root))
    if not Path(args.spec).is_absolute():
        args.spec = str(REPO / args.spec)
    spec, _ = resolve(args)
    return json.loads(json.dumps(sweep_identity(spec, {})))  # as sweep.json stores it


def redesigned(cell: Cell, root: Path = SWEEPS) -> list[str]:
    """The identity keys the cell's spec changed since its directory's last run ([]: none, or
    no directory). A finished cell whose spec changed only a race's decisions (its ε, its
    references, its seeds, ...) is run again: the sweep replays the new design on the stored
    trials and trains only what it lacks (docs/resume.md, "Extending a sweep")."""
    try:
        stored = json.loads((cell.directory(root) / "sweep.json").read_text())["identity"]
    except (OSError, ValueError, KeyError):
        return []
    now = current_identity(cell, root)
    return sorted(k for k in set(stored) | set(now) if stored.get(k) != now.get(k))


def outdated(cell: Cell, root: Path = SWEEPS) -> int | None:
    """The trial values a cell's directory was made under, when not this adrl's (None: the
    same, or no directory)."""
    try:
        identity = json.loads((cell.directory(root) / "sweep.json").read_text())["identity"]
    except (OSError, ValueError, KeyError):
        return None
    made = int(identity.get("trial_values", 1))
    return None if made == TRIAL_VALUES else made


def cpu_seconds(table: Any) -> float:
    """The CPU seconds the cell's trials took, from the results table's ``wall_s`` (seconds
    since the trial started; a race segment starts its own clock, a resumed trial keeps its
    earlier runs'): per (candidate, seed, kind of row) in step order, the value before each
    drop of the clock and the last one, summed. A trial owns one CPU; the driver, Ray's
    start-up and the race's bookkeeping are not in it."""
    total = 0.0
    kind = table["trial_state"].astype(str).eq("CONFIRM").rename("confirm")
    aux = table["aux_delay"].astype("string").fillna("-")
    frame = table.assign(_aux=aux, _confirm=kind).sort_values("step")
    for _, g in frame.groupby(["_aux", "seed", "_confirm"]):
        wall = g["wall_s"].to_numpy(dtype=float)
        ends = [wall[i] for i in range(len(wall) - 1) if wall[i + 1] < wall[i]]
        total += float(sum(ends) + wall[-1])
    return total


# ------------------------------------------------------------------------------- the answers
def exact_answer(env: str, delay: int, noise: float, candidates: Sequence[int]
                 ) -> tuple[list[int], dict[int, float]] | None:
    """A toy's exact answer: the expected 100-step (the toy's horizon) return of the AD-VI
    operator's fixed-point policy (what AD-QL's update estimates) for each candidate Δτ, and
    the candidates that reach the best of them. None for an env that is not an adrl toy."""
    from adrl.tabular import solver
    from adrl.tabular.references import noisy
    from adrl.tabular.toys import TOYS, make_toy

    if env not in TOYS:
        return None
    toy = make_toy(env)
    mdp = noisy(toy.tabular(), noise) if noise else toy.tabular()
    horizon = int(toy.horizon)
    returns = {}
    for aux in candidates:
        pol = solver.ad_policy(mdp, delay, int(aux), kind="operator")
        v = solver.policy_value(mdp, delay, pol, gamma=1.0, horizon=horizon)
        returns[int(aux)] = solver.start_value(mdp, v)
    top = max(returns.values())
    return sorted(a for a, r in returns.items() if r >= top - 1e-6), returns


def _set(xs: Sequence[float]) -> str:
    return "{" + ", ".join(f"{x:g}" for x in xs) + "}"


def verdicts(a: dict[str, Any]) -> str:
    """Every candidate but the best, with its verdict (race.json's evidence)."""
    parts = []
    for key, ev in sorted(a.get("evidence", {}).items(), key=lambda kv: int(kv[0])):
        verdict = str(ev.get("verdict"))
        if verdict == "best":
            continue
        extra = ""
        if ev.get("seeds_needed"):
            extra = f" (≈{int(ev['seeds_needed'])} seeds)"
        parts.append(f"{key}: {verdict}{extra}")
    return "; ".join(parts) or "none"


def _confirm_text(a: dict[str, Any]) -> str:
    c = a.get("confirm")
    if not isinstance(c, dict) or c.get("gain") is None:
        return "—"
    ref = c.get("reference", 0)
    lo, hi = c.get("lo"), c.get("hi")
    bounds = "" if lo is None or hi is None else f" [{_num(lo)}, {_num(hi)}]"
    n = c.get("seeds")
    seeds = f" on {len(n) if isinstance(n, list) else n} seeds" if n is not None else ""
    return f"{_num(c['gain'])}{bounds} vs Δτ={ref}{seeds}"


def _num(x: Any) -> str:
    v = float(x)
    return "—" if not math.isfinite(v) else f"{v:.2f}"


@dataclass(frozen=True)
class Row:
    """One measured row of the page: a cell's numbers, read from its directory."""

    cell: Cell
    budget: int
    best: int
    plausible: tuple[int, ...]
    verdicts: str
    score: str
    exact: str
    exact_set: tuple[int, ...] | None
    confirm: str
    spend: str
    cpu_s: float
    normalized: float | None = None  # Δτ_best's normalized IQM (None: no score scale)

    @property
    def learns(self) -> bool:
        """False where Δτ_best scores below :data:`LEARNS` normalized (unknown: True)."""
        return self.normalized is None or self.normalized >= LEARNS


def measured_row(cell: Cell, root: Path = SWEEPS) -> Row | None:
    """The cell's row, or None while it is not finished."""
    if not finished(cell, root):
        return None
    from adrl.report.analysis import analyze
    from adrl.report.load import load_sweep, paper_references, trial_summary

    a = answer(cell, root)
    assert a is not None
    data = load_sweep(cell.directory(root))
    table = data.table
    race = table[table["trial_state"].astype(str) != "CONFIRM"]
    trials, _ = trial_summary(race, data.window)
    an = analyze(trials, paper_references(), answers=data.answers, stored=data.references)
    best = an.best_aux_delay
    best = best[(best["env"] == cell.env) & (best["delay"] == cell.delay)
                & (best["algo"] == cell.algo)]
    score, normalized = "—", None
    if len(best):
        b = best.iloc[0]
        if b["scale"] == "normalized":
            normalized = float(b["iqm"])
            score = f"{b['iqm']:.3f} [{b['iqm_lo']:.3f}, {b['iqm_hi']:.3f}]"
        else:
            score = f"{b['iqm']:.2f} raw (no scale)"
        score += f", {int(b['n_seeds'])} seeds"
    candidates = sorted(int(k) for k in a.get("scores", {}))
    exact = exact_answer(cell.env, cell.delay, cell.noise, candidates)
    exact_text, exact_set = "—", None
    if exact is not None:
        opt, returns = exact
        exact_set = tuple(opt)
        plausible = {int(x) for x in a.get("plausible") or [a["best"]]}
        if int(a["best"]) in opt:
            agrees = "Δτ_best agrees"
        elif plausible & set(opt):
            held = _set(sorted(plausible & set(opt)))
            agrees = f"Δτ_best differs, its plausible set holds {held}"
        else:
            agrees = "Δτ_best and its plausible set differ"
        exact_text = (f"Δτ ∈ {_set(opt)} ({returns[opt[0]]:.2f}); Δτ=0: {returns[0]:.2f}; "
                      f"{agrees}") if 0 in returns else f"Δτ ∈ {_set(opt)}; {agrees}"
    spend = a.get("spend")
    steps = sum(int(v) for v in a.get("env_steps", {}).values())
    spend_text = (f"{float(spend):.0%} ({steps:,} of {int(a['full_grid_env_steps']):,} steps)"
                  if spend is not None and a.get("full_grid_env_steps") else "—")
    return Row(cell, int(table["total_steps"].max()), int(a["best"]),
               tuple(sorted(int(x) for x in a.get("plausible") or [a["best"]])),
               verdicts(a), score, exact_text, exact_set, _confirm_text(a), spend_text,
               cpu_seconds(table), normalized)


# ---------------------------------------------------------------------------------- the page
def _description(spec: str) -> str:
    """A spec's ``description`` (a path under the repository, or a shipped spec's name)."""
    path = REPO / spec if ("/" in spec or spec.endswith((".yaml", ".yml"))) else (
        REPO / "sweeps" / f"{spec}.yaml")
    data = yaml.safe_load(path.read_text()) or {}
    budget = (data.get("profiles") or {}).get(data.get("profile", ""), {})
    extra = "".join(f", {k} {budget[k]:,}" for k in ("total_steps", "seeds") if k in budget)
    confirm = f", {data['confirm_seeds']} fresh seeds" if data.get("confirm_seeds") else ""
    return f"{data.get('description', spec)} (profile {data.get('profile')}{extra}{confirm})"


def plot_envs(rows: Sequence[Row]) -> list[str]:
    """The envs with measured rows at two or more delays (one plot each), sorted."""
    delays: dict[str, set[int]] = {}
    for r in rows:
        delays.setdefault(r.cell.env, set()).add(r.cell.delay)
    return sorted(e for e, ds in delays.items() if len(ds) >= 2)


def image_name(env: str) -> str:
    return f"atlas-{env.lower().replace('/', '-')}.png"


def render_page(cells: Sequence[Cell], planned: Sequence[dict[str, Any]],
                root: Path = SWEEPS) -> str:
    """docs/atlas.md, from the cells' stored results (no training, no Ray)."""
    from adrl.suggest import PUBLISHED_SOURCE, published_cells

    rows = [r for r in (measured_row(c, root) for c in cells) if r is not None]
    waiting = [c for c in cells if not any(r.cell == c for r in rows)]
    out = [
        "# The atlas: measured Δτ_best per task",
        "",
        "<!-- generated by `make atlas-page` (benchmarks/atlas.py page) from atlas/sweeps/; "
        "do not edit -->",
        "",
        "One row per (env, Δ, p, algo, budget): the best auxiliary delay Δτ_best that a finished "
        "`adrl sweep` found, every other candidate's verdict, the score, the spend and the CPU "
        "time, and, for a tabular toy, the exact solver's answer beside the learned one. The "
        "cells are listed in `atlas/cells.yaml`; each one's sweep directory, "
        "`atlas/sweeps/<cell>/`, holds its results table, `race.json`, `sweep.json` and the "
        "write-ahead log, so a reader needs no compute and `make atlas` resumes on another "
        "machine (a finished cell trains nothing; one whose spec changed only its race's "
        "decisions, such as its ε or its score scale, is replayed on its stored trials).",
        "",
        "```bash",
        "make atlas          # run or resume every cell of atlas/cells.yaml, one at a time",
        "make atlas-page     # write this page and its plots from the stored results",
        "```",
        "",
        "## What is here",
        "",
        f"- **Measured** ({len(rows)} cell{'s' if len(rows) != 1 else ''}): "
        + (", ".join(f"`{r.cell.name}`" for r in rows) or "none yet")
        + ". Measured by adrl on this repository's code; the table below.",
        f"- **Published** ({len(published_cells())} rows): the paper's table of best "
        "auxiliary delays in stochastic MuJoCo (`adrl/data/published_best_aux_delays.csv`, "
        "the `mujoco-stochastic` spec's Table 4), rows of their own source, not measured by "
        "adrl.",
    ]
    if waiting:
        out.append("- **Listed, not finished yet**: "
                   + ", ".join(f"`{c.name}`" for c in waiting) + " (`make atlas` runs them).")
    if planned:
        out.append("- **Still to run**: the costly cells, "
                   + "; ".join(f"{p['algo'].upper()} on {p['env']} at Δ ∈ "
                               f"{_set(p['delays'])}, p ∈ {_set(p['noises'])}"
                               for p in planned)
                   + ". They wait for the trial-layer change of the issue \"Trials kept, "
                   "decisions replayed\"; once a budget where the agent learns is chosen, "
                   "each goes into `atlas/cells.yaml` and `make atlas` runs it.")
    out += [
        "",
        "## Measured cells",
        "",
        "Δτ_best and the verdicts are the race's (`race.json`: *worse*, *equivalent*, *not "
        "separable* with the paired seeds that would close it; [docs/race.md]"
        "(race.md#reading-the-answer-best-equivalent-not-separable-worse)). The score is "
        "Δτ_best's delay-free-normalized IQM over its race seeds with a 95 % stratified "
        "bootstrap interval (`adrl.report.analysis`; a toy's scale is exact: 0 = random, "
        "1 = the optimal Δ-delayed return). *Fresh seeds*: Δτ_best's mean paired gain over "
        "the reference on seeds the race never saw, with its one-sided bounds (return units). "
        "*Spend*: the race's env steps as a share of the full grid. *CPU-h*: every seed's trial "
        "seconds (the table's `wall_s`, over all its segments, the fresh seeds' included), "
        "summed; one trial owns one CPU; Ray's start-up and the driver are not in it. "
        "*Exact*: the solver's 100-step return of the AD-VI fixed-point policy (what AD-QL "
        "estimates) per candidate. The exact column is the fixed point; the race scores "
        "the policy learned within the budget, which can differ at a short one "
        "(`sweeps/toy.yaml` notes that at 100k steps Δτ = 4 still lags on toy-tradeoff Δ = 5).",
        "",
        "Specs: " + "; ".join(f"`{spec}`: {_description(spec)}"
                              for spec in sorted({c.spec for c in cells})) + ".",
        "",
        "| cell | env | Δ | p | algo | budget | Δτ_best | plausible | other candidates | "
        "score | exact (solver) | fresh seeds | spend | CPU-h |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c = r.cell
        mark = "" if r.learns else " (barely learns)"
        out.append(f"| `{c.name}` | {c.env} | {c.delay} | {c.noise:g} | {c.algo} | "
                   f"{r.budget:,} | {r.best} | {_set(r.plausible)} | {r.verdicts} | {r.score}"
                   f"{mark} | {r.exact} | {r.confirm} | {r.spend} | {r.cpu_s / 3600:.3f} |")
    if not rows:
        out.append("| none finished yet | | | | | | | | | | | | | |")
    weak = [r for r in rows if not r.learns]
    if weak:
        out += ["", "*Barely learns*: " + ", ".join(f"`{r.cell.name}`" for r in weak)
                + f" score below {LEARNS:g} normalized at Δτ_best: at "
                + ("this budget" if len(weak) == 1 else "these budgets")
                + " every Δτ is about as bad, so the row says nothing about which Δτ to "
                "use; `adrl suggest` leaves it out of its library, and a longer budget of the "
                "task is its cure."]
    out += [
        "",
        "## Published cells",
        "",
        f"Source: {PUBLISHED_SOURCE}. Published, not measured: the paper gives Δτ_best only "
        "(read through `adrl.suggest.published_cells`).",
        "",
        "| env | Δ | p | algo | budget | Δτ_best | source |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in published_cells():
        out.append(f"| {p.env} | {p.delay} | {p.noise:g} | {p.algo} | {p.budget:,} | {p.best} "
                   "| published |")
    envs = plot_envs(rows)
    if envs:
        out += ["", "## Δτ_best against Δ", ""]
        for env in envs:
            out.append(f"![Δτ_best against Δ on {env}](img/{image_name(env)})")
            out.append("")
        out.append("One colour per p. Filled: the race's Δτ_best; squares: its plausible set; "
                   "hollow: a toy's exact optimum (the solver).")
    return "\n".join(out).rstrip() + "\n"


def write_plots(rows: Sequence[Row], img: Path = IMG) -> list[Path]:
    """docs/img/atlas-<env>.png for each env with measured rows at ≥ 2 delays."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env in plot_envs(rows):
        mine = sorted((r for r in rows if r.cell.env == env), key=lambda r: r.cell.delay)
        fig, ax = plt.subplots(figsize=(4.8, 3.4), dpi=100)
        noises = sorted({r.cell.noise for r in mine})
        # Each p's points side by side (2 % of the Δ axis apart): equal answers stay visible.
        span = max(r.cell.delay for r in mine) - min(r.cell.delay for r in mine)
        for i, noise in enumerate(noises):
            line = [r for r in mine if r.cell.noise == noise]
            color, shift = f"C{2 * i}", 0.02 * span * (i - (len(noises) - 1) / 2)
            for j, r in enumerate(line):
                ax.scatter([r.cell.delay + shift] * len(r.plausible), r.plausible, marker="s",
                           color=color, alpha=0.3, s=110, zorder=2,
                           label=f"p={noise:g}: plausible set" if j == 0 else None)
                if r.exact_set:
                    ax.scatter([r.cell.delay + shift] * len(r.exact_set), r.exact_set,
                               facecolors="none", edgecolors=f"C{2 * i + 1}", s=80, zorder=3,
                               label=f"p={noise:g}: exact optimum" if j == 0 else None)
            ax.plot([r.cell.delay + shift for r in line], [r.best for r in line], "o-",
                    color=color, zorder=4, label=f"p={noise:g}: Δτ_best (race)")
        ax.set_xlabel("Δ")
        ax.set_ylabel("Δτ")
        ax.set_title(f"{env}: Δτ_best against Δ")
        ax.set_xticks(sorted({r.cell.delay for r in mine}))
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        path = img / image_name(env)
        img.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, metadata={"Software": None})
        plt.close(fig)
        paths.append(path)
    return paths


# ---------------------------------------------------------------------------------- commands
def run(cells: Sequence[Cell], workers: int) -> int:
    exe = Path(sys.executable).with_name("adrl")
    for cell in cells:
        changed = redesigned(cell)
        if finished(cell) and not changed:
            print(f"[atlas] {cell.name}: finished (race.json holds its answer); trains nothing")
            continue
        if changed and finished(cell):
            print(f"[atlas] {cell.name}: finished, but its spec changed {changed}: run again "
                  "(a race's decisions are replayed on its stored trials)", flush=True)
        made = outdated(cell)
        if made is not None:  # the sweep would refuse it; the atlas is ours to re-measure
            shutil.rmtree(cell.directory())
            print(f"[atlas] {cell.name}: made under trial values v{made}, this adrl computes "
                  f"v{TRIAL_VALUES}: its directory removed, the cell re-run", flush=True)
        args = cell.command(workers)
        print(f"[atlas] {cell.name}: adrl {' '.join(args)}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run([str(exe), *args], cwd=REPO).returncode
        cpu = "?"
        if (cell.directory() / "results.parquet").is_file():
            from adrl.results import read_table

            cpu = f"{cpu_seconds(read_table(cell.directory())):.0f}"
        # Ray's workers are not this process's children: their CPU is read from the table.
        print(f"[atlas] {cell.name}: exit {rc}, {time.perf_counter() - t0:.0f} s wall, "
              f"{cpu} trial CPU s in all (the table's wall_s)", flush=True)
        if rc != 0:
            return rc
    return 0


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/atlas.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_run = sub.add_parser("run", help="run or resume every cell, one at a time")
    p_run.add_argument("--workers", type=int, default=1)
    p_run.add_argument("--only", action="append", default=[], metavar="NAME")
    sub.add_parser("page", help="write docs/atlas.md and its plots")
    sub.add_parser("status", help="which cells are finished")
    args = parser.parse_args(argv)
    cells, planned = load_cells()
    if args.cmd == "run":
        unknown = set(args.only) - {c.name for c in cells}
        if unknown:
            print(f"--only: no such cell {sorted(unknown)}", file=sys.stderr)
            return 2
        return run([c for c in cells if not args.only or c.name in args.only], args.workers)
    if args.cmd == "status":
        for c in cells:
            print(f"{c.name}: {'finished' if finished(c) else 'not finished'}")
        return 0
    rows = [r for r in (measured_row(c) for c in cells) if r is not None]
    PAGE.write_text(render_page(cells, planned))
    LIBRARY.write_text(library_csv(rows))
    print(f"wrote {LIBRARY.relative_to(REPO)}")
    for path in write_plots(rows):
        print(f"wrote {path.relative_to(REPO)}")
    print(f"wrote {PAGE.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
