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
  # 6 seeds at most: the race starts every candidate on 3 and adds 3 only where needed.
  quick: {total_steps: 200000, eval_interval: 10000, eval_episodes: 10, seeds: 6}
  paper: {total_steps: 1000000, eval_interval: 50000, eval_episodes: 20, seeds: 10}
sampler: {type: auto, seed: 0}
# The race (docs/race.md): looks at 50 % and the end of the first seed block, then at the end
# of each later block (1 seed each: a comparison stops the moment it closes, and tabular seeds
# cost the same alone); 95 % confidence spent over the looks (Pocock-type), Holm
# over one look's comparisons; ε = 2 (return units, 2.5 % of the optimal 80): closer than that
# is "as good". Calibrated on two stored 100-seed grids (benchmarks/bench_race.py,
# docs/evidence/race-calibration.md); a 75 % rung cost spend there and dropped nothing the others missed.
pruner: {type: race, rungs: [0.5, 1.0], confidence: 0.95, epsilon: 2.0, seeds_step: 1}
retries: 2
# AD-QL's rule always keeps the Δ-greedy action (no bias); paper keeps the fixtures' seeds (docs/sac.md).
behavior: paper
