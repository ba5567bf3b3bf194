"""The floors of docs/architecture.md, checked on the import graph drawn from the source.

Every ``import`` / ``from … import`` statement under ``adrl/`` counts, at module level or inside a
function (the lazy imports too) or under ``TYPE_CHECKING``. A registry naming a module by its path
for a lazy ``importlib`` import (``AlgoSpec.module``, ``LOCAL_ENVS``) is data, not an import.

An import points *down*: to a lower floor, or inside its own unit (a package such as ``agents/``,
or a single module). Two units on one floor never import each other.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

import adrl

ROOT = Path(adrl.__file__).resolve().parent

# docs/architecture.md's floors, top to bottom: unit (first name under adrl, "" for
# adrl/__init__) → floor.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("cli",),
    ("report", "suggest", "sweep"),
    ("results",),
    ("trial",),
    ("agents", "tabular"),
    ("config", "work"),
    ("envs", "replay"),
    ("algos", "compare", "spaces", "errors", "provenance", "tb", ""),
)
FLOOR = {unit: len(FLOORS) - i for i, units in enumerate(FLOORS) for unit in units}
# docs/architecture.md's rooms of sweep/, top to bottom: room (a sub-package of adrl/sweep/ or
# a module at its top, "" for adrl/sweep/__init__) → floor. Inside the unit the same rule holds.
SWEEP_ROOMS: tuple[tuple[str, ...], ...] = (
    ("", "command"),
    ("check",),
    ("run",),
    ("store", "cost"),
    ("spec",),
    ("decide", "scale"),
)
SWEEP_FLOOR = {room: len(SWEEP_ROOMS) - i for i, rooms in enumerate(SWEEP_ROOMS) for room in rooms}
GROUND = ("algos", "compare", "spaces", "errors", "provenance", "results", "tb")


@dataclass(frozen=True)
class Edge:
    """``source`` imports ``target`` at ``path:line``."""

    source: str
    target: str
    path: str
    line: int

    def __str__(self) -> str:
        return f"{self.source} → {self.target}  ({self.path}:{self.line})"


def unit(module: str) -> str:
    """``adrl.agents.a_dqn`` → ``agents``; ``adrl.cli`` → ``cli``; ``adrl`` → ``""``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def sweep_room(module: str) -> str:
    """``adrl.sweep.run.runner`` → ``run``; ``adrl.sweep.spec`` → ``spec``; ``adrl.sweep`` →
    ``""``."""
    parts = module.split(".")
    return parts[2] if len(parts) > 2 else ""


