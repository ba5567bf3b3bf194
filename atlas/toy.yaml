# The atlas's tabular cells (atlas/cells.yaml): sweeps/toy.yaml's design (AD-QL, the race with
# the same settings, ε = 2 return units) at the atlas's budget, 100k env steps per seed, so that
# one cell costs minutes on one worker. `quick` here is that budget: half of sweeps/toy.yaml's
# 200k, which takes about 10 min a cell on one worker.
# The env, Δ and p of each cell come from atlas/cells.yaml (`--env`, `--delay`, `--noise`).
name: atlas-toy
description: the atlas's tabular cells, AD-QL at 100k steps
algo: ad-ql
envs: [toy-tradeoff]
delays: [5]
noises: [0.0]
aux_delays: auto
profile: quick
profiles:
  smoke: {total_steps: 2000, eval_interval: 500, eval_episodes: 2, seeds: 2}
  quick: {total_steps: 100000, eval_interval: 5000, eval_episodes: 10, seeds: 6}
sampler: {type: auto, seed: 0}
pruner: {type: race, rungs: [0.5, 1.0], confidence: 0.95, epsilon: 2.0, seeds_step: 1}
confirm_seeds: 3
retries: 2
behavior: paper
