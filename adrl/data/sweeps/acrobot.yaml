# Stochastic Acrobot (the paper's Fig. 3c study): AD-DQN, action noise p=0.1, Δ=10, Δτ ∈ 0..5.
name: acrobot
description: AD-DQN on stochastic Acrobot-v1 (p=0.1), Δτ_best per delay
algo: ad-dqn
envs: [Acrobot-v1]
delays: [10]
noises: [0.1]
aux_delays: auto
# Actions as 1-slot indices like the reference code (docs/dqn.md, "Action encoding": parity ablation).
action_encoding: index
profile: quick
profiles:
  # CI: seconds per trial; nothing learns, it only exercises the plumbing.
  smoke:
    total_steps: 3000
    eval_interval: 1000
    eval_episodes: 1
    seeds: 2
    hparams: {learning_starts: 500, eps_decay_steps: 2000, buffer_size: 3000}
  quick:
    total_steps: 100000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 5                  # the race starts on 3 and adds 2 where needed
    hparams: {learning_starts: 5000, eps_decay_steps: 50000}
  # The paper: 1M steps, 10 seeds (cluster scale); the agent's own defaults otherwise.
  paper: {total_steps: 1000000, eval_interval: 10000, eval_episodes: 10, seeds: 10}
sampler: {type: auto, seed: 0}
# The race (docs/race.md): looks at a quarter, half and all of the budget (a seed that fails
# outright trails early: the 300k grid's clear loser drops at a quarter, spend 62 → 35 %); ε = 5
# (return units; Acrobot returns span -500..-60). Later blocks keep 3 seeds: a 3-seed AD-DQN
# block trains 1.70× a lone seed's env steps per CPU second (docs/evidence/race-calibration.md).
pruner: {type: race, rungs: [0.25, 0.5, 1.0], confidence: 0.95, epsilon: 5.0}
retries: 2
# Same run bit for bit as paper (AD-DQN's rule keeps Q(x_t)'s action), without x^τ_t (docs/sac.md).
behavior: delayed
