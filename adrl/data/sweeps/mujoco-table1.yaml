# The paper's Table 1: MuJoCo with a constant delay Δ=25, every method of the comparison
# (A-SAC, DC/AC, DIDA, BPQL, AD-SAC at Δτ=0) and VDPO (Wu et al. 2024, the method a user would
# pick instead of tuning Δτ), normalized by measured random and delay-free SAC runs of the same
# budget. `paper`: 1M steps × 10 seeds per method and task (a cluster job:
# 9 tasks × 8 algorithms = 72 groups); `smoke`: a few hundred steps, to check the wiring.
# Pusher-v4 only runs on mujoco<3 (this project pins mujoco 4), so Pusher-v5 stands in for it.
name: mujoco-table1
description: every Table 1 method on MuJoCo, Δ=25 (deterministic), AD-SAC at Δτ=0
algos: [ad-sac, a-sac, dcac, dida, bpql, vdpo, sac, random]
envs: [Ant-v4, HalfCheetah-v4, Hopper-v4, Humanoid-v4, HumanoidStandup-v4, Pusher-v5,
       Reacher-v4, Swimmer-v4, Walker2d-v4]
delays: [25]
noises: [0.0]
aux_delays: [0]          # the paper's Table 1 setting; only AD-SAC has a Δτ
profile: paper
profiles:
  smoke:
    total_steps: 400
    eval_interval: 200
    eval_episodes: 1
    seeds: 2
    # embedding_dim and kl_freq are VDPO's alone (its authors' E = 256 costs minutes here).
    hparams: {learning_starts: 100, batch_size: 32, embedding_dim: 16, kl_freq: 100}
  quick:
    total_steps: 100000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 3
  paper: {total_steps: 1000000, eval_interval: 5000, eval_episodes: 10, seeds: 10}
sampler: {type: auto, seed: 0}
# DIDA trains its delay-free expert inside the budget (expert_fraction 0.5: 500k of the 1M
# paper steps; docs/sac.md), so its row costs what the others cost. VDPO's reference SAC and
# its belief learn from the same env steps, all counted in the budget (docs/sac.md, "VDPO"); at
# the authors' belief width its gradient steps cost far more compute than the others' (GPUs).
# Every group has one candidate, so nothing is raced: each runs all its seeds to the end
# (docs/sweep.md); the rung list only matters for a spec with a Δτ grid.
pruner: {type: race, rungs: [1.0], confidence: 0.95, epsilon: 0.0}
retries: 2
# Deterministic tasks: the behaviour rule makes no difference to AD-SAC here (docs/sac.md).
behavior: paper
# Evaluated under random delays too: the robustness table's rows.
eval_delay: random
