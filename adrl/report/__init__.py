"""Sweep reports: ``load`` → ``stats`` (pure) → ``analysis`` (the numbers) → ``tables`` (their
rendering) / ``plots`` → ``build`` (md, csv, tex, html). Reads only the sweep's results table
(``adrl.results``).

Entry points: :func:`build_report` (``adrl report SWEEP_DIR``; the sweep calls it when it ends),
:func:`compare_sweeps` (``adrl report --compare OLD NEW``: the diff of two sweeps' Δτ_best,
``adrl.report.diff``) and ``adrl.report.dashboard``
(``adrl dashboard`` / ``make dashboard``). Imports are lazy so that ``import adrl.report`` stays
cheap for the sweep.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from adrl.report.load import ReportError

if TYPE_CHECKING:
    from adrl.report.build import Report

__all__ = ["Report", "ReportError", "build_report", "compare_sweeps"]


def build_report(sweep_dir: Any, out_dir: Any = None, **kwargs: Any) -> Report:
    """See :func:`adrl.report.build.build_report`."""
    from adrl.report.build import build_report as _build

    return _build(sweep_dir, out_dir, **kwargs)


def compare_sweeps(old: Any, new: Any, **kwargs: Any) -> Any:
    """See :func:`adrl.report.diff.compare_sweeps`."""
    from adrl.report.diff import compare_sweeps as _compare

    return _compare(old, new, **kwargs)
