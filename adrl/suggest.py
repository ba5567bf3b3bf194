"""``adrl suggest``: a Δτ and a candidate set for a task before any compute, from a library.

The *library* is the cells a suggestion can learn from. A cell is one (env, Δ, p, algo,
budget) whose Δτ_best is known, with its plausible set (the candidates a race could not tell
from the best, the best included):

- the published rows (:data:`PUBLISHED_FILE`, the paper's table of best auxiliary delays in
  stochastic MuJoCo at Δ = 50, p = 0.1), source ``published``: the paper gives Δτ_best only,
  so a published cell's plausible set is {Δτ_best};
- the atlas's measured cells (:data:`ATLAS_FILE`, written by ``make atlas-page`` from the
  atlas's finished sweeps, benchmarks/atlas.py), source ``measured``;
- every finished group of the sweep directories given (``race.json``, its budget from the
  results table), source ``measured``.

The rule (:func:`suggest`), pure and checkable by hand:

1. *Pool*: the cells of the same env (id and constructor arguments) and algorithm; none there,
   the same env with another AD algorithm; none there, other envs with the same algorithm.
   None of these is no usable library (None): another env *and* another algorithm (MuJoCo
   AD-SAC rows for a tabular toy) is too far to learn from.
2. *Nearest cells*: in the pool, those nearest in p (|p − p_cell|), then among those nearest in
   Δ by ratio (|ln Δ/Δ_cell|). All cells at that distance count (ties, and one task at
   several budgets).
3. *Map* each Δτ of a nearest cell to the task's Δ: Δτ·Δ/Δ_cell, rounded half up, at most Δ−1
   (:func:`scaled`); at the same Δ a Δτ stays itself.
4. *Suggested Δτ*: the lower median of the nearest cells' mapped Δτ_best. *Candidate set*:
   {0} ∪ {suggested} ∪ the nearest cells' mapped plausible sets.

Its hit rate is judged by :func:`leave_one_out` (hit: the candidate set holds a member of the
held-out cell's plausible set) beside four baselines (:func:`predictions`): the smallest Δτ,
0, 1, …, as many as the rule's set holds; always Δτ = 0; the middle of the default range
0..min(5, Δ−1); the nearest cell's Δτ_best unmapped. Every suggestion prints it, measured on
the shipped library (:func:`hit_rate_lines`), also on the held-out cells where a hit is
informative (:attr:`Cell.narrowed`: a race that kept its whole grid plausible is hit by any
set).

Reads the sweep directory through :mod:`adrl.results` only; imports neither wing.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Any

from adrl.algos import ALGOS
from adrl.errors import ConfigError
from adrl.results import RACE_FILE, ResultsError, answer_label, race_path, read_table

__all__ = ["ATLAS_FILE", "PREDICTORS", "PUBLISHED_FILE", "Cell", "Score", "Suggestion", "Task",
           "atlas_cells", "atlas_csv", "baselines", "hit_rate_lines", "leave_one_out",
           "load_library", "nearest", "no_library_line", "predictions", "published_cells",
           "scaled", "suggest", "sweep_cells"]

PUBLISHED_FILE = "published_best_aux_delays.csv"
PUBLISHED_SOURCE = "Wu et al. ICML 2024, stochastic MuJoCo table, 'Table 4'"
ATLAS_FILE = "atlas_cells.csv"
ATLAS_COLUMNS = ("cell", "env", "env_kwargs", "delay", "noise", "algo", "total_steps",
                 "aux_delay_best", "plausible", "candidates")
PREDICTORS = ("rule: candidate set", "lowest Δτ, same size", "rule: suggested Δτ", "always 0",
              "middle of range", "nearest cell")
POOLS = ("same env and algorithm", "same env, another algorithm",
         "other envs, same algorithm")
_TOL = 1e-9


def _kwargs(env_kwargs: Mapping[str, Any] | str | None) -> str:
    """Constructor arguments as canonical JSON (the results table's ``env_kwargs`` form)."""
    if isinstance(env_kwargs, str):
        env_kwargs = json.loads(env_kwargs or "{}")
    return json.dumps(dict(env_kwargs or {}), sort_keys=True)


@dataclass(frozen=True)
class Task:
    """What a suggestion is for: (env, Δ, p, algo) and the env's constructor arguments."""

    env: str
    delay: int
    noise: float = 0.0
    algo: str = "ad-sac"
    env_kwargs: str | Mapping[str, Any] = "{}"  # kept as canonical JSON

    def __post_init__(self) -> None:
        object.__setattr__(self, "env_kwargs", _kwargs(self.env_kwargs))
        spec = ALGOS.get(self.algo)
        ads = ", ".join(n for n, s in ALGOS.items() if s.uses_aux_delay)
        if spec is None:
            raise ConfigError(f"--algo {self.algo}: not a registered algorithm; give an AD "
                              f"algorithm ({ads})")
        if not spec.uses_aux_delay:
            raise ConfigError(f"--algo {self.algo} has no auxiliary delay to suggest; give an AD "
                              f"algorithm ({ads})")
        if int(self.delay) < 1:
            raise ConfigError(f"--delay {self.delay}: no auxiliary delay Δτ < Δ to choose; give "
                              "--delay >= 1")
        if not 0.0 <= float(self.noise) <= 1.0:
            raise ConfigError(f"--noise {self.noise}: an action-noise probability; give a value "
                              "in [0, 1]")

    @property
    def label(self) -> str:
        kw = "" if self.env_kwargs == "{}" else f" {self.env_kwargs}"
        return answer_label(self.env, self.delay, self.noise, self.algo) + kw


@dataclass(frozen=True)
class Cell:
    """One (env, Δ, p, algo, budget) with its Δτ_best and plausible set.

    Attributes:
        budget: env steps per trial (``total_steps``); None when the sweep dir has no table.
        source: ``published`` (a paper's row) or ``measured`` (a finished race of a sweep).
        origin: where it comes from (the paper's table, or the sweep directory).
        grid: the candidates the race compared; () where unknown (a published row).
    """

    env: str
    delay: int
    noise: float
    algo: str
    budget: int | None
    best: int
    plausible: tuple[int, ...]
    source: str
    origin: str
    env_kwargs: str = "{}"
    grid: tuple[int, ...] = ()

    @property
    def narrowed(self) -> bool:
        """Whether a hit on this cell says something: its plausible set is a strict part of
        the grid it was raced on. A race that kept every candidate plausible is hit by any
        set; a published row names one Δτ_best (its grid unknown), which counts as narrowed."""
        return len(self.plausible) < len(self.grid) if self.grid else self.source == "published"

    @property
    def task(self) -> tuple[str, str, int, float, str]:
        return (self.env, self.env_kwargs, self.delay, self.noise, self.algo)

    @property
    def label(self) -> str:
        kw = "" if self.env_kwargs == "{}" else f" {self.env_kwargs}"
        steps = "budget unknown" if self.budget is None else f"{self.budget} steps"
        return f"{answer_label(self.env, self.delay, self.noise, self.algo)}{kw}, {steps}"


@dataclass(frozen=True)
class Suggestion:
    """The rule's answer: ``aux_delay``, the ``candidates`` to race, the nearest ``cells`` it
    learned from and the ``pool`` (one of :data:`POOLS`) they were found in."""

    task: Task
    aux_delay: int
    candidates: tuple[int, ...]
    cells: tuple[Cell, ...]
    pool: str

    def lines(self) -> list[str]:
        """What ``adrl suggest`` prints."""
        out = [f"{self.task.label}: suggested Δτ = {self.aux_delay}; candidate set "
               f"{{{', '.join(map(str, self.candidates))}}}",
               f"learned from {len(self.cells)} cell{'s' if len(self.cells) != 1 else ''} "
               f"({self.pool}; nearest in p, then in Δ):"]
        for c in self.cells:
            mapped = ("" if c.delay == self.task.delay else
                      f" (→ {scaled(c.best, c.delay, self.task.delay)} at Δ={self.task.delay})")
            out.append(f"  {c.label}: Δτ_best = {c.best}{mapped}, plausible "
                       f"{{{', '.join(map(str, c.plausible))}}}; {c.source} ({c.origin})")
        sources = sorted({c.source for c in self.cells})
        out.append("from " + " and ".join(sources) + " cells" + (
            " (published: the paper's numbers, not measured by adrl)"
            if "published" in sources else ""))
        out.extend(hit_rate_lines())
        return out


def scaled(aux: int, from_delay: int, to_delay: int) -> int:
    """Δτ of a cell at Δ = ``from_delay`` mapped to Δ = ``to_delay``: Δτ·to/from rounded half
    up, at most ``to_delay`` − 1 (exact: 4 at Δ=50 → 0.8 → 1 at Δ=10; 2 → 0.4 → 0)."""
    x = Fraction(int(aux) * int(to_delay), int(from_delay))
    return max(0, min(int(to_delay) - 1, math.floor(x + Fraction(1, 2))))


def _lower_median(xs: Sequence[int]) -> int:
    s = sorted(xs)
    return s[(len(s) - 1) // 2]


def _pool(task: Task, cells: Sequence[Cell]) -> tuple[str, list[Cell]]:
    same_env = [c for c in cells if (c.env, c.env_kwargs) == (task.env, task.env_kwargs)]
    other = [c for c in cells if (c.env, c.env_kwargs) != (task.env, task.env_kwargs)]
    tiers = ([c for c in same_env if c.algo == task.algo],
             [c for c in same_env if c.algo != task.algo],
             [c for c in other if c.algo == task.algo])
    for name, tier in zip(POOLS, tiers, strict=True):
        if tier:
            return name, tier
    return "", []


def _distance(task: Task, c: Cell) -> tuple[float, float]:
    return (abs(float(task.noise) - float(c.noise)), abs(math.log(task.delay / c.delay)))


def nearest(task: Task, cells: Sequence[Cell]) -> tuple[str, list[Cell]]:
    """The pool the task's cells come from and its nearest cells (step 1 and 2 of the rule)."""
    name, pool = _pool(task, cells)
    if not pool:
        return name, []
    dp = min(_distance(task, c)[0] for c in pool)
    pool = [c for c in pool if _distance(task, c)[0] <= dp + _TOL]
    dd = min(_distance(task, c)[1] for c in pool)
    return name, [c for c in pool if _distance(task, c)[1] <= dd + _TOL]


def suggest(task: Task, cells: Iterable[Cell]) -> Suggestion | None:
    """The rule (module docstring): None when no cell is usable (no pool)."""
    name, near = nearest(task, list(cells))
    if not near:
        return None
    best = _lower_median([scaled(c.best, c.delay, task.delay) for c in near])
    cand = {0, best} | {scaled(a, c.delay, task.delay) for c in near for a in c.plausible}
    return Suggestion(task, best, tuple(sorted(cand)), tuple(near), name)


# ---------------------------------------------------------------------------- judged
@dataclass(frozen=True)
class Score:
    """How often a predictor's set held a member of the held-out cell's plausible set:
    ``hits`` of ``n`` predicted cells, ``narrowed_hits`` of the ``narrowed`` ones among them
    (:attr:`Cell.narrowed`: where a hit is informative)."""

    name: str
    hits: int
    n: int
    mean_size: float
    narrowed_hits: int = 0
    narrowed: int = 0

    @property
    def rate(self) -> float:
        return self.hits / self.n if self.n else math.nan


def baselines(task: Task, cells: Sequence[Cell]) -> dict[str, set[int]]:
    """The three baselines' Δτ for a task: always 0, the middle of the default range
    0..min(5, Δ−1) (rounded down), and the nearest cell's Δτ_best as it is (the lower median
    over tied nearest cells; at most Δ−1)."""
    _, near = nearest(task, cells)
    out = {"always 0": {0}, "middle of range": {min(5, task.delay - 1) // 2}}
    if near:
        out["nearest cell"] = {min(task.delay - 1, _lower_median([c.best for c in near]))}
    return out


def predictions(task: Task, cells: Sequence[Cell]) -> dict[str, set[int]] | None:
    """Each predictor's set of Δτ for a task (keys in :data:`PREDICTORS` order; "nearest cell"
    absent without nearest cells), or None where the rule finds no usable library. Beside
    the rule's set, its size-matched baseline: the smallest Δτ, 0, 1, …, as many as the rule's
    set holds (at most Δ of them), since a larger set hits more easily."""
    s = suggest(task, cells)
    if s is None:
        return None
    k = min(len(s.candidates), int(task.delay))
    return {"rule: candidate set": set(s.candidates), "lowest Δτ, same size": set(range(k)),
            "rule: suggested Δτ": {s.aux_delay}, **baselines(task, cells)}


def leave_one_out(cells: Sequence[Cell]) -> list[Score]:
    """Leave-one-cell-out: each cell is held out with every cell of its task (other budgets
    of it would give the answer away) and predicted from the rest; a hit is a predicted set
    holding a member of the held-out plausible set. Scores, one per :data:`PREDICTORS`
    (:func:`predictions`), each also counted on the held-out cells that are
    :attr:`Cell.narrowed`. Cells with nothing left to learn from are not counted."""
    names = list(PREDICTORS)
    hits = dict.fromkeys(names, 0)
    narrow_hits = dict.fromkeys(names, 0)
    sizes = dict.fromkeys(names, 0)
    n = narrow = 0
    for held in cells:
        rest = [c for c in cells if c.task != held.task]
        task = Task(held.env, held.delay, held.noise, held.algo, held.env_kwargs)
        preds = predictions(task, rest)
        if preds is None:
            continue
        n += 1
        narrow += held.narrowed
        for k, pred in preds.items():
            hit = bool(pred & set(held.plausible))
            hits[k] += hit
            narrow_hits[k] += hit and held.narrowed
            sizes[k] += len(pred)
    return [Score(k, hits[k], n, sizes[k] / n if n else math.nan, narrow_hits[k], narrow)
            for k in names]


# ---------------------------------------------------------------------------- the library
def published_cells(text: str | None = None) -> tuple[Cell, ...]:
    """The published rows (:data:`PUBLISHED_FILE` under adrl/data, or ``text`` of that shape)
    as cells of source ``published``; ``#`` lines are the file's header comment."""
    if text is None:
        text = resources.files("adrl").joinpath(f"data/{PUBLISHED_FILE}").read_text()
    rows = csv.DictReader(io.StringIO("".join(line for line in text.splitlines(keepends=True)
                                              if not line.startswith("#"))))
    return tuple(Cell(r["env"], int(r["delay"]), float(r["noise"]), r["algo"],
                      int(r["total_steps"]), int(r["aux_delay_best"]),
                      (int(r["aux_delay_best"]),), "published", PUBLISHED_SOURCE)
                 for r in rows)


def sweep_cells(sweep_dir: str | Path) -> tuple[Cell, ...]:
    """The finished groups of a sweep directory (its ``race.json``) as cells of source
    ``measured``; the budget and env arguments from its results table (None / {} without one).
    Groups of algorithms without Δτ are no cells.

    Raises:
        ConfigError: one line naming the cure (no such directory, no race.json, unreadable).
    """
    d = Path(sweep_dir)
    flag = f"--library {sweep_dir}"
    if not d.is_dir():
        raise ConfigError(f"{flag}: no such directory; give finished sweep directories "
                          "(runs/sweeps/NAME)")
    path = race_path(d)
    if not path.is_file():
        raise ConfigError(f"{flag}: no {RACE_FILE}, so no finished race here; finish the sweep "
                          "(re-run its adrl sweep command) or leave the directory out")
    try:
        answers = json.loads(path.read_text())
        if not isinstance(answers, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as err:
        raise ConfigError(f"{flag}: {RACE_FILE} is unreadable ({err}); `adrl sweep --check "
                          f"{sweep_dir}` says what a resume would repair") from None
    budgets: dict[tuple[str, int, float, str], tuple[int | None, str]] = {}
    try:
        table = read_table(d)
    except ResultsError:
        table = None  # a race.json without its table: budget unknown
    if table is not None and not table.empty:
        kw = (table["env_kwargs"].astype("string").fillna("{}") if "env_kwargs" in table
              else "{}")
        for raw, part in table.assign(env_kwargs=kw).groupby(["env", "delay", "noise", "algo"],
                                                              sort=False):
            g_env, g_delay, g_noise, g_algo = (str(x) for x in raw)
            most = int(part["total_steps"].max())
            kwargs = str(part.loc[part["total_steps"] == most, "env_kwargs"].iloc[0])
            budgets[g_env, int(g_delay), float(g_noise), g_algo] = (most, kwargs)
    out = []
    for key, a in sorted(answers.items()):
        try:
            if a.get("best") is None:
                continue  # an algorithm without Δτ (or every candidate failed)
            env, delay, noise, algo = str(a["env"]), int(a["delay"]), float(a["noise"]), \
                str(a["algo"])
            best = int(a["best"])
            plausible = tuple(sorted({int(x) for x in a.get("plausible") or [] if x is not None}
                                     | {best}))
            # The raced candidates: every one has a verdict in the answer's evidence.
            grid = tuple(sorted({int(x) for x in a.get("evidence") or {}} | set(plausible)))
        except (AttributeError, KeyError, TypeError, ValueError) as err:
            raise ConfigError(f"{flag}: {RACE_FILE} entry {key!r} is malformed ({err!r}); "
                              f"`adrl sweep --check {sweep_dir}` says what a resume would "
                              "repair") from None
        steps, kwargs = budgets.get((env, delay, noise, algo), (None, "{}"))
        out.append(Cell(env, delay, noise, algo, steps, best, plausible, "measured", str(d),
                        _kwargs(kwargs), grid))
    return tuple(out)


def atlas_cells(text: str | None = None) -> tuple[Cell, ...]:
    """The atlas's measured cells (:data:`ATLAS_FILE` under adrl/data, or ``text`` of that
    shape: :func:`atlas_csv`); () where none ships."""
    if text is None:
        path = resources.files("adrl").joinpath(f"data/{ATLAS_FILE}")
        if not path.is_file():
            return ()
        text = path.read_text()
    rows = csv.DictReader(io.StringIO("".join(line for line in text.splitlines(keepends=True)
                                              if not line.startswith("#"))))
    return tuple(Cell(r["env"], int(r["delay"]), float(r["noise"]), r["algo"],
                      int(r["total_steps"]), int(r["aux_delay_best"]),
                      tuple(int(x) for x in r["plausible"].split()), "measured",
                      f"adrl atlas, cell {r['cell']}", _kwargs(r["env_kwargs"]),
                      tuple(int(x) for x in r["candidates"].split()))
                 for r in rows)


def atlas_csv(cells: Sequence[tuple[str, Cell]]) -> str:
    """:data:`ATLAS_FILE`'s text for (cell name, cell) pairs (the atlas page's generator
    writes it from the atlas's finished sweeps: :func:`sweep_cells`)."""
    out = io.StringIO()
    out.write("# Measured by adrl: the atlas's finished races (benchmarks/atlas.py, "
              "docs/atlas.md); generated by `make atlas-page`, do not edit.\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(ATLAS_COLUMNS)
    for name, c in cells:
        w.writerow([name, c.env, c.env_kwargs, c.delay, c.noise, c.algo, c.budget, c.best,
                    " ".join(map(str, c.plausible)), " ".join(map(str, c.grid))])
    return out.getvalue()


def no_library_line(task: Task) -> str:
    """The one line a task with no usable library gets."""
    return (f"no usable library for {task.label}: no cell of {task.env}, nor of {task.algo} "
            "on another env, to learn from; give --library DIR (a finished sweep of this env), "
            "or run adrl sweep on the task")


def hit_rate_lines(cells: Sequence[Cell] | None = None, what: str = "the shipped library"
                   ) -> list[str]:
    """The rule's measured hit rate: leave-one-cell-out (:func:`leave_one_out`) on ``cells``
    (default: the shipped library, published and atlas cells), beside the baselines, one line
    per predictor: its hits, its mean set size, and its hits on the narrowed cells (where a
    hit says something) when some cell kept its whole grid plausible."""
    cells = load_library() if cells is None else cells
    scores = leave_one_out(cells)
    if not scores or not scores[0].n:
        return ["hit rate: not measured (no cell of the library has another to learn from)"]
    n, narrow = scores[0].n, scores[0].narrowed
    head = f"hit rate, leave-one-cell-out on {what} ({len(cells)} cells, {n} predicted"
    if narrow < n:  # some held-out cells kept their whole grid plausible: any set hits them
        head += f"; {narrow} narrowed: their plausible set is narrower than the grid"
    out = [head + "):"]
    width = max(len(s.name) for s in scores)
    for s in scores:
        line = f"  {s.name:<{width}}  {s.hits:>{len(str(n))}}/{n}"
        if narrow < n:
            line += f"  narrowed {s.narrowed_hits:>{len(str(narrow))}}/{narrow}"
        out.append(line + f"  (mean size {s.mean_size:.1f})")
    return out


def load_library(sweep_dirs: Sequence[str | Path] = (), published: bool = True,
                 atlas: bool = True) -> tuple[Cell, ...]:
    """The published rows (unless ``published`` is False), the atlas's measured cells (unless
    ``atlas`` is False) and every finished group of the sweep directories given."""
    cells = list(published_cells()) if published else []
    if atlas:
        cells.extend(atlas_cells())
    for d in sweep_dirs:
        cells.extend(sweep_cells(d))
    return tuple(cells)
