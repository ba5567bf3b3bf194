# The atlas's AD-SAC cells (atlas/cells.yaml): Pendulum-v1 and InvertedPendulum-v4 at Δ=5,
# p=0.1. `quick`: 20k env steps, where AD-SAC learns Pendulum-v1 (Δ=5 with Δτ=0 is solved by
# 10k, docs/evidence/sac-parity.md) but not InvertedPendulum-v4 (its atlas cell: 0.013
# normalized at the best Δτ); `paper` here: 50k, the issue's budget for a MuJoCo task, not yet
# measured to learn. A 2k uniform warm-up, so the race's first
# look (a quarter of the budget) already sees learned policies; 3 seeds first, 2 more where
# needed, 3 fresh confirmation seeds. ε = 20 return units: both tasks' returns span about
# 1000 (Pendulum-v1 Δ=5: random −1188, solved −144, docs/evidence/sac-measurements.md;
# InvertedPendulum-v4: 0 to its 1000-step cap), and neither ships a delay-free reference.
# The env, Δ and p of each cell come from atlas/cells.yaml.
name: atlas-sac
description: the atlas's AD-SAC cells
algo: ad-sac
envs: [Pendulum-v1, InvertedPendulum-v4]
delays: [5]
noises: [0.1]
aux_delays: auto
profile: quick
profiles:
  smoke: {total_steps: 2000, eval_interval: 1000, eval_episodes: 1, seeds: 2,
          hparams: {learning_starts: 500}}
  quick:
    total_steps: 20000
    eval_interval: 2500
    eval_episodes: 5
    seeds: 5
    hparams: {learning_starts: 2000}
  paper:
    total_steps: 50000
    eval_interval: 2500
    eval_episodes: 5
    seeds: 5
    hparams: {learning_starts: 2000}
sampler: {type: auto, seed: 0}
pruner: {type: race, rungs: [0.25, 0.5, 1.0], confidence: 0.95, epsilon: 20.0}
confirm_seeds: 3
# The report's score scale (0 = random, 1 = delay-free): Pendulum-v1's delay-free end is
# delay-free SAC's return at 20k steps (−143.7, seeds 0-2, docs/evidence/sac-measurements.md),
# InvertedPendulum-v4's its maximum, 1000 (every step of the 1000-step limit pays 1); the
# random ends are measured by the sweep (the random policy over seeds × eval_episodes).
references: {Pendulum-v1: {delay_free: -143.7}, InvertedPendulum-v4: {delay_free: 1000.0}}
retries: 2
behavior: delayed