def modules() -> dict[str, tuple[Path, bool]]:
    """Every module under adrl/: dotted name → (file, is a package)."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def import_graph() -> list[Edge]:
    """All edges between adrl modules; ``from P import m`` points at module ``P.m`` if it is one."""
    mods = modules()

    def resolve(name: str) -> str | None:
        while name not in mods and "." in name:
            name = name.rpartition(".")[0]
        return name if name in mods else None

    edges: dict[tuple[str, str], Edge] = {}
    for source, (path, is_package) in mods.items():
        package = source if is_package else source.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    module = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    module = node.module or ""
                names = [f"{module}.{alias.name}" if f"{module}.{alias.name}" in mods else module
                         for alias in node.names]
            for name in names:
                target = resolve(name) if name == "adrl" or name.startswith("adrl.") else None
                if target is not None and target != source and (source, target) not in edges:
                    rel = str(path.relative_to(ROOT.parent))
                    edges[source, target] = Edge(source, target, rel, node.lineno)
    return list(edges.values())


GRAPH = import_graph()


def offending(edges: Iterable[Edge]) -> str:
    return "\n  ".join(["offending import(s):", *map(str, edges)])


def test_the_graph_sees_module_and_function_level_imports() -> None:
    pairs = {(e.source, e.target) for e in GRAPH}
    assert ("adrl.trial", "adrl.config") in pairs  # module level
    assert ("adrl.cli", "adrl.sweep.command") in pairs  # inside a function
    assert ("adrl.agents.a_dqn", "adrl.agents.dqn_parts") in pairs  # from package import module
    assert set(FLOOR) >= {unit(m) for m in modules()}, "a new unit needs a floor in FLOORS"


def test_no_import_cycle() -> None:
    out: dict[str, list[Edge]] = {}
    for e in GRAPH:
        out.setdefault(e.source, []).append(e)
    done: set[str] = set()
    cycles: list[list[Edge]] = []

    def visit(node: str, path: list[Edge], on_path: dict[str, int]) -> None:
        on_path[node] = len(path)
        for e in out.get(node, []):
            if e.target in on_path:
                cycles.append([*path[on_path[e.target]:], e])
            elif e.target not in done:
                visit(e.target, [*path, e], on_path)
        del on_path[node]
        done.add(node)

    for node in sorted(out):
        if node not in done:
            visit(node, [], {})
    assert not cycles, "import cycle(s):\n  " + "\n  ".join(
        " → ".join([c[0].source, *(f"{e.target} ({e.path}:{e.line})" for e in c)])
        for c in cycles
    )


def test_every_import_points_down_the_floors() -> None:
    bad = [e for e in GRAPH if unit(e.source) != unit(e.target)
           and FLOOR[unit(e.target)] >= FLOOR[unit(e.source)]]
    assert not bad, offending(bad)


def test_ground_floor_imports_only_ground_floor() -> None:
    bad = [e for e in GRAPH if unit(e.source) in GROUND and unit(e.target) not in (*GROUND, "")]
    assert not bad, offending(bad)


def test_agents_envs_tabular_never_import_the_wings_trial_or_cli() -> None:
    lower, upper = ("agents", "envs", "tabular"), ("sweep", "report", "cli", "trial")
    bad = [e for e in GRAPH if unit(e.source) in lower and unit(e.target) in upper]
    assert not bad, offending(bad)


def test_every_sweep_room_has_a_floor() -> None:
    rooms = {sweep_room(m) for m in modules() if unit(m) == "sweep"}
    assert rooms == set(SWEEP_FLOOR), "a new room of sweep/ needs a floor in SWEEP_ROOMS"


def test_sweep_imports_point_down_its_rooms() -> None:
    """Inside sweep/: two rooms on one floor never import each other, so the rooms' graph is
    acyclic (run/ → store/, cost/ → spec → decide/, scale)."""
    bad = [e for e in GRAPH if unit(e.source) == unit(e.target) == "sweep"
           and sweep_room(e.source) != sweep_room(e.target)
           and SWEEP_FLOOR[sweep_room(e.target)] >= SWEEP_FLOOR[sweep_room(e.source)]]
    assert not bad, offending(bad)


def test_sweep_and_report_never_import_each_other() -> None:
    bad = [e for e in GRAPH if {unit(e.source), unit(e.target)} == {"sweep", "report"}]
    assert not bad, offending(bad)


def test_suggest_reads_results_and_the_ground_floor_only() -> None:
    """``adrl suggest`` is pure: it reads sweep directories through results.py and imports
    neither wing (nor, through them, Ray); only the CLI calls it."""
    targets = {unit(e.target) for e in GRAPH if unit(e.source) == "suggest"}
    assert targets <= {"results", *GROUND}, targets
    callers = {unit(e.source) for e in GRAPH if unit(e.target) == "suggest"}
    assert callers <= {"cli", "suggest"}, callers


def test_nothing_imports_cli() -> None:
    bad = [e for e in GRAPH if e.target == "adrl.cli"]
    assert not bad, offending(bad)


@pytest.mark.parametrize("source", ["adrl.config", "adrl.replay"])
def test_the_moved_arrows_stay_gone(source: str) -> None:
    """Issue 13: config imported agents (a cycle) and replay imported envs (an upward arrow)."""
    targets = {unit(e.target) for e in GRAPH if e.source == source}
    assert "agents" not in targets
    assert source != "adrl.replay" or targets <= {"spaces"}
