"""The algorithm registry, facts only: every ``--algo`` name and what is known about it.

Ground floor: imports no agent. :meth:`AlgoSpec.load` imports the implementing module by its
path on first use, so config validation, the CLI's ``--help``, the sweep spec and the report
can ask "does it use Δτ? which actions? delay-free?" without importing an agent.

A *variant* of an agent is one entry here, not a copied module: it names the same module and
the ``options`` that make it different (``a-ddqn`` is ``adrl.agents.a_dqn`` with
``{"target": "double"}``). The module declares what it accepts as a frozen ``Options``
dataclass, validated like ``Hyperparams`` (:func:`adrl.config.options_for`).

The algorithm tables of README.md, docs/dqn.md and docs/sac.md are generated from this module
(:func:`markdown_table`; ``tests/test_docs.py`` fails while a committed table differs).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType, ModuleType
from typing import Any

# Which shared pieces an algorithm is built from, and so which page documents it and which
# family tests apply to it: "sac" (adrl.agents.sac_parts, docs/sac.md), "dqn"
# (adrl.agents.dqn_parts, docs/dqn.md), "tabular" (adrl.tabular, docs/tabular.md: it needs a
# toy env) or "reference" (no learning: the normaliser's random baseline).
FAMILIES = ("sac", "dqn", "tabular", "reference")
# The behaviour rules an AD agent can act by while training (TrialConfig.behavior).
BEHAVIORS = ("paper", "delayed")
FAMILY_DOCS = {"sac": "docs/sac.md", "dqn": "docs/dqn.md", "tabular": "docs/tabular.md"}


@dataclass(frozen=True)
class AlgoSpec:
    """Static facts about one ``--algo``.

    Attributes:
        name: the ``--algo`` value.
        module: the module implementing it (imported on first use).
        actions: which action spaces it supports: subset of {"discrete", "continuous"}.
        family: one of :data:`FAMILIES` (its shared pieces, its doc page, its family tests).
        uses_aux_delay: it learns an auxiliary task at Δτ < Δ (AD-* algorithms).
        delay_free: it always runs with Δ forced to 0 (the normaliser's upper reference).
        true_state: it learns from the true current state s_t while training (an imitation
            method's delay-free expert): the trial passes s_t, (K, S), as ``x_aux`` to
            ``act`` while training (never at evaluation, where it acts on x_t alone).
        behavior: the default of ``TrialConfig.behavior`` for it (a config or spec that does
            not name one): "paper" (the paper's two-policy rule, reading x^τ_t) or "delayed"
            (act on x_t alone). Only AD agents read it. AD-SAC defaults to "delayed": in
            stochastic tasks the paper's rule biases what π learns, most at Δτ = 0 (docs/sac.md,
            "The behaviour rule in stochastic tasks"); AD-DQN and AD-QL keep "paper" (their rule
            departs from "delayed" only on exact ties).
        batched: its module's ``build(config, spaces, seeds, device)`` serves a whole block of
            seeds with seed-stacked networks (the torch agents, the random agent). False: the
            module builds one learner per seed (``build(config, spaces)``; the tabular family),
            which the trial runs side by side (:class:`adrl.agents.per_seed.PerSeed`) and a
            race trains as one segment per seed
            (:func:`adrl.sweep.cost.model.per_seed_segments`).
        options: what makes this entry a variant of its module: values of the module's
            ``Options`` fields (checked when a config is built, naming the field); the
            module's defaults where empty. Not hyper-parameters: ``--set`` cannot reach them.
        summary: one line for ``--help`` and the generated tables.
    """

    name: str
    module: str
    actions: frozenset[str]
    family: str
    uses_aux_delay: bool = False
    delay_free: bool = False
    true_state: bool = False
    behavior: str = "paper"
    batched: bool = True
    options: Mapping[str, Any] = field(default_factory=dict, hash=False)
    summary: str = ""

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:  # a registry typo: fail at import, not in a trial
            raise ValueError(f"AlgoSpec {self.name!r}: family={self.family!r} must be one of "
                             f"{FAMILIES}")
        if self.behavior not in BEHAVIORS:
            raise ValueError(f"AlgoSpec {self.name!r}: behavior={self.behavior!r} must be one "
                             f"of {BEHAVIORS}")
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))

    @property
    def tabular(self) -> bool:
        """It needs a finite toy env (``adrl.tabular``): the "tabular" family."""
        return self.family == "tabular"

    def load(self) -> ModuleType:
        """Import the implementing module (exposes ``Hyperparams`` and ``build``)."""
        return importlib.import_module(self.module)


_BOTH = frozenset({"discrete", "continuous"})
_CONT = frozenset({"continuous"})
_DISC = frozenset({"discrete"})

ALGOS: dict[str, AlgoSpec] = {
    spec.name: spec
    for spec in (
        AlgoSpec("random", "adrl.agents.random_agent", _BOTH, "reference",
                 summary="uniform random actions: the normaliser's lower reference"),
        # Continuous control. The delay-free references reuse the augmented-state module: the
        # runner forces Δ = 0 for them (AlgoSpec.delay_free), so there is nothing else to code.
        AlgoSpec("ad-sac", "adrl.agents.ad_sac", _CONT, "sac", uses_aux_delay=True,
                 behavior="delayed",
                 summary="AD-SAC (the paper's): π on x_t; π^τ and twin Q^τ on (x^τ_t, a)"),
        AlgoSpec("a-sac", "adrl.agents.a_sac", _CONT, "sac",
                 summary="SAC on the augmented state: π on x_t, twin Q on (x_t, a)"),
        AlgoSpec("bpql", "adrl.agents.bpql", _CONT, "sac",
                 summary="BPQL: π on x_t, twin Q on the undelayed (s_t, a)"),
        AlgoSpec("dcac", "adrl.agents.dcac", _CONT, "sac",
                 summary="DC/AC (Bouteiller et al. 2021): π on x_t, twin V on x_t, Δ-step "
                         "target along a resampled action buffer"),
        AlgoSpec("dida", "adrl.agents.dida", _CONT, "sac", true_state=True,
                 summary="DIDA (Liotet et al. 2022): a delay-free SAC expert trained inside "
                         "the budget, then DAgger into π on x_t"),
        AlgoSpec("vdpo", "adrl.agents.vdpo", _CONT, "sac", true_state=True,
                 summary="VDPO (Wu et al. 2024): a delay-free SAC reference on s_t, a "
                         "transformer belief, and KL steps distilling it into π on the belief"),
        AlgoSpec("sac", "adrl.agents.a_sac", _CONT, "sac", delay_free=True,
                 summary="delay-free SAC on s_t: the normaliser's upper reference"),
        # Discrete control (issue: AD-DQN and its baselines).
        AlgoSpec("ad-dqn", "adrl.agents.ad_dqn", _DISC, "dqn", uses_aux_delay=True,
                 summary="AD-DQN (the paper's): Q on x_t bootstrapped on Q^τ(x^τ_t)"),
        AlgoSpec("a-dqn", "adrl.agents.a_dqn", _DISC, "dqn",
                 summary="DQN on the augmented state x_t (the paper's baseline)"),
        AlgoSpec("a-ddqn", "adrl.agents.a_dqn", _DISC, "dqn", options={"target": "double"},
                 summary="Double DQN on x_t: Q picks argmax a' at x_{t+1}, Q̂ values it"),
        AlgoSpec("dqn", "adrl.agents.a_dqn", _DISC, "dqn", delay_free=True,
                 summary="delay-free DQN on s_t: the normaliser's upper reference"),
        # Tabular ground truth on the toy MDPs.
        AlgoSpec("ad-ql", "adrl.tabular.ad_ql", _DISC, "tabular", uses_aux_delay=True,
                 batched=False,
                 summary="tabular auxiliary-delayed Q-learning on the toy MDPs"),
        AlgoSpec("a-ql", "adrl.tabular.a_ql", _DISC, "tabular", batched=False,
                 summary="tabular Q-learning on the augmented state of the toy MDPs"),
    )
}


# The paper's Table 1 column order (A-SAC, DC/AC, DIDA, BPQL, AD-SAC): methods tables list
# these first, in this order, then every other method in registry order (:func:`method_order`).
PAPER_ORDER = ("a-sac", "dcac", "dida", "bpql", "ad-sac")


def method_order(names: Iterable[str]) -> list[str]:
    """``names`` (distinct) in the order methods tables show them: the paper's
    (:data:`PAPER_ORDER`), then the other registered ones in registry order, then any name the
    registry no longer has (a stored result's), alphabetically."""
    registry = list(ALGOS)

    def rank(name: str) -> tuple[int, int, str]:
        if name in PAPER_ORDER:
            return (0, PAPER_ORDER.index(name), name)
        if name in ALGOS:
            return (1, registry.index(name), name)
        return (2, 0, name)

    return sorted(dict.fromkeys(names), key=rank)


def in_family(family: str) -> tuple[str, ...]:
    """The registered names of one :data:`FAMILIES` member, in registry order."""
    if family not in FAMILIES:
        raise ValueError(f"family={family!r} must be one of {FAMILIES}")
    return tuple(n for n, s in ALGOS.items() if s.family == family)


def facts(spec: AlgoSpec) -> str:
    """The registry's flags of one entry in words (empty when it has none)."""
    words = [("Δτ < Δ (`--aux-delay`)", spec.uses_aux_delay), ("Δ forced to 0", spec.delay_free),
             ("learns from s_t (`true_state`)", spec.true_state), ("toy MDPs only", spec.tabular)]
    opts = ", ".join(f"`{k}={v}`" for k, v in spec.options.items())
    words += [(f"options {opts}", bool(spec.options))]
    return "; ".join(w for w, on in words if on)


def markdown_table(names: Iterable[str] | None = None) -> str:
    """The Markdown table of ``names`` (default: every entry), one row each, from the registry.

    README.md, docs/dqn.md and docs/sac.md hold its output between ``<!-- algos ... -->``
    markers; ``tests/test_docs.py`` fails while they differ.
    """
    rows = ["| `--algo` | what | actions | registry facts | module | page |",
            "|---|---|---|---|---|---|"]
    for name in (tuple(ALGOS) if names is None else names):
        s = ALGOS[name]
        path = s.module.replace(".", "/") + ".py"
        actions = "both" if s.actions == _BOTH else next(iter(s.actions))
        page = f"`{FAMILY_DOCS[s.family]}`" if s.family in FAMILY_DOCS else ""
        rows.append(f"| `{name}` | {s.summary} | {actions} | {facts(s)} | `{path}` | {page} |")
    return "\n".join(rows) + "\n"
