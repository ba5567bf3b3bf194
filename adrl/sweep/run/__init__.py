"""The Ray and Optuna glue: where a sweep trains.

``runner`` (a sweep end to end: lock, Ray session, per group a race or one Tune experiment
with an Optuna pruner, resume), ``rounds`` (the race's rounds fed to free workers by one Tune
searcher), ``trainable`` (the Tune trainables: a seed block as one batched trial),
``monitor`` (Tune results → results-table rows, progress), ``optuna_pruning`` (Optuna pruning
inside a Ray Tune run), ``cluster`` (the user's code on every worker, the pre-flight, setup
errors) and ``stop`` (SIGTERM as Ctrl-C).
"""
