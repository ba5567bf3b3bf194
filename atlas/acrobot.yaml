# The atlas's AD-DQN Acrobot-v1 cells (atlas/cells.yaml): atlas/dqn.yaml's design (sweeps/
# acrobot.yaml's race: rungs at a quarter, half and all of the budget, ε = 5 return units,
# behaviour "delayed", 1-slot action indices) at 300k env steps, the race's 300k Acrobot
# fixture's budget, where AD-DQN learns part of the task (best last-10 % mean -124.7 at Δ=10,
# p=0.1; the 100k fixture is far from solved). 3 seeds first, 2 more where needed, 3 fresh
# confirmation seeds. The env, Δ and p of each cell come from atlas/cells.yaml.
name: atlas-acrobot
description: the atlas's AD-DQN Acrobot-v1 cells
algo: ad-dqn
envs: [Acrobot-v1]
delays: [10]
noises: [0.1]
aux_delays: auto
action_encoding: index
profile: quick
profiles:
  smoke: {total_steps: 3000, eval_interval: 1000, eval_episodes: 1, seeds: 2,
          hparams: {learning_starts: 500, eps_decay_steps: 2000, buffer_size: 3000}}
  quick:
    total_steps: 300000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 5
    hparams: {learning_starts: 5000, eps_decay_steps: 50000}
sampler: {type: auto, seed: 0}
pruner: {type: race, rungs: [0.25, 0.5, 1.0], confidence: 0.95, epsilon: 5.0}
confirm_seeds: 3
# The report's score scale (0 = random, 1 = delay-free): delay-free DQN at this budget and
# schedule, −84.5 at p = 0 (seeds 0-2, docs/evidence/dqn-measurements.md), used at both
# noises as the paper's p = 0 rows are for MuJoCo; the random end is measured by the sweep.
references: {Acrobot-v1: {delay_free: -84.5}}
retries: 2
behavior: delayed
