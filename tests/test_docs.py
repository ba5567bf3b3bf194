"""The walk-through docs stay true: every ``adrl...`` name they put in backticks imports, every
file path they put in backticks exists.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CHECKED_DOCS = ("docs/adding-an-algorithm.md",)
# `adrl.algos.ALGOS`, `adrl.agents.nets.seeded_init`: a module, then attributes.
DOTTED = re.compile(r"adrl(?:\.\w+)+")
# `adrl/algos.py`, `tests/agents/test_a_dqn.py`: a repository path (placeholders excluded).
PATH = re.compile(r"(?:adrl|tests|docs|sweeps|dashboards|benchmarks)/[\w./-]*")
PLACEHOLDERS = ("my_algo", "my-algo")


def spans(doc: str) -> list[str]:
    """Inline code spans, outside fenced blocks (an example there need not exist yet)."""
    text = re.sub(r"```.*?```", "", (REPO / doc).read_text(), flags=re.S)
    return re.findall(r"`([^`\n]+)`", text)


def resolve(name: str) -> object:
    """Import the longest importable module prefix of ``name``, then getattr the rest."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)  # AttributeError names what went stale
        return obj
    raise ModuleNotFoundError(name)


def names(doc: str) -> list[str]:
    out = [s for s in spans(doc) if DOTTED.fullmatch(s)]
    return sorted({n for n in out if not any(p in n for p in PLACEHOLDERS)})


def paths(doc: str) -> list[str]:
    out = [s for s in spans(doc) if PATH.fullmatch(s)]
    return sorted({p for p in out if not any(x in p for x in PLACEHOLDERS)})


@pytest.mark.parametrize("doc", CHECKED_DOCS)
def test_every_named_module_and_symbol_exists(doc: str) -> None:
    found = names(doc)
    assert len(found) >= 10, f"{doc}: the checker found too few names, {found}"
    for name in found:
        resolve(name)


@pytest.mark.parametrize("doc", CHECKED_DOCS)
def test_every_named_file_exists(doc: str) -> None:
    found = paths(doc)
    assert len(found) >= 5, f"{doc}: the checker found too few paths, {found}"
    missing = [p for p in found if not (REPO / p).exists()]
    assert not missing, f"{doc} names files that do not exist: {missing}"


def test_the_worked_example_is_registered_as_the_doc_says() -> None:
    """The registry entry, Hyperparams and build of the doc's example, and the agent protocol."""
    from adrl.agents import Agent
    from adrl.algos import ALGOS

    spec = ALGOS["random"]
    assert spec.module == "adrl.agents.random_agent"
    module = spec.load()
    assert {"Hyperparams", "build"} <= set(vars(module))
    methods = {m for m in vars(Agent) if not m.startswith("_")}
    assert methods == {"act", "update", "metrics", "state_dict", "load_state_dict"}
    assert all(callable(getattr(module.RandomAgent, m)) for m in methods)


def test_the_checker_catches_a_stale_name() -> None:
    with pytest.raises(AttributeError):
        resolve("adrl.algos.NO_SUCH_REGISTRY")
    with pytest.raises(ModuleNotFoundError):
        resolve("nonexistent_pkg.x")


def test_the_algospec_fields_the_doc_explains_exist() -> None:
    import dataclasses

    from adrl.algos import AlgoSpec

    text = (REPO / "docs/adding-an-algorithm.md").read_text()
    section = text.split("## 1.")[1].split("## 2.")[0]
    explained = set(re.findall(r"^- `(\w+)`", section, flags=re.M))
    explained |= set(re.findall(r"; `(\w+)`:", section))
    fields = {f.name for f in dataclasses.fields(AlgoSpec)}
    assert explained >= {"name", "module", "actions", "uses_aux_delay", "delay_free", "tabular"}
    assert explained <= fields, explained - fields
