"""The sweep's decisions, pure: no Ray, no Tune, no sweep directory.

``race`` (the default: synchronous rungs, paired tests, adaptive seeds; what to train next is
a :class:`~adrl.sweep.decide.race.Segment`) with its ``settings`` (the knobs and the schedule
they fix: seed blocks, rungs, score window) and its ``answer`` (a finished race's words and
``race.json`` record), ``confirm`` (the answer re-trained on fresh seeds) and ``pruners`` (the
registry of Optuna pruners by name, and ``peer``). Each is a function of stored returns, so
the sweep, ``adrl sweep --check`` and the benchmarks get the same decisions whatever the
worker count or timing.
"""
