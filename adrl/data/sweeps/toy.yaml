# Tabular ground truth: AD-QL on the trade-off toy (q=0.1 inside the env), Δ=5.
# The exact solver rates the fixed points of Δτ >= 3 optimal; Δτ=0 loses information.
name: toy
description: AD-QL on toy-tradeoff, Δ=5, Δτ ∈ 0..4
algo: ad-ql
envs: [toy-tradeoff]
delays: [5]
noises: [0.0]
aux_delays: auto
profile: quick
profiles:
  smoke: {total_steps: 2000, eval_interval: 500, eval_episodes: 2, seeds: 2}
  # quick: 200k steps, where Δτ ≥ 3 leads on every seed (docs/tabular.md; 100k found Δτ=3
  # only because Δτ=4 still lagged).
  quick: {total_steps: 200000, eval_interval: 10000, eval_episodes: 10, seeds: 3}
  paper: {total_steps: 1000000, eval_interval: 50000, eval_episodes: 20, seeds: 10}
sampler: {type: auto, seed: 0}
pruner: {type: peer, warmup: 0.5}   # judge after half the budget (docs/sweep.md)
retries: 2
