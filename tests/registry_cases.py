"""Test parameters read from the algorithm registry (``adrl.algos.ALGOS``), never kept by hand.

A family test runs on every registered algorithm its predicate selects, minus exclusions that
are named with their reason; a new registry entry is therefore tested by every family test
that applies to it, and :func:`uncovered` reports an algorithm a parameter list lost.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from adrl.algos import ALGOS, AlgoSpec

Where = Callable[[AlgoSpec], bool]


def algos(where: Where, excluded: Mapping[str, str] | None = None,
          registry: Mapping[str, AlgoSpec] | None = None) -> list[str]:
    """The registered names ``where`` selects, in registry order, less ``excluded``.

    Args:
        where: which entries the test applies to (e.g. ``lambda s: s.family == "dqn"``).
        excluded: name → why the test does not apply to it (a reason is required).
        registry: the registry to read (default :data:`adrl.algos.ALGOS`).

    Raises:
        ValueError: an exclusion names no selected algorithm (stale) or gives no reason.
    """
    registry = ALGOS if registry is None else registry
    excluded = dict(excluded or {})
    selected = [n for n, s in registry.items() if where(s)]
    stale = sorted(set(excluded) - set(selected))
    if stale:
        raise ValueError(f"exclusions {stale} name no algorithm the test selects")
    silent = sorted(n for n, why in excluded.items() if not why.strip())
    if silent:
        raise ValueError(f"exclusions {silent} give no reason")
    return [n for n in selected if n not in excluded]


def uncovered(covered: Iterable[str], where: Where, excluded: Mapping[str, str] | None = None,
              registry: Mapping[str, AlgoSpec] | None = None) -> list[str]:
    """The selected algorithms that are neither in ``covered`` nor excluded by name."""
    have = set(covered)
    return [n for n in algos(where, excluded, registry) if n not in have]
