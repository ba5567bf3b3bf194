"""The sweep service: Ray Tune over (env, Δ, Δτ, p, seed) with Optuna search and pruning.

The rooms, each importing only from those below it (``tests/test_architecture.py`` checks it):

    command.py   ``adrl sweep``: the CLI's values → a spec and a sweep directory, then run it
    check.py     ``adrl sweep --check``: read a sweep directory as a resume would, change nothing
    run/         the Ray and Optuna glue: runner (a sweep end to end, resume), rounds (the race's
                 rounds on free workers), trainable, monitor (Tune results → table rows),
                 optuna_pruning (Optuna pruning inside a Ray Tune run), cluster, stop
    store/       the sweep directory and its files: layout, log (the write-ahead log), lock,
                 answers (race.json and the Optuna mirror of a finished race)
    cost/        what a sweep costs before it runs: plan (the ETA), probe (unit costs measured)
                 and probe_cache, model (segment costs, longest-first packing), simulator
                 (the rounds on N workers, for --plan-only)
    spec/        the study design: YAML → validated, frozen groups of trial configs (design,
                 keys, parse), and each group resolved once for a run (resolved)
    decide/      the pure decisions: settings and race (the default), answer, confirm,
                 pruners (the registry)
    scale.py     a group's score scale: its random and delay-free references (the race's ε)

This wing never imports :mod:`adrl.report`; both read and write only :mod:`adrl.results` and
the sweep dir.
"""

from adrl.sweep.spec import Group, SweepSpec, load_spec, parse_spec

__all__ = ["Group", "SweepSpec", "load_spec", "parse_spec"]
