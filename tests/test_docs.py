"""Every page under docs/ and docs/evidence/, and README.md, stays true to the code.

For each page (found by glob, so a new page is checked the day it is written):

- every fenced block names its language; ``python`` blocks parse and run, ``bash`` blocks'
  ``adrl ...`` commands use flags (and choices) the CLI parser has, and their ``make ...``
  commands use targets and variables the Makefile has; inline ``adrl ...`` / ``make ...``
  spans likewise;
- every ``adrl.x.y`` name in backticks imports, and so does a short ``module.name`` whose
  module is one of adrl's; every repository path in backticks exists;
- every Markdown link to a file of the repository leads to one, and a link to a heading
  (``page.md#anchor``) to a heading the page has;
- every spec key the page names (``key: value`` spans, the keys list of docs/sweep.md) is one
  the spec accepts, and a ``pruner: {...}`` span is a pruner a spec accepts;
- what a registry can answer is not written by hand: the regions between
  ``<!-- generated: NAME -->`` and ``<!-- /generated -->`` are :data:`GENERATED` [NAME]'s
  output (the algorithm tables, the pruner table, which pruners are timing-independent,
  ``register``'s defaults). ``.venv/bin/python -m tests.test_docs`` rewrites them.

Each check is a function of a page's text, so the tests below also run it on deliberately
broken copies and show that it reports them.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import importlib
import inspect
import re
import shlex
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from adrl.algos import ALGOS, FAMILY_DOCS, in_family, markdown_table
from adrl.sweep.decide import pruners

REPO = Path(__file__).resolve().parents[1]
DOCS = [p.relative_to(REPO).as_posix()
        for p in sorted(REPO.glob("docs/*.md")) + sorted(REPO.glob("docs/evidence/*.md"))
        ] + ["README.md"]
LANGUAGES = ("bash", "python", "yaml", "text")
# `adrl.algos.ALGOS`, `adrl.agents.nets.seeded_init`: a module, then attributes.
DOTTED = re.compile(r"adrl(?:\.\w+)+")
# `runner._run_race_group`, `layout.check_or_write_spec`: a module of adrl's, then a name.
SHORT = re.compile(r"([a-z_]\w*)\.([A-Za-z_]\w*)")
SHORT_PACKAGES = ("adrl", "adrl.sweep", "adrl.sweep.decide", "adrl.sweep.store", "adrl.sweep.run",
                  "adrl.sweep.cost", "adrl.report", "adrl.agents", "adrl.tabular", "adrl.envs")
FILE_SUFFIXES = ("py", "json", "md", "yaml", "yml", "csv", "parquet", "html", "pt", "journal",
                 "tex", "txt", "png", "svg", "lock")
# `adrl/algos.py`, `tests/agents/test_a_dqn.py`: a repository path (placeholders excluded).
PATH = re.compile(r"(?:adrl|tests|docs|sweeps|dashboards|benchmarks)/[\w./*-]*")
PLACEHOLDERS = ("my_algo", "my-algo", "my_pruner")
# What a python block of a page may take as given (a fragment of a larger file).
PREAMBLE = {"docs/adding-an-algorithm.md": "from adrl.algos import AlgoSpec, _DISC\n"}


# ----------------------------------------------------------------------------- page parts
def read(doc: str) -> str:
    return (REPO / doc).read_text()


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block."""
    return re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)


