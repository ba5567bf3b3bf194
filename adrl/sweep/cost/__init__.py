"""What a sweep costs, before it runs (no Ray).

``plan`` (the plan printed before a sweep: trials, env steps, an ETA), ``probe`` (the ETA's
unit costs, timed on a throw-away trial), ``probe_cache`` (those probe costs kept between
plans), ``model`` (pure: segment costs, rates per (algo, env, Δ) by the width law, the
longest-first packing the runner's rounds use) and ``simulator`` (pure: the race's rounds
replayed on N workers, for ``--plan-only`` and ``benchmarks/bench_schedule.py``).
"""
