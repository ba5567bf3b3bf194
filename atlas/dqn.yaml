# The atlas's AD-DQN cells (atlas/cells.yaml): sweeps/acrobot.yaml's design (its race with
# rungs at a quarter, half and all of the budget, ε = 5 return units, behaviour "delayed",
# 1-slot action indices) at the atlas's budgets. `quick` here: CartPole-v1 at 150k env steps,
# where AD-DQN learns part of the task (the race's CartPole fixture: final returns 214-304 of
# 500 at Δ=4, p=0.1, benchmarks/bench_race.py); 3 seeds first, 2 more where needed, 3 fresh
# confirmation seeds. The env, Δ and p of each cell come from atlas/cells.yaml.
name: atlas-dqn
description: the atlas's AD-DQN cells
algo: ad-dqn
envs: [CartPole-v1]
delays: [4]
noises: [0.1]
aux_delays: auto
action_encoding: index
profile: quick
profiles:
  smoke: {total_steps: 3000, eval_interval: 1000, eval_episodes: 1, seeds: 2,
          hparams: {learning_starts: 500, eps_decay_steps: 2000, buffer_size: 3000}}
  quick:
    total_steps: 150000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 5
    hparams: {learning_starts: 5000, eps_decay_steps: 50000}
  # `paper` here: the atlas's longer AD-DQN budget, the Acrobot cells' 300k env steps
  # (CartPole-v1 at Δ = 8 barely learns in 150k: normalized 0.05 at its best Δτ).
  paper:
    total_steps: 300000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 5
    hparams: {learning_starts: 5000, eps_decay_steps: 50000}
sampler: {type: auto, seed: 0}
pruner: {type: race, rungs: [0.25, 0.5, 1.0], confidence: 0.95, epsilon: 5.0}
confirm_seeds: 3
# The report's score scale (0 = random, 1 = delay-free): CartPole-v1's delay-free end is its
# maximum return, 500 (every step of the 500-step limit pays 1); the random end is measured
# by the sweep (the random policy over the spec's seeds × eval_episodes).
references: {CartPole-v1: {delay_free: 500.0}}
retries: 2
behavior: delayed
