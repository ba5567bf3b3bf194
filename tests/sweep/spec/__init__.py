"""Tests of adrl.sweep.spec, one file per module; the raw specs they start from."""

from __future__ import annotations


def base_raw(**changes):
    """A one-algorithm toy spec (AD-QL on toy-tradeoff, Δ=5, smoke) with ``changes``."""
    raw = {"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
           "profile": "smoke"}
    raw.update(changes)
    return raw


def multi_raw(**changes):
    """:func:`base_raw` as a method comparison: ``algos`` AD-QL, A-QL and random."""
    raw = base_raw(**changes)
    raw.pop("algo")
    raw.setdefault("algos", ["ad-ql", "a-ql", "random"])
    return raw