def prose(text: str) -> str:
    """The text outside fenced blocks (an example there need not exist yet)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def spans(text: str) -> list[str]:
    """Inline code spans outside fenced blocks."""
    return re.findall(r"`([^`\n]+)`", prose(text))


def _placeholder(s: str) -> bool:
    return any(p in s for p in PLACEHOLDERS)


# ----------------------------------------------------------------------------- names, paths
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


def _short_module(name: str) -> str | None:
    """``runner`` → ``adrl.sweep.run.runner`` (the first adrl package holding it), else None."""
    for package in SHORT_PACKAGES:
        try:
            importlib.import_module(f"{package}.{name}")
        except ModuleNotFoundError:
            continue
        return f"{package}.{name}"
    return None


def stale_names(text: str) -> list[str]:
    """The adrl names a page puts in backticks that do not resolve."""
    bad = []
    for s in sorted(set(spans(text))):
        if _placeholder(s):
            continue
        name = s.removesuffix("()")
        if not DOTTED.fullmatch(name):
            m = SHORT.fullmatch(name)
            if m and m.group(2) in FILE_SUFFIXES:  # `config.json`, `a_sac.py`: file names
                continue
            module = _short_module(m.group(1)) if m else None
            if m is None or module is None:
                continue
            name = f"{module}.{m.group(2)}"
        try:
            resolve(name)
        except (AttributeError, ModuleNotFoundError):
            bad.append(s)
    return bad


def missing_paths(text: str) -> list[str]:
    """The repository paths a page puts in backticks that do not exist (globs match none)."""
    out = []
    for s in sorted(set(spans(text))):
        if not PATH.fullmatch(s) or _placeholder(s):
            continue
        if not (any(REPO.glob(s)) if "*" in s else (REPO / s).exists()):
            out.append(s)
    return out


# ----------------------------------------------------------------------------- links
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.replace("`", "").strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(text: str) -> set[str]:
    return {slug(h) for h in re.findall(r"^#{1,6} (.+)$", prose(text), flags=re.M)}


def broken_links(doc: str, text: str | None = None) -> list[str]:
    """Markdown links of a page (outside fenced blocks) to a file of the repository that does
    not exist, or to a heading (``page.md#anchor``, ``#anchor``) that the page does not have."""
    text = read(doc) if text is None else text
    bad = []
    for target in LINK.findall(prose(text)):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, frag = target.partition("#")
        file = (REPO / doc).parent / path if path else REPO / doc
        if not file.resolve().exists():
            bad.append(target)
        elif frag and file.suffix == ".md" and frag not in anchors(file.read_text()):
            bad.append(target)
    return bad


# ----------------------------------------------------------------------------- commands
def _commands(text: str) -> list[str]:
    """Shell command lines: those of bash blocks (continuations joined) and inline spans that
    start with ``adrl`` or ``make``."""
    lines = []
    for lang, body in blocks(text):
        if lang == "bash":
            lines += body.replace("\\\n", " ").splitlines()
    lines += [s for s in spans(text) if re.match(r"(\.venv/bin/)?adrl |make( |$)", s)]
    return [line.strip() for line in lines if line.strip()]


def _make_targets_and_vars() -> tuple[set[str], set[str]]:
    makefile = (REPO / "Makefile").read_text()
    targets = set(re.findall(r"^([\w.-]+):", makefile, flags=re.M))
    variables = set(re.findall(r"\$\((\w+)\)", makefile)) | set(
        re.findall(r"^(?:export )?(\w+) \??=", makefile, flags=re.M))
    return targets, variables


def bad_commands(text: str) -> list[str]:
    """``adrl`` flags the parser lacks (or a value outside a flag's choices), and ``make``
    targets or variables the Makefile lacks."""
    from adrl.cli import build_parser

    subparsers = next(a for a in build_parser()._actions if a.choices and a.dest == "command")
    targets, variables = _make_targets_and_vars()
    bad = []
    for line in _commands(text):
        for command in re.split(r"&&|;|\|", line):
            try:
                words = shlex.split(command, comments=True)
            except ValueError:
                bad.append(f"{line!r}: unbalanced quotes")
                continue
            while words and re.fullmatch(r"\w+=\S*", words[0]):  # VAR=value adrl ...
                words = words[1:]
            if not words:
                continue
            if words[0].endswith("adrl") and len(words) > 1:
                parser = subparsers.choices.get(words[1])  # type: ignore[union-attr]
                if parser is None:
                    bad.append(f"{line!r}: no subcommand {words[1]!r}")
                    continue
                options = parser._option_string_actions
                for i, word in enumerate(words[2:], start=2):
                    flag = word.split("=")[0]
                    if not flag.startswith("--"):
                        continue
                    if flag not in options:
                        bad.append(f"{line!r}: adrl {words[1]} has no {flag}")
                        continue
                    choices = options[flag].choices
                    value = word.split("=", 1)[1] if "=" in word else (
                        words[i + 1] if i + 1 < len(words) else None)
                    if choices and value is not None and not value.isupper() \
                            and value not in choices:
                        bad.append(f"{line!r}: {flag} {value} is not one of {list(choices)}")
                    if flag == "--algo" and value is not None and not value.isupper():
                        unknown = [v for v in value.split(",") if v not in ALGOS]
                        if unknown:  # the registry answers which names exist
                            bad.append(f"{line!r}: --algo {unknown[0]} is not registered")
            elif words[0] == "make":
                for word in (w.strip("[]") for w in words[1:]):  # [VAR=x]: optional
                    if "=" in word:
                        if word.split("=")[0] not in variables:
                            bad.append(f"{line!r}: the Makefile has no variable "
                                       f"{word.split('=')[0]}")
                    elif not word.startswith("-") and word not in targets:
                        bad.append(f"{line!r}: the Makefile has no target {word!r}")
    return bad


# ----------------------------------------------------------------------------- spec keys
def _spec_keys() -> set[str]:
    from adrl.sweep.spec.keys import TOP_KEYS

    return set(TOP_KEYS)


def bad_spec_keys(text: str) -> list[str]:
    """``key: value`` spans whose key no spec accepts, ``pruner: {...}`` spans a spec
    refuses, and keys of docs/sweep.md's keys list that are not spec keys."""
    import yaml

    from adrl.errors import ConfigError
    from adrl.sweep.spec import parse_spec

    def accepts(pruner: object) -> str | None:
        """None if a toy spec with this pruner parses, else the spec's complaint."""
        try:
            parse_spec({"algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
                        "profile": "smoke", "pruner": pruner})
        except ConfigError as err:
            return str(err)
        return None

    def pruner_arg(key: str, value: object) -> bool:
        """Some registered pruner takes the argument ``key`` (the race's ``futility``, the
        spec's ``warmup``, ...): it accepts ``key: value`` or complains about the value only."""
        for name in pruners.REGISTRY:
            complaint = accepts({"type": name, key: value})
            if complaint is None or (f"pruner.{key}'" in complaint
                                     and not re.search("unknown|does not apply", complaint)):
                return True
        return False

    keys = _spec_keys()
    bad = []
    for s in spans(text):
        m = re.fullmatch(r"(\w+): (.+)", s)
        if not m:
            continue
        if m.group(1) not in keys:
            try:
                value = yaml.safe_load(m.group(2))
            except yaml.YAMLError:
                value = None
            if not pruner_arg(m.group(1), value):
                bad.append(f"`{s}`: {m.group(1)!r} is not a spec key (nor a pruner argument)")
        elif m.group(1) == "pruner":
            try:
                value = yaml.safe_load(re.sub(r"<[^>]*>", "null", m.group(2)))
            except yaml.YAMLError:
                bad.append(f"`{s}`: not YAML")
                continue
            if isinstance(value, dict):  # placeholders: <profile seeds>, NAME, ...
                value = {k: v for k, v in value.items() if v is not None}
                if str(value.get("type", "")).isupper():
                    continue
            complaint = accepts(value)
            if complaint:
                bad.append(f"`{s}`: {complaint}")
    section = re.search(r"^Keys \(.*?(?=^#)", text, flags=re.S | re.M)
    for item in re.findall(r"^- (.*?) — ", section.group(0), flags=re.M) if section else []:
        for key in re.findall(r"`(\w+)`", item):
            if key not in keys:
                bad.append(f"keys list: {key!r} is not a spec key")
    return bad


# ----------------------------------------------------------------------------- generated
def _pruner_table() -> str:
    rows = ["| `type` | kind | timing-independent | compares peers | `warmup` sets | what |",
            "|---|---|---|---|---|---|"]
    for e in pruners.REGISTRY.values():
        yes = {True: "yes", False: "no"}
        warmup = f"`{e.warmup_arg}`" if e.warmup_arg else "—"
        rows.append(f"| `{e.name}` | {e.kind} | {yes[e.timing_independent]} | "
                    f"{yes[e.compares_peers]} | {warmup} | {e.summary} |")
    return "\n".join(rows) + "\n"


def _names(names: list[str]) -> str:
    quoted = [f"`{n}`" for n in names]
    return ", ".join(quoted[:-1]) + f" and {quoted[-1]}" if len(quoted) > 1 else quoted[0]


def _register_defaults() -> str:
    sig = inspect.signature(pruners.register)
    return ", ".join(f"`{n}={p.default!r}`" for n, p in sig.parameters.items()
                     if p.default is not inspect.Parameter.empty)


GENERATED: dict[str, Callable[[], str]] = {
    "algos": lambda: "\n" + markdown_table(),
    **{f"algos {family}": (lambda f=family: "\n" + markdown_table(in_family(f)))
       for family in FAMILY_DOCS},
    "pruners": lambda: "\n" + _pruner_table(),
    "pruners timing-independent": lambda: _names(
        [n for n, e in pruners.REGISTRY.items() if e.timing_independent]),
    "pruners timing-dependent": lambda: _names(
        [n for n, e in pruners.REGISTRY.items() if not e.timing_independent]),
    "pruners compare-peers": lambda: _names(
        [n for n, e in pruners.REGISTRY.items() if e.compares_peers and e.kind == "optuna"]),
    "pruners register-defaults": _register_defaults,
}
REGION = re.compile(r"<!-- generated: ([^>]*?) -->(.*?)<!-- /generated -->", flags=re.S)
# Pages that must hold a region (read from the registries: each family's page its table).
REQUIRED = {"docs/train.md": {"algos"}, "docs/pruners.md": {"pruners"},
            **{page: {f"algos {family}"} for family, page in FAMILY_DOCS.items()}}


def regions(text: str) -> dict[str, str]:
    return {name: body for name, body in REGION.findall(text)}


def stale_regions(text: str) -> list[str]:
    """The generated regions of a page that differ from their generator (with the rows or
    names that differ), or that name no generator."""
    out = []
    for name, body in REGION.findall(text):
        if name not in GENERATED:
            out.append(f"{name!r}: no such generator; known {sorted(GENERATED)}")
            continue
        want = GENERATED[name]()
        if body != want:
            lost = sorted(set(re.findall(r"`([\w-]+)`", want)) - set(re.findall(r"`([\w-]+)`",
                                                                                  body)))
            out.append(f"{name!r} differs from the registry" + (f" (missing {lost})"
                                                                 if lost else ""))
    return out


def write_generated(doc: str) -> bool:
    """Rewrite a page's generated regions in place; True if it changed."""
    text = read(doc)
    new = REGION.sub(lambda m: f"<!-- generated: {m.group(1)} -->{GENERATED[m.group(1)]()}"
                               "<!-- /generated -->", text)
    if new != text:
        (REPO / doc).write_text(new)
    return new != text


@contextlib.contextmanager
def page_code(doc: str) -> Iterator[None]:
    """Run a page's python blocks (each in a fresh namespace), restoring the registries they
    add to afterwards: a page's example pruner or algorithm exists while its page is checked."""
    algos, registry = dict(ALGOS), dict(pruners.REGISTRY)
    try:
        for lang, body in blocks(read(doc)):
            if lang == "python":
                code = PREAMBLE.get(doc, "") + body
                exec(compile(code, doc, "exec"), {"__name__": f"doc_{Path(doc).stem}"})
        yield
    finally:
        ALGOS.clear()
        ALGOS.update(algos)
        pruners.REGISTRY.clear()
        pruners.REGISTRY.update(registry)


# ----------------------------------------------------------------------------- the tests
@pytest.mark.parametrize("doc", DOCS)
def test_every_block_names_its_language_and_python_blocks_parse(doc: str) -> None:
    found = blocks(read(doc))
    assert all(lang in LANGUAGES for lang, _ in found), [lang for lang, _ in found]
    for lang, body in found:
        if lang == "python":
            ast.parse(body)


@pytest.mark.parametrize("doc", [d for d in DOCS if any(lang == "python"
                                                        for lang, _ in blocks(read(d)))])
def test_python_blocks_run(doc: str) -> None:
    """Each block runs in a fresh namespace (the registries are restored afterwards)."""
    with page_code(doc):
        pass


@pytest.mark.parametrize("doc", DOCS)
def test_every_named_module_and_symbol_exists(doc: str) -> None:
    assert stale_names(read(doc)) == []


@pytest.mark.parametrize("doc", DOCS)
def test_every_named_file_exists(doc: str) -> None:
    assert missing_paths(read(doc)) == []


@pytest.mark.parametrize("doc", DOCS)
def test_every_link_leads_to_a_page_and_heading_that_exist(doc: str) -> None:
    assert broken_links(doc) == []


@pytest.mark.parametrize("doc", DOCS)
def test_every_command_uses_flags_and_targets_that_exist(doc: str) -> None:
    assert bad_commands(read(doc)) == []


@pytest.mark.parametrize("doc", DOCS)
def test_every_spec_key_named_exists(doc: str) -> None:
    with page_code(doc):  # docs/pruners.md's `pruner: {type: plateau, ...}` is its own
        assert bad_spec_keys(read(doc)) == []


@pytest.mark.parametrize("doc", DOCS)
def test_generated_regions_match_the_registries(doc: str) -> None:
    text = read(doc)
    assert REQUIRED.get(doc, set()) <= set(regions(text)), "a required region is missing"
    assert stale_regions(text) == [], "run: .venv/bin/python -m tests.test_docs"


def test_the_checks_see_the_pages() -> None:
    """Guard the guards: the patterns find what the pages hold (a checker that matched
    nothing would pass everything)."""
    every = "\n".join(read(d) for d in DOCS)
    assert "docs/pruners.md" in DOCS and "docs/adding-an-algorithm.md" in DOCS
    assert any(d.startswith("docs/evidence/") for d in DOCS)
    assert len(LINK.findall(prose(every))) >= 40
    assert len([s for s in spans(every) if DOTTED.fullmatch(s)]) >= 50
    assert len([s for s in spans(every) if PATH.fullmatch(s)]) >= 30
    assert len(_commands(every)) >= 25
    assert len(REGION.findall(every)) >= 6


# ----------------------------------------------------------------------------- broken copies
def test_a_page_naming_a_function_that_does_not_exist_fails() -> None:
    page = read("docs/adding-an-algorithm.md")
    assert stale_names(page) == []
    broken = page + "\nCall `adrl.config.no_such_function` and `runner.no_such_helper`.\n"
    assert stale_names(broken) == ["adrl.config.no_such_function", "runner.no_such_helper"]
    with pytest.raises(AttributeError):
        resolve("adrl.algos.NO_SUCH_REGISTRY")
    with pytest.raises(ModuleNotFoundError):
        resolve("nonexistent_pkg.x")


def test_a_link_to_a_missing_page_or_heading_fails() -> None:
    assert broken_links("README.md") == []
    broken = ("[a](docs/sweep.md) [b](docs/no-such-page.md) [c](docs/race.md#no-such-heading) "
              "[d](#what-it-answers) [e](#nope) [f](https://example.org/x)\n")
    assert broken_links("README.md", broken) == ["docs/no-such-page.md",
                                                 "docs/race.md#no-such-heading", "#nope"]


def test_a_missing_file_a_stale_flag_target_or_spec_key_fails() -> None:
    assert missing_paths("see `adrl/no_such_module.py` and `sweeps/*.nope`") == [
        "adrl/no_such_module.py", "sweeps/*.nope"]
    broken = ("```bash\nadrl sweep --spec toy --no-such-flag\nadrl sweep --profile huge\n"
              "make no-such-target ENV=x NOSUCHVAR=1\nadrl train --algo a-dddqn\n```\n")
    assert len(bad_commands(broken)) == 5
    assert bad_commands("```bash\nadrl sweep --spec toy --profile smoke\nmake sweep ENV=x\n```\n"
                        ) == []
    assert len(bad_spec_keys("set `no_such_key: 3` and `pruner: {type: race, nope: 1}`")) == 2


def test_removing_an_algorithm_from_a_generated_table_fails(monkeypatch) -> None:
    page = read("docs/train.md")
    assert stale_regions(page) == []
    # A broken copy of the page: the a-ddqn row deleted by hand.
    broken = "\n".join(line for line in page.splitlines(keepends=False)
                       if not line.startswith("| `a-ddqn` |")) + "\n"
    assert stale_regions(broken) == ["'algos' differs from the registry (missing ['a-ddqn'])"]
    # A broken registry: the page no longer matches it either.
    monkeypatch.delitem(ALGOS, "bpql")
    assert stale_regions(read("docs/sac.md")) == ["'algos sac' differs from the registry"]
    assert stale_regions("<!-- generated: nope -->x<!-- /generated -->")[0].startswith("'nope'")


def test_a_pruner_claim_follows_the_registry(monkeypatch) -> None:
    page = read("docs/race.md")
    assert stale_regions(page) == []
    monkeypatch.setitem(pruners.REGISTRY, "threshold", dataclasses.replace(
        pruners.REGISTRY["threshold"], timing_independent=False))
    assert "'pruners timing-independent' differs from the registry" in stale_regions(page)


def test_the_worked_example_is_registered_as_the_doc_says() -> None:
    """docs/adding-an-algorithm.md's example: its registry entry, Hyperparams and build, and
    the agent protocol it describes."""
    from adrl.agents import Agent

    spec = ALGOS["random"]
    assert spec.module == "adrl.agents.random_agent"
    module = spec.load()
    assert {"Hyperparams", "build"} <= set(vars(module))
    methods = {m for m in vars(Agent) if not m.startswith("_")}
    assert methods == {"act", "update", "metrics", "state_dict", "load_state_dict"}
    assert all(callable(getattr(module.RandomAgent, m)) for m in methods)


def test_the_algospec_fields_the_guide_explains_are_its_fields() -> None:
    from adrl.algos import AlgoSpec

    section = read("docs/adding-an-algorithm.md").split("## 1.")[1].split("## 2.")[0]
    explained = set(re.findall(r"^- `(\w+)`", section, flags=re.M))
    explained |= set(re.findall(r"; `(\w+)`:", section))
    fields = {f.name for f in dataclasses.fields(AlgoSpec)}
    assert explained == fields, (explained ^ fields)


if __name__ == "__main__":  # .venv/bin/python -m tests.test_docs: rewrite the generated regions
    changed = [doc for doc in DOCS if write_generated(doc)]
    print("rewrote " + (", ".join(changed) if changed else "nothing"))
    sys.exit(0)
