"""Sweep specs: a YAML study design → validated, frozen groups of trial configs.

A spec names the task grid (envs × delays × noises × algos), the Δτ candidates, seeds, a
budget profile, optional hyper-parameters to search, the sampler and the pruner::

    name: acrobot
    algo: ad-dqn
    envs: [Acrobot-v1]
    delays: [10]
    noises: [0.1]
    aux_delays: auto          # auto = 0..min(5, Δ-1); or a list [0, 2, 4]; or "0..5" (inclusive)
    profile: quick            # smoke | quick | paper (each overridable under `profiles:`)
    profiles:
      smoke: {total_steps: 3000, eval_interval: 1000, eval_episodes: 2, seeds: 2,
              hparams: {learning_starts: 500}}   # budget-tied overrides win over `hparams`
    hparams: {lr: 0.001}      # fixed overrides of the algo's Hyperparams
    env_kwargs: {q: 0.3}      # env constructor arguments (e.g. a toy's parameters)
    references: {random: -40, delay_free: -10}   # a task's score scale where adrl ships
                              # none (or {ENV: {...}} per env; a left-out random end is
                              # measured): the race's default ε and the report's normalization
    eval_delay: random        # also evaluate under random delays (constant | random)
    train_delay: constant     # act on randomly delayed observations while training
    action_encoding: index    # discrete actions in x_t: onehot (default) | index (1 slot)
    search:                   # optional: extra hyper-parameters searched by TPE
      lr: {type: loguniform, low: 1.0e-4, high: 1.0e-2}
    num_samples: 12           # candidates per group when `search` is given
    sampler: {type: auto, seed: 0}           # auto | grid | tpe | random
    score: {window: 2}        # a seed's score: mean of its last `window` evaluations
                              # (default: those in the last 10 % of the budget, >= 1)
    pruner: {type: race, rungs: [0.5, 1.0], confidence: 0.95, epsilon: 0.0,
             seeds_min: 3, seeds_step: 2}    # race (default; see adrl.sweep.decide.race) | peer
                              # | median | percentile | successive-halving | hyperband
                              # | threshold | asha | none (all but race and none depend on
                              # timing: which peers happened to report first)
    retries: 2                # re-runs of a crashed / diverged trial before it is FAILED
    confirm_seeds: 0          # after the race: Δτ_best and Δτ=0 on this many fresh seeds
                              # (the winner's curse, measured; adrl.sweep.decide.confirm)

Several algorithms (a method-comparison table, e.g. ``sweeps/mujoco-table1.yaml``) replace
``algo`` with ``algos``; each gets its own groups::

    algos: [ad-sac, a-sac, dcac, dida, bpql, sac, random]
    aux_delays: [0]           # the AD algorithms' Δτ grid; the others run once (no Δτ)
    hparams: {learning_starts: 500}      # each key applies to the algos that have it (a key
                              # none of them has is an error)
    algo_hparams:             # per-algorithm values, winning over `hparams` and the profile's
      dida: {expert_fraction: 0.5}

Every problem is reported as one :class:`~adrl.errors.ConfigError` naming the key, before any
compute (or Ray) starts. A *group* is one (env, Δ, p, algo) tuple: it gets its own Optuna study
and Δτ candidates are only ever compared inside it.

The package, in the order a spec travels through it:

- :mod:`~adrl.sweep.spec.keys` — one reader per key (type, range, form), each problem naming
  its key;
- :mod:`~adrl.sweep.spec.parse` — YAML and command-line overrides → :func:`parse_spec`, the
  readers in a fixed order and the checks across keys;
- :mod:`~adrl.sweep.spec.design` — the frozen result: :class:`SweepSpec`, :class:`Group`,
  :class:`Budget`, and what they derive (trial configs, score-scale references, race
  settings, the seeds' ids, the identity a sweep directory keeps);
- :mod:`~adrl.sweep.spec.resolved` — a running sweep's facts per group, asked of the spec once
  (:func:`resolve_sweep`).
"""

from __future__ import annotations

from adrl.sweep.spec.design import Budget, Group, SearchParam, SweepSpec, hyperparam_names
from adrl.sweep.spec.keys import DEFAULT_PROFILES, PROFILES, SAMPLERS, SEARCH_TYPES
from adrl.sweep.spec.parse import (
    check_trials,
    driver_sys_path,
    load_spec,
    merge_pruner,
    parse_aux_delays,
    parse_spec,
)
from adrl.sweep.spec.resolved import ResolvedGroup, ResolvedSweep, resolve_sweep

__all__ = ["DEFAULT_PROFILES", "PROFILES", "SAMPLERS", "SEARCH_TYPES", "Budget", "Group",
           "ResolvedGroup", "ResolvedSweep", "SearchParam", "SweepSpec", "check_trials",
           "driver_sys_path", "hyperparam_names", "load_spec", "merge_pruner",
           "parse_aux_delays", "parse_spec", "resolve_sweep"]
