"""The sweep service: Ray Tune over (env, Δ, Δτ, p, seed) with Optuna search and pruning.

``spec`` (YAML → validated groups) → ``plan`` (counts, ETA probe) → ``runner`` (Tuner per
group, resume, results table) → ``trainable`` (one Δτ candidate's seed block as one batched
:class:`adrl.trial.Trial`); ``pruning`` adapts Optuna pruners to Tune. This wing never
imports :mod:`adrl.report`; both read and write only :mod:`adrl.results` and the sweep dir.
"""

from adrl.sweep.spec import Group, SweepSpec, load_spec, parse_spec

__all__ = ["Group", "SweepSpec", "load_spec", "parse_spec"]
