# The paper's Table 4 grid: stochastic MuJoCo (agent-unaware action noise p=0.1), Δ=50,
# AD-SAC with Δτ ∈ 0..5, 1M steps × 10 seeds in the paper profile (cluster scale).
# Pusher-v4 only runs on mujoco<3 (this project pins mujoco 4), so Pusher-v5 stands in for it.
name: mujoco-stochastic
description: AD-SAC on stochastic MuJoCo (p=0.1), Δ=50 — paper Table 4
algo: ad-sac
envs: [Ant-v4, HalfCheetah-v4, Hopper-v4, Humanoid-v4, HumanoidStandup-v4, Pusher-v5,
       Reacher-v4, Swimmer-v4, Walker2d-v4]
delays: [50]
noises: [0.1]
aux_delays: auto
profile: quick
profiles:
  smoke:
    total_steps: 2000
    eval_interval: 1000
    eval_episodes: 1
    seeds: 2
    hparams: {learning_starts: 500}
  quick:
    total_steps: 100000
    eval_interval: 10000
    eval_episodes: 5
    seeds: 3
  paper: {total_steps: 1000000, eval_interval: 5000, eval_episodes: 10, seeds: 10}
sampler: {type: auto, seed: 0}
# The race (docs/race.md). ε is left to its default, 2 % of each task's score scale (the
# paper's delay-free − random return): the nine tasks' returns differ in scale by 10^3, so no
# one margin in return units fits them all. Pusher-v5 has no shipped reference: ε = 0 there.
pruner: {type: race, rungs: [0.5, 1.0], confidence: 0.95}
retries: 2
# π(x_t) alone: in stochastic tasks the paper's rule biases π, more at small Δτ (docs/sac.md).
behavior: delayed
